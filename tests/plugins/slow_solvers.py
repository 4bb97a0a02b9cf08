"""A correct plugin that is slow once: it wraps the registered ``pmp`` and sleeps in one
solve, to show that a run's outcome does not depend on how long its solves took."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from formulations.problem import Problem
from solvers.base import FloatArray, Solver, SolveResult
from solvers.registry import make_solver


@dataclass
class OneSlowSolve:
    """``pmp``'s answers, unchanged; solve number ``slow_at`` (0 the cold first) sleeps
    ``sleep_s`` seconds before it returns."""

    slow_at: int = 5
    sleep_s: float = 0.15
    name: str = "one-slow-solve"
    _inner: Solver | None = field(default=None, repr=False)
    _count: int = field(default=0, repr=False)

    def setup(self, problem: Problem) -> None:
        self._inner = make_solver("pmp", problem)

    def reset(self) -> None:
        self._count = 0
        if self._inner is not None:
            self._inner.reset()

    def settings(self) -> dict[str, Any]:
        return {"slow_at": self.slow_at, "sleep_s": self.sleep_s, "wraps": "pmp"}

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        assert self._inner is not None
        result = self._inner.solve(xi0, alpha, warm_start, shift)
        if self._count == self.slow_at:
            time.sleep(self.sleep_s)
        self._count += 1
        return result
