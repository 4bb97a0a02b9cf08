"""The SQP's QP by any solver the ``qpsolvers`` package reaches."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from solvers.sqp.backends.base import QpResult
from solvers.sqp.transcription import QpData, QpTranscription

HIGH_ACCURACY: dict[str, dict[str, Any]] = {
    "proxqp": {"eps_abs": 1e-10, "eps_rel": 0.0},
    "scs": {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iters": 200_000},
    "osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200_000, "polishing": True},
}
"""Settings for first-order backends whose defaults (~1e-4..1e-6) leave steps too
inaccurate for the SQP line search near convergence (docs/solvers.md, "The backends'
settings")."""


@dataclass
class QpsolversBackend:
    """Any solver that ``qpsolvers`` reaches; equality rows and input boxes are passed
    as ``A d = b`` and ``lb <= d <= ub`` (no warm start: the API has none in common).
    Active-set and interior-point backends run at their defaults; first-order ones at
    :data:`HIGH_ACCURACY`.

    The inputs are passed scaled by their ranges (``d_w = range * d~_w``), as OSQP's are:
    unscaled, the convexified QP's curvatures span many orders of magnitude and DAQP stops
    far from its solution (docs/solvers.md, "The backends' settings")."""

    solver: str = "daqp"
    name: str = ""
    _qp: QpTranscription | None = field(default=None, repr=False)

    def settings(self) -> dict[str, Any]:
        return {"backend": "qpsolvers", "solver": self.solver,
                **HIGH_ACCURACY.get(self.solver, {})}  # fmt: skip

    def setup(self, qp: QpTranscription, first: QpData) -> None:
        import qpsolvers

        if self.solver not in qpsolvers.available_solvers:
            raise ValueError(f"qp solver {self.solver!r} is not installed "
                             f"(available: {', '.join(qpsolvers.available_solvers)})")  # fmt: skip
        self._qp = qp
        self.name = self.solver
        self._dense = self.solver in qpsolvers.dense_solvers
        scale = np.ones(qp.n)
        scale[qp.w_index] = np.tile(qp.problem.ub - qp.problem.lb, qp.N)
        self._scale = scale
        self._S = sp.diags(scale, format="csc")

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def solve(self, data: QpData) -> QpResult:
        import qpsolvers

        qp = self._qp
        assert qp is not None
        tic = time.perf_counter()
        P, A = qp.matrices(data)
        S, scale = self._S, self._scale  # the QP in d~ = d / scale (see the class docstring)
        P_full: Any
        A_eq: Any
        if self._dense:  # the same products entry by entry, without sparse-matrix overhead
            upper = P.toarray()
            P_full = scale[:, None] * (upper + np.triu(upper, k=1).T) * scale
            A_eq = A[: qp.n_eq].toarray() * scale
        else:
            P_full = (S @ (P + sp.triu(P, k=1).T) @ S).tocsc()
            A_eq = (A[: qp.n_eq] @ S).tocsc()
        lb = np.full(qp.n, -np.inf)
        ub = np.full(qp.n, np.inf)
        lb[qp.w_index] = data.lower[qp.n_eq :]
        ub[qp.w_index] = data.upper[qp.n_eq :]
        problem = qpsolvers.Problem(P_full, scale * data.q, A=A_eq, b=data.lower[: qp.n_eq],
                                    lb=lb / scale, ub=ub / scale)  # fmt: skip
        mid = time.perf_counter()
        try:
            sol = qpsolvers.solve_problem(problem, solver=self.solver,
                                          **HIGH_ACCURACY.get(self.solver, {}))  # fmt: skip
            ok = bool(sol.found) and sol.x is not None and bool(np.all(np.isfinite(sol.x)))
        except Exception as exc:  # backends raise their own types on numerical trouble
            toc = time.perf_counter()
            return QpResult(np.zeros(qp.n), np.zeros(qp.m), False, f"error: {exc}", 0,
                            mid - tic, toc - mid)  # fmt: skip
        toc = time.perf_counter()
        if not ok:
            return QpResult(np.zeros(qp.n), np.zeros(qp.m), False, "not found", 0, mid - tic,
                            toc - mid)  # fmt: skip
        y = np.zeros(qp.m)
        y[: qp.n_eq] = sol.y if sol.y is not None else 0.0
        if sol.z_box is not None:
            y[qp.n_eq :] = (np.asarray(sol.z_box) / scale)[qp.w_index]
        d = scale * np.asarray(sol.x, float)
        return QpResult(d, y, True, "solved", 0, mid - tic, toc - mid)


def for_sqp(rti: bool, solver: str) -> QpsolversBackend:
    """qpsolvers' ``solver`` for an SQP (the same for the real-time iteration)."""
    return QpsolversBackend(solver=solver)
