"""An outside solver for the suite: single shooting with SciPy's L-BFGS-B.

The decision is the input sequence alone; the states are the Euler rollout of the
problem's own model (``Problem.objectives`` and ``Problem.rollout``), so the dynamics hold
exactly and only the input box remains: L-BFGS-B's bound constraints. The objective and
its gradient come from one CasADi function (reverse-mode AD of
``alpha J1 + (1 - alpha) J2``); the inputs are scaled to [0, 1] by their ranges and the
objective by its value where each L-BFGS-B run starts, so that one tolerance fits every
instance.

L-BFGS-B stops when its line search can no longer reduce f, which on this ill-conditioned
problem can happen far from a minimum, reported as converged (docs/adding-a-solver.md).
So the solve restarts L-BFGS-B from its own answer, with a fresh curvature memory, until a
restart no longer lowers f by more than ``tol`` (relative): only then is the status SUCCESS; out of
restarts it is ITERATION_LIMIT. Conformance checks exactly this honesty.

Run it as a plugin, without editing the suite::

    python -m benchmarks conformance --solver examples/single_shooting.py:SingleShootingSolver
    python -m benchmarks run --solver "examples.single_shooting:SingleShootingSolver[tol=1e-9]" \\
        --policy logistic --out out/ss
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from formulations.problem import Problem
from solvers.base import FloatArray, SolveResult, Status
from solvers.warmstart import cold_start, initial_inputs


@dataclass
class SingleShootingSolver:
    """Single shooting, L-BFGS-B on the scaled inputs (see module docstring).

    Parameters
    ----------
    tol : float
        L-BFGS-B's ``gtol`` (projected gradient of the scaled problem) and ``ftol``
        (relative decrease per iteration), and the relative decrease below which a restart
        confirms convergence.
    max_iter : int
        L-BFGS-B iterations per run.
    restarts : int
        L-BFGS-B runs per solve at most (the first included).
    memory : int
        Correction pairs kept by L-BFGS-B.
    """

    option_units: ClassVar[dict[str, str]] = {
        "tol": "dimensionless", "max_iter": "iterations", "restarts": "L-BFGS-B runs",
        "memory": "correction pairs",
    }  # fmt: skip
    """Each option's unit, as ``python -m benchmarks solvers`` prints it."""

    tol: float = 1e-12
    max_iter: int = 5000
    restarts: int = 5
    memory: int = 30
    name: str = "single-shooting"

    contract = "converged"
    """What one cold solve promises: the constrained optimum (``conformance`` judges it)."""
    accuracy_option = "tol"
    accuracy_sweep = (1e-4, 1e-6, 1e-8, 1e-10, 1e-12)
    """The accuracy knob that ``precision`` sweeps, loosest first."""

    _problem: Problem | None = field(default=None, repr=False)
    _fg: Any = field(default=None, repr=False)

    def settings(self) -> dict[str, Any]:
        return {"tol": self.tol, "max_iter": self.max_iter, "restarts": self.restarts,
                "memory": self.memory, "method": "single shooting, scipy L-BFGS-B"}  # fmt: skip

    def setup(self, problem: Problem) -> None:
        self._problem = problem
        xi0 = ca.SX.sym("xi0", problem.nx)
        U = ca.SX.sym("U", problem.nu, problem.N)
        alpha = ca.SX.sym("alpha")
        j1, j2 = problem.objectives(xi0, U)
        f = alpha * j1 + (1 - alpha) * j2
        self._fg = ca.Function("ss_fg", [xi0, U, alpha], [f, ca.gradient(f, U)])
        self._width = problem.ub - problem.lb

    def reset(self) -> None:
        """Nothing is kept between solves."""

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        p = self._problem
        if p is None:
            raise RuntimeError("SingleShootingSolver.solve called before setup")
        xi0 = np.asarray(xi0, dtype=float)
        start = cold_start(p, xi0)[1] if warm_start is None else initial_inputs(warm_start, shift)
        z0 = ((np.clip(start, p.lb, p.ub) - p.lb) / self._width).ravel()
        scale = 1.0

        def fun(z: FloatArray) -> tuple[float, FloatArray]:
            f, g = self._fg(xi0, self._inputs(z).T, alpha)
            grad = np.asarray(g).T * self._width  # d/dz = d/dU * width
            return float(f) / scale, grad.ravel() / scale

        options = {"gtol": self.tol, "ftol": self.tol, "maxiter": self.max_iter,
                   "maxcor": self.memory}  # fmt: skip
        z, f_last, nit, confirmed, message = z0, np.inf, 0, False, ""
        for _ in range(self.restarts):
            # each run scaled by the cost where it starts: the tolerances stay relative to
            # the cost even where it falls by orders of magnitude (a far start)
            scale = max(1.0, float(self._fg(xi0, self._inputs(z).T, alpha)[0]))
            out = minimize(fun, z, jac=True, method="L-BFGS-B",
                           bounds=[(0.0, 1.0)] * z0.size, options=options)  # fmt: skip
            nit += int(out.nit)
            message = str(out.message)
            if not np.all(np.isfinite(out.x)):
                break
            f_new = float(out.fun) * scale
            confirmed = bool(out.success) and f_last - f_new <= self.tol * max(1.0, f_new)
            z, f_last = out.x, f_new
            if confirmed:
                break
        inputs = self._inputs(z)
        if confirmed:
            status = Status.SUCCESS
        elif np.all(np.isfinite(inputs)):
            status = Status.ITERATION_LIMIT
        else:
            status = Status.NUMERICAL_ERROR
        return SolveResult(x=inputs, states=p.rollout(xi0, inputs), fun=f_last,
                           status=status, nit=nit, message=message)  # fmt: skip

    def _inputs(self, z: FloatArray) -> FloatArray:
        """Scaled decision -> inputs (N, 4), clipped onto the box."""
        p = self._problem
        assert p is not None
        U = p.lb + np.clip(np.asarray(z).reshape(p.N, p.nu), 0.0, 1.0) * self._width
        return np.asarray(U, dtype=float)
