"""The SQP's QP by OSQP, set up once on the fixed pattern and updated in place."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from solvers.sqp.backends.base import QpResult
from solvers.sqp.backends.osqp_native import NativeOsqp, osqp_library
from solvers.sqp.backends.riccati_backend import RiccatiBackend
from solvers.sqp.transcription import QpData, QpTranscription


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
    (``native/osqp_qp.c``; the C API only). OSQP is called through its C API
    (:mod:`solvers.sqp.backends.osqp_native`) where that builds, else through its Python
    interface (``native`` False forces the latter). The measurements behind these
    settings: docs/solvers.md, "OSQP's settings".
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
    native: bool = True
    name: str = "osqp"
    time_limit: float | None = field(default=None, init=False, repr=False)
    """OSQP's ``time_limit`` for the next solves (s; None: none), set by the SQP."""
    _solver: Any = field(default=None, repr=False)
    _refine: int | None = field(default=None, init=False, repr=False)
    _ruiz: int | None = field(default=None, init=False, repr=False)
    _native: Any = field(default=None, init=False, repr=False)

    def settings(self) -> dict[str, Any]:
        return {"backend": "osqp", "eps_abs": self.eps, "eps_rel": self.eps,
                "eps_retry": self.eps_retry, "polishing": True, "max_iter": self.max_iter,
                "check_termination": self.check_termination, "warm_start": "x = 0, last y",
                "rho": self.rho,
                "polish": self._polish(), "polish_refine_iter": self._refine,
                "ruiz_iterations": self._ruiz,
                "equilibration": "jacobi variables, max-norm rows",
                "interface": "C API" if self._native is not None else "Python"}  # fmt: skip

    def _polish(self) -> str:
        """Whose polish this solver runs (the Riccati polish needs the C API)."""
        if self.polish == "riccati" and self._native is not None:
            return "riccati on OSQP's active set, else OSQP's"
        return "osqp"

    def setup(self, qp: QpTranscription, first: QpData) -> None:
        import osqp

        self._qp, self._first = qp, first
        exact = qp.hessian == "exact"
        # per QP kind (see the class docstring): polish refinements, OSQP's own scaling
        # iterations (redone at every update), the variable scaling below
        self._refine = self.polish_refine_iter or (3 if exact else 10)
        self._ruiz = (
            self.ruiz_iterations if self.ruiz_iterations is not None else (4 if exact else 10)
        )
        P, A = qp.matrices(first)
        diag = np.zeros(qp.n)
        P_rows, P_cols = P.indices, np.repeat(np.arange(qp.n), np.diff(P.indptr))
        on_diag = P_rows == P_cols
        diag[P_rows[on_diag]] = first.P_data[on_diag]
        if not exact:  # Jacobi; a variable without curvature (a current estimate's) keeps 1
            self._s = np.where(diag > 0.0, 1.0 / np.sqrt(np.maximum(diag, 1e-8)), 1.0)
        else:  # convexified blocks are rank-deficient in the states: scale inputs only
            self._s = np.ones(qp.n)
            self._s[qp.w_index] = np.tile(qp.problem.ub - qp.problem.lb, qp.N) / 10.0
        A_rows, A_cols = A.indices, np.repeat(np.arange(qp.n), np.diff(A.indptr))
        scaled_A = np.abs(first.A_data * self._s[A_cols])
        row_max = np.zeros(qp.m)
        np.maximum.at(row_max, A_rows, scaled_A)
        self._r = 1.0 / np.maximum(row_max, 1e-12)
        self._P_factor = self._s[P_rows] * self._s[P_cols]
        self._A_factor = self._r[A_rows] * self._s[A_cols]
        self._zero = np.zeros(qp.n)
        self._native = None
        library = osqp_library() if self.native else None
        if library is not None:
            scaling = (self._s, self._r, self._P_factor, self._A_factor)
            options = (self.eps, self.eps_retry, self.max_iter, self.check_termination,
                       self._refine, self._ruiz, self.rho)  # fmt: skip
            self._native = NativeOsqp(library, qp, first, scaling, options)
            if self.polish == "riccati":
                ranges = qp.problem.ub - qp.problem.lb  # the Riccati active set's tolerances:
                self._native.polish_by_riccati(ranges, RiccatiBackend.tol_bound,
                                               RiccatiBackend.tol_dual)  # fmt: skip
            return
        P.data = first.P_data * self._P_factor
        A.data = first.A_data * self._A_factor
        self._solver = osqp.OSQP()
        self._solver.setup(
            P=P, q=self._s * first.q, A=A, l=self._r * first.lower, u=self._r * first.upper,
            verbose=False, eps_abs=self.eps, eps_rel=self.eps, polishing=True,
            polish_refine_iter=self._refine, warm_starting=True,
            max_iter=self.max_iter,
            check_termination=self.check_termination, scaling=self._ruiz, rho=self.rho,
        )  # fmt: skip

    def reset(self) -> None:
        """Set OSQP up afresh: its warm start and adapted rho both carry over solves."""
        if self._native is not None:
            self._native.reset()
            return
        self.setup(self._qp, self._first)

    def native_solver(self) -> tuple[int, int] | None:
        """The C API's solver and handle
        (:class:`~solvers.sqp.backends.stage_qp.NativeStageQp`), or None through the Python
        interface."""
        return None if self._native is None else self._native.solver()

    def set_time_limit(self, seconds: float | None) -> None:
        """OSQP stops its ADMM (and the retry) after ``seconds`` (None: no limit)."""
        self.time_limit = seconds

    def _limit(self, seconds: float | None) -> None:
        """Pass a time limit to OSQP (None: OSQP's default 1e10 s, i.e. none; it takes
        positive values only)."""
        self._solver.update_settings(time_limit=1e10 if seconds is None else max(seconds, 1e-9))

    def solve(self, data: QpData) -> QpResult:
        if self._native is not None:
            result: QpResult = self._native.solve(data, self.time_limit)
            return result
        tic = time.perf_counter()
        if self.time_limit is not None:
            self._limit(self.time_limit)
        self._solver.update(
            Px=data.P_data * self._P_factor, Ax=data.A_data * self._A_factor,
            q=self._s * data.q, l=self._r * data.lower, u=self._r * data.upper,
        )  # fmt: skip
        # ADMM from d = 0 and the last QP's y (see the class docstring)
        self._solver.warm_start(x=self._zero)
        mid = time.perf_counter()
        res = self._solver.solve(raise_error=False)
        iterations = int(res.info.iter)
        timed_out = "time limit" in str(res.info.status)
        retried = res.info.status_polish != 1 and not timed_out
        if retried:
            if self.time_limit is not None:
                self._limit(self.time_limit - (time.perf_counter() - tic))
            self._solver.update_settings(eps_abs=self.eps_retry, eps_rel=self.eps_retry)
            res = self._solver.solve(raise_error=False)
            iterations += int(res.info.iter)
            self._solver.update_settings(eps_abs=self.eps, eps_rel=self.eps)
            timed_out = "time limit" in str(res.info.status)
        if self.time_limit is not None:
            self._limit(None)
        toc = time.perf_counter()
        status = str(res.info.status)
        polished = res.info.status_polish == 1
        # solved at eps_retry without a polish is still accurate to ~eps_retry: accept it
        ok = (status == "solved" and (polished or retried) and res.x is not None
              and bool(np.all(np.isfinite(res.x))))  # fmt: skip
        if status == "solved" and not polished:
            status = "solved at eps_retry, polish failed" if ok else "solved, polish failed"
        d = self._s * np.asarray(res.x, dtype=float) if ok else np.zeros(data.q.size)
        y = self._r * np.asarray(res.y, dtype=float) if ok else np.zeros(data.lower.size)
        return QpResult(d, y, ok, status, iterations, mid - tic, toc - mid, timed_out)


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
