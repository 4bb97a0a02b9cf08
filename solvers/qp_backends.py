"""QP backends for the SQP: OSQP set up once and updated in place, or any qpsolvers solver.

Every backend solves ``min 1/2 d^T P d + q^T d  s.t.  l <= A d <= u`` on the fixed sparsity
of :class:`~solvers.qp_transcription.QpTranscription` and returns the primal step and the
row multipliers ``y`` in OSQP's convention (``P d + q + A^T y = 0``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from formulations.errors import ConfigError
from solvers.osqp_native import NativeOsqp, osqp_library
from solvers.qp_result import QpBackend, QpResult
from solvers.qp_transcription import QpData, QpTranscription

__all__ = ["QpBackend", "QpResult", "make_backend"]


@dataclass
class OsqpBackend:
    """OSQP, set up once on the fixed pattern and updated by value every iteration.

    The QP is equilibrated before OSQP sees it, rows by their largest entry and variables
    by a fixed diagonal: for the Gauss-Newton QP the inverse square root of P's diagonal at
    set-up (Jacobi; forces in N and positions in m differ by 1e8 in curvature: measured on
    the paper's first QP, this cut OSQP's iterations from 5550 to 1100 at eps 1e-7 and made
    polishing succeed); for the convexified exact-Hessian QP, whose state blocks are rank
    deficient, the inputs by a tenth of their range (Jacobi there made OSQP fail; floored
    Jacobi on the states failed the first Gauss-Newton QP at N = 80). Measured on the
    closed-loop QPs of paper and paper-ff (beta = 1): a tenth instead of a hundredth cut
    the mean ADMM iterations from 55 and 86 to 23 and 28, polishing succeeding in all.
    ``eps`` = 3e-3 (checked every 5 ADMM iterations) is enough for ADMM to find the
    active set that polishing then solves exactly: measured on 230 closed-loop QPs (paper,
    beta = 1), eps 1e-3 and 3e-3 polish to the same solutions (and to DAQP's, where it is
    unique), 3e-3 in 25 ADMM iterations instead of 40 (1e-2: polishing failed in 1.3 %).
    Each QP starts ADMM from ``d = 0`` with the last QP's multipliers: the step shrinks
    to 0 as the SQP converges while the multipliers settle (75 -> 40 iterations against
    starting from the last step). Earlier, in closed loop (paper and paper-ff, beta = 1),
    eps 1e-3, 1e-4 and 1e-5 gave identical scores. Polishing refines 3 times on the
    exact-Hessian QP (OSQP's default; 10 before): the same polish successes, 10 % less time
    a QP, sqp scores equal to 12 digits; and 10 times on the Gauss-Newton QP, whose line
    search needs the accuracy (measured, sqp-gn, paper-ff, alpha = 0.99: 3 refinements
    failed 20 solves, 14 of them in the line search; 10 refinements failed 7). The RTI has
    no line search and asks for 3 (``make_backend``'s ``osqp_refine``): measured
    interleaved, 0.493 -> 0.447 ms a step, path RMS within 1.1e-6 relative, and over 10 far
    starts in each of four scenarios no more failed solves (figure-eight 2 -> 0). OSQP's own
    Ruiz equilibration is redone at every matrix update: 4 iterations on the exact-Hessian
    QP (10 is OSQP's default) cut the update from 0.095 to 0.064 ms a QP with the same ADMM
    iterations and polish successes; on the Gauss-Newton QP 4 doubled the ADMM iterations,
    so it keeps 10. When polishing
    fails, the QP is re-solved once at ``eps_retry``, warm-started, and that solution is
    accepted (polished or not).

    OSQP is called through its C API (:mod:`solvers.osqp_native`: the same library, the same
    settings and steps) where that builds, else through its Python interface; ``native``
    False forces the latter. Measured (paper, N = 10, beta = 1, the SQP's QPs): the Python
    interface's conversions cost about 40 us a QP, and only the C API lets the SQP's C
    iterations (:mod:`solvers.sqp_fused`) call OSQP.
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
                "polish_refine_iter": self._refine, "ruiz_iterations": self._ruiz,
                "equilibration": "jacobi variables, max-norm rows",
                "interface": "C API" if self._native is not None else "Python"}  # fmt: skip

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
        """The C API's solver and handle (:class:`~solvers.stage_qp.NativeStageQp`), or None
        through the Python interface."""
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


HIGH_ACCURACY: dict[str, dict[str, Any]] = {
    "proxqp": {"eps_abs": 1e-10, "eps_rel": 0.0},
    "scs": {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iters": 200_000},
    "osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200_000, "polishing": True},
}
"""Settings for first-order backends whose defaults (~1e-4..1e-6) leave steps too
inaccurate for the SQP line search near convergence (measured: proxqp and scs at their
defaults reached the optimum's cost to 1e-10 and then failed the line search)."""


@dataclass
class QpsolversBackend:
    """Any solver that ``qpsolvers`` reaches; equality rows and input boxes are passed
    as ``A d = b`` and ``lb <= d <= ub`` (no warm start: the API has none in common).
    Active-set and interior-point backends run at their defaults; first-order ones at
    :data:`HIGH_ACCURACY`.

    The inputs are passed scaled by their ranges (``d_w = range * d~_w``), as OSQP's are:
    measured on the convexified QP of ``sqp[qp=daqp]`` (paper-ff, alpha = 0.99, step 4),
    DAQP on the unscaled QP (P's diagonal from 1e-3 per N^2 to 6e5 per m^2, 77 of its 117
    eigenvalues zero) stopped with a stationarity residual of 1e-6 and a step of 1.4e-8 of
    the input range where the QP's solution (Clarabel, ProxQP, PIQP) is 3.5e-5: the SQP
    crawled to its 100-iteration cap at 181 of 200 steps. Scaled, DAQP's residual is 2e-12
    and its step Clarabel's."""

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
        P_full = (S @ (P + sp.triu(P, k=1).T) @ S).tocsc()
        A_eq = (A[: qp.n_eq] @ S).tocsc()
        lb = np.full(qp.n, -np.inf)
        ub = np.full(qp.n, np.inf)
        lb[qp.w_index] = data.lower[qp.n_eq :]
        ub[qp.w_index] = data.upper[qp.n_eq :]
        if self._dense:
            P_full, A_eq = P_full.toarray(), A_eq.toarray()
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


OWN_BACKENDS = ("osqp", "daqp-condensed", "hpipm", "riccati", "qpoases", "cvxpy")


def check_backend_name(name: str) -> str:
    """``name`` if it is a QP backend this machine has, else a ConfigError listing them."""
    import qpsolvers

    known = [*OWN_BACKENDS, *(s for s in qpsolvers.available_solvers if s != "osqp")]
    if name not in known:
        raise ConfigError(f"qp_solver: unknown or not installed {name!r} "
                          f"(available: {', '.join(known)})")  # fmt: skip
    return name


def make_backend(name: str, osqp_max_iter: int | None = None,
                 osqp_refine: int | None = None) -> QpBackend:  # fmt: skip
    """``osqp`` (in-place updates; ``osqp_max_iter`` caps its ADMM iterations,
    ``osqp_refine`` sets its polish refinements) or the name of any installed qpsolvers
    backend."""
    check_backend_name(name)
    if name == "osqp":
        backend = OsqpBackend(polish_refine_iter=osqp_refine)
        if osqp_max_iter is not None:
            backend.max_iter = osqp_max_iter
        return backend
    if name == "daqp-condensed":
        from solvers.qp_condensed import CondensedDaqpBackend

        return CondensedDaqpBackend()
    if name == "hpipm":
        from solvers.qp_hpipm import HpipmBackend

        return HpipmBackend()
    if name == "riccati":
        from solvers.qp_riccati import RiccatiBackend

        return RiccatiBackend()
    if name == "qpoases":
        from solvers.qp_qpoases import CondensedQpoasesBackend

        return CondensedQpoasesBackend()
    if name == "cvxpy":
        from solvers.sqp_cvxpy import CvxpyBackend

        return CvxpyBackend()
    return QpsolversBackend(solver=name)
