"""Deliberately wrong plugins for the conformance tests: each wraps a correct registered
solver (through ``solvers.registry.make_solver``, as a plugin author would) and breaks one
rule of the contract."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formulations.problem import Problem
from solvers.base import FloatArray, Solver, SolveResult, Status
from solvers.registry import make_solver
from solvers.warmstart import initial_trajectory


@dataclass
class PerturbedFirstInput:
    """IPOPT's answer with the first surge thrust moved by ``shift_frac`` of its range
    (towards the middle of the box), IPOPT's status kept."""

    shift_frac: float = 0.01
    name: str = "perturbed-first-input"
    _inner: Solver | None = field(default=None, repr=False)
    _problem: Problem | None = field(default=None, repr=False)

    def setup(self, problem: Problem) -> None:
        self._problem = problem
        self._inner = make_solver("ipopt", problem)

    def reset(self) -> None:
        if self._inner is not None:
            self._inner.reset()

    def settings(self) -> dict[str, Any]:
        return {"shift_frac": self.shift_frac, "wraps": "ipopt"}

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        assert self._inner is not None and self._problem is not None
        p = self._problem
        result = self._inner.solve(xi0, alpha, warm_start, shift)
        x = result.x.copy()
        middle = 0.5 * (p.lb[0] + p.ub[0])
        x[0, 0] += np.sign(middle - x[0, 0] or 1.0) * self.shift_frac * (p.ub[0] - p.lb[0])
        return SolveResult(x=x, states=p.rollout(xi0, x), fun=result.fun, status=result.status,
                           nit=result.nit, message=result.message, warm=result.warm)  # fmt: skip


@dataclass
class ClaimsWarmStart:
    """Returns its starting guess (the cold start, or the warm start shifted) and says
    SUCCESS without solving anything."""

    name: str = "claims-warm-start"
    _problem: Problem | None = field(default=None, repr=False)

    def setup(self, problem: Problem) -> None:
        self._problem = problem

    def reset(self) -> None:
        """Nothing is kept."""

    def settings(self) -> dict[str, Any]:
        return {}

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        assert self._problem is not None
        states, inputs = initial_trajectory(self._problem, xi0, warm_start, shift)
        return SolveResult(x=inputs, states=states, fun=float("nan"), status=Status.SUCCESS,
                           nit=0, message="not solved")  # fmt: skip


class NotASolver:
    """Has ``solve`` and ``setup`` but neither ``reset`` nor ``settings``."""

    name = "not-a-solver"

    def setup(self, problem: Problem) -> None:
        self.problem = problem

    def solve(self, xi0: FloatArray, alpha: float, warm_start: Any = None,
              shift: bool = True) -> None:  # fmt: skip
        return None
