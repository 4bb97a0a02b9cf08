"""The SQP's QP by OSQP, set up once on the fixed pattern and updated in place."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from solvers.base import FloatArray
from solvers.sqp.backends.base import QpResult
from solvers.sqp.backends.osqp_native import NativeOsqp, osqp_library
from solvers.sqp.backends.riccati_backend import RiccatiBackend
from solvers.sqp.transcription import QpData, QpTranscription

Scaling = tuple[FloatArray, FloatArray, FloatArray, FloatArray]
"""The equilibration: variables' ``s``, rows' ``r``, P's and A's value factors."""


@dataclass
class OsqpBackend:
    """OSQP, set up once on the fixed pattern and updated by value every iteration.

    The QP is equilibrated before OSQP sees it: rows by their largest entry; variables by
    the inverse square root of P's diagonal at set-up on the Gauss-Newton QP (Jacobi), by
    a tenth of their range for the inputs only on the convexified exact-Hessian QP (its
    state blocks are rank deficient). ADMM runs to ``eps`` (abs and rel, checked every
    ``check_termination`` iterations) from ``d = 0`` with the last QP's multipliers, then
    polishes (3 refinements on the exact-Hessian QP, 10 on the Gauss-Newton QP unless
    ``polish_refine_iter`` says otherwise); OSQP's own Ruiz equilibration, redone at every
    update, runs 4 iterations on the exact-Hessian QP and 10 on the Gauss-Newton QP. When
    polishing fails, the QP is re-solved once at ``eps_retry``, warm-started, and that
    solution is accepted. With ``polish="riccati"`` (the iterating SQP's choice, with
    ``eps`` 0.1: :func:`for_sqp`) the polish is the Riccati recursion on the stage blocks
    with the inputs that ADMM holds on a bound fixed there, accepted when its optimality
    test passes (free inputs in their boxes, held ones' multipliers of the right sign:
    then it is the QP's exact solution), else OSQP polishes as above
    (``native/osqp_qp.c``). OSQP is called through its C API
    (:mod:`solvers.sqp.backends.osqp_native`), built with gcc on first use: without gcc
    the backend cannot be set up (RuntimeError). The measurements behind these settings:
    docs/solvers.md, "OSQP's settings".
    """

    eps: float = 3e-3
    eps_retry: float = 1e-8
    max_iter: int = 100_000
    check_termination: int = 5
    polish_refine_iter: int | None = None
    """None: 3 on the convexified exact-Hessian QP, 10 on the Gauss-Newton QP (see above)."""
    ruiz_iterations: int | None = None
    """OSQP's own equilibration iterations, redone at every update (None: 4 on the
    convexified exact-Hessian QP, 10 on the Gauss-Newton QP; see above)."""
    rho: float = 0.1
    """OSQP's initial ADMM penalty (its default)."""
    polish: Literal["osqp", "riccati"] = "osqp"
    """Whose polish: OSQP's (its reduced KKT system) or the Riccati recursion's (above)."""
    name: str = "osqp"
    time_limit: float | None = field(default=None, init=False, repr=False)
    """OSQP's ``time_limit`` for the next solves (s; None: none), set by the SQP."""
    _refine: int | None = field(default=None, init=False, repr=False)
    _ruiz: int | None = field(default=None, init=False, repr=False)
    _native: NativeOsqp | None = field(default=None, init=False, repr=False)

    def settings(self) -> dict[str, Any]:
        return {"backend": "osqp", "eps_abs": self.eps, "eps_rel": self.eps,
                "eps_retry": self.eps_retry, "polishing": True, "max_iter": self.max_iter,
                "check_termination": self.check_termination, "warm_start": "x = 0, last y",
                "rho": self.rho,
                "polish": self._polish(), "polish_refine_iter": self._refine,
                "ruiz_iterations": self._ruiz,
                "equilibration": "jacobi variables, max-norm rows",
                "interface": "C API"}  # fmt: skip

    def _polish(self) -> str:
        """Whose polish this solver runs."""
        if self.polish == "riccati":
            return "riccati on OSQP's active set, else OSQP's"
        return "osqp"

    def setup(self, qp: QpTranscription, first: QpData) -> None:
        """Equilibrate on ``first`` (see the class docstring) and set OSQP up in C on it;
        RuntimeError where the C API cannot be built."""
        library = osqp_library()
        exact = qp.hessian == "exact"
        # per QP kind (see the class docstring): polish refinements, OSQP's own scaling
        # iterations (redone at every update), the variable scaling below
        self._refine = self.polish_refine_iter or (3 if exact else 10)
        self._ruiz = (
            self.ruiz_iterations if self.ruiz_iterations is not None else (4 if exact else 10)
        )
        self._native = NativeOsqp(library, qp, first, self.scaling(qp, first), self.options())
        if self.polish == "riccati":
            ranges = qp.problem.ub - qp.problem.lb  # the Riccati active set's tolerances:
            self._native.polish_by_riccati(ranges, RiccatiBackend.tol_bound,
                                           RiccatiBackend.tol_dual)  # fmt: skip

    def options(self) -> tuple[float, float, int, int, int, int, float]:
        """OSQP's settings as ``native/osqp_qp.c`` takes them (after :meth:`setup`)."""
        assert self._refine is not None and self._ruiz is not None
        return (self.eps, self.eps_retry, self.max_iter, self.check_termination,
                self._refine, self._ruiz, self.rho)  # fmt: skip

    def scaling(self, qp: QpTranscription, first: QpData) -> Scaling:
        """The equilibration on ``first`` (class docstring): the variables' scaling ``s``
        (n), the rows' ``r`` (m), and the factors of P's and A's stored values."""
        P, A = qp.matrices(first)
        diag = np.zeros(qp.n)
        P_rows, P_cols = P.indices, np.repeat(np.arange(qp.n), np.diff(P.indptr))
        on_diag = P_rows == P_cols
        diag[P_rows[on_diag]] = first.P_data[on_diag]
        if qp.hessian != "exact":  # Jacobi; a variable without curvature keeps 1
            s = np.where(diag > 0.0, 1.0 / np.sqrt(np.maximum(diag, 1e-8)), 1.0)
        else:  # convexified blocks are rank-deficient in the states: scale inputs only
            s = np.ones(qp.n)
            s[qp.w_index] = np.tile(qp.problem.ub - qp.problem.lb, qp.N) / 10.0
        A_rows, A_cols = A.indices, np.repeat(np.arange(qp.n), np.diff(A.indptr))
        scaled_A = np.abs(first.A_data * s[A_cols])
        row_max = np.zeros(qp.m)
        np.maximum.at(row_max, A_rows, scaled_A)
        r = 1.0 / np.maximum(row_max, 1e-12)
        return s, r, s[P_rows] * s[P_cols], r[A_rows] * s[A_cols]

    def reset(self) -> None:
        """Set OSQP up afresh: its warm start and adapted rho both carry over solves."""
        self._ready().reset()

    def _ready(self) -> NativeOsqp:
        if self._native is None:
            raise RuntimeError("OsqpBackend used before setup")
        return self._native

    def native_solver(self) -> tuple[int, int] | None:
        """The C API's solver and handle
        (:class:`~solvers.sqp.backends.stage_qp.NativeStageQp`), None before set-up."""
        return None if self._native is None else self._native.solver()

    def set_time_limit(self, seconds: float | None) -> None:
        """OSQP stops its ADMM (and the retry) after ``seconds`` (None: no limit)."""
        self.time_limit = seconds

    def solve(self, data: QpData) -> QpResult:
        result: QpResult = self._ready().solve(data, self.time_limit)
        return result


def for_sqp(rti: bool, qp_max_iter: int | None = None) -> OsqpBackend:
    """OSQP for an SQP: the iterating SQP polishes by the Riccati recursion after ADMM to
    eps 0.1, the real-time iteration, which applies its one QP step without a line search,
    by OSQP with 3 refinements (docs/solvers.md, "OSQP's settings"); ``qp_max_iter`` caps
    ADMM (None: OSQP's 100000 here)."""
    if not rti:
        backend = OsqpBackend(polish="riccati", eps=0.1)
    else:
        backend = OsqpBackend(polish_refine_iter=3)
    if qp_max_iter is not None:
        backend.max_iter = qp_max_iter
    return backend
