"""The SQP's iterations in Python (the module docstring of :mod:`solvers.sqp.solver`
states the method): the loop for the QP backends without a C solver (qpsolvers' backends,
DAQP, HPIPM, qpOASES, cvxpy) and where the functions are not compiled; the backends with
one (``riccati``, ``osqp``) run the same iterations in the C engine of
:mod:`solvers.sqp.engine`.

:class:`SqpLoop` holds the loop's methods; :class:`~solvers.sqp.solver.SqpSolver` is the
solver that has them, with its options and set-up.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from formulations.problem import Problem
from solvers.base import FloatArray, SolveResult, Status, Stopwatch
from solvers.sqp.backends import QpBackend
from solvers.sqp.backends.base import QpResult, TimeLimitedQp
from solvers.sqp.backends.riccati_backend import RiccatiBackend
from solvers.sqp.transcription import QpData, QpTranscription
from solvers.warmstart import within_bounds

STEP_FLOOR = 1e-7
"""A QP step below this (fraction of each input's range; m, rad, m/s for states) with a
KKT residual within 100x of the tolerance counts as converged to working precision: an
inexact QP solver can otherwise stall just above ``kkt_tol`` (docs/solvers.md, "The SQP's
settings")."""

Step = tuple[FloatArray, float, QpData | None]
"""A step of the loop: (direction, length, the linearisation at the new point or None)."""
Stop = tuple[Status, str]
"""Where the loop stops: (status, message)."""
LineSearch = tuple[FloatArray, float, dict[str, float], QpData | None]
"""What the line search found: (direction, length, time split, linearisation or None)."""


@dataclass
class SqpState:
    """The Python loop's state between iterations.

    ``z`` (n,) the iterate, ``y`` (m,) the last QP's multipliers (None before the first
    QP), ``rho`` (n_eq,) the merit's penalties, ``kkt`` and ``feas`` the last convergence
    measures, ``J`` the cost at the last linearisation, ``reinit`` whether the warm start
    may still be re-initialised, ``gn_phase`` whether Gauss-Newton QPs are taken (cold
    start), and the counters (``exact_qps``: the Python loop's exact QPs by the Riccati
    active set where the convexification had to shift a free input) and time split (s)
    of the solve so far; ``reinitialised`` whether the warm start was re-initialised."""

    z: FloatArray
    rho: FloatArray
    y: FloatArray | None = None
    kkt: float = math.nan
    feas: float = math.nan
    J: float = math.nan
    nit: int = 0
    reinit: bool = False
    gn_phase: bool = False
    qp_iterations: int = 0
    gn_qps: int = 0
    exact_qps: int = 0
    t_lin: float = 0.0
    t_build: float = 0.0
    t_qp: float = 0.0
    reinitialised: bool = False
    watch: Stopwatch = field(default_factory=lambda: Stopwatch(None))


class SqpLoop:
    """The Python loop's methods (module docstring), on the attributes declared below (the
    options and set-up of :class:`~solvers.sqp.solver.SqpSolver`)."""

    hessian: str
    indefinite: str
    rti: bool
    reinit_defect: float
    gn_phase_kkt: float
    gn_phase_feas: float
    kkt_tol: float
    feas_tol: float
    max_iter: int
    _problem: Problem
    _qp: QpTranscription | None
    _backend: QpBackend | None
    _budget: float | None
    _time_limited: TimeLimitedQp | None
    _exact_qp: RiccatiBackend | None
    _scale: FloatArray
    _rho_vec: FloatArray

    def kkt_residual(self, data: QpData, y: FloatArray) -> float:
        """Scaled stationarity of the NLP at the linearisation point of ``data``."""
        assert self._qp is not None
        r = data.gradient_or_q() + self._qp.A_transpose_times(data, y)
        return float(np.max(np.abs(r) * self._scale)) / max(1.0, abs(data.J))

    def _iterate(self, state: SqpState, xi0: FloatArray, alpha: float,
                 y_start: FloatArray | None) -> SolveResult:  # fmt: skip
        """The SQP loop (module docstring) from ``state``, updated in place."""
        self._rho_vec = state.rho
        status, message = Status.ITERATION_LIMIT, "iteration limit"
        accepted: QpData | None = None  # the line search's linearisation at the new z
        while True:
            data = accepted if accepted is not None else self._linearise(state, xi0, alpha,
                                                                          y_start)  # fmt: skip
            accepted = None
            if self._reinitialised(state, data, xi0):
                continue
            stop = self._stop_before_step(state, data)
            if stop is not None:
                status, message = stop
                break
            step = self._step(state, data, xi0, alpha)
            if isinstance(step, tuple) and isinstance(step[0], Status):
                status, message = step
                break
            d, t, accepted = step
            state.z = state.z + t * d
            state.nit += 1
            state.watch.lap()
            if self.rti:  # the budget is the method: no linearisation after the step
                status, message = Status.SUCCESS, "real-time iteration"
                break
        state.rho = self._rho_vec
        return self._result(state, status, message)

    def _linearise(self, state: SqpState, xi0: FloatArray, alpha: float,
                   y_start: FloatArray | None) -> QpData:  # fmt: skip
        """The QP data at ``state.z`` (multipliers: the last QP's, else ``y_start``)."""
        assert self._qp is not None
        tic = time.perf_counter()
        data = self._qp.linearise(state.z, xi0, alpha,
                                  state.y if state.y is not None else y_start)  # fmt: skip
        state.t_lin += time.perf_counter() - tic
        return data

    def _reinitialised(self, state: SqpState, data: QpData, xi0: FloatArray) -> bool:
        """Record the cost and defect of ``data``; True when a warm start's nodes drifted
        beyond ``reinit_defect`` and ``state.z`` was replaced by the rollout of its inputs
        (to be linearised again)."""
        assert self._qp is not None
        state.J = data.J
        feas = state.feas = float(np.max(np.abs(data.c)))
        reinit, state.reinit = state.reinit, False
        if reinit and not feas <= self.reinit_defect:
            inputs = self._qp.unpack(state.z)[1]
            state.z = self._qp.pack(self._problem.rollout(xi0, inputs), inputs)
            state.gn_phase = self.hessian == "exact"
            state.reinitialised = True
            return True
        return False

    def _stop_before_step(self, state: SqpState, data: QpData) -> tuple[Status, str] | None:
        """The status at which the loop stops before another QP (non-finite data,
        converged, iteration cap, time budget), or None to go on."""
        if not (math.isfinite(data.J) and math.isfinite(state.feas)):
            return Status.NUMERICAL_ERROR, "non-finite cost or constraints"
        if state.y is not None:
            state.kkt = self.kkt_residual(data, state.y)
            if state.kkt <= self.kkt_tol and state.feas <= self.feas_tol:
                return Status.SUCCESS, "converged"
        if state.nit == self.max_iter:
            return Status.ITERATION_LIMIT, "iteration limit"
        if state.nit and not state.watch.another():
            return Status.DEADLINE, "time budget: last accepted iterate"
        return None

    def _step(self, state: SqpState, data: QpData, xi0: FloatArray, alpha: float
              ) -> Stop | Step:  # fmt: skip
        """One QP and its globalisation: ``(d, t, accepted)`` (the step, its length and the
        line search's linearisation at the new point, None without one), or the status at
        which the loop stops (a failed QP or line search, converged to working
        precision)."""
        qp = self._qp
        assert qp is not None
        kkt, feas = state.kkt, state.feas
        data, result, solver = self._solve_qp(state, data)
        if not result.ok:
            timed_out = result.timed_out and self._budget is not None
            return (
                Status.DEADLINE if timed_out else Status.FAILED,
                f"QP {result.status}" + (": last accepted iterate" if timed_out else ""),
            )
        d = result.d
        y = state.y = qp.nlp_multipliers(data, result.d, result.y)
        if self.rti:  # the step is the plan: no later QP pulls its inputs back
            return self._into_box(data, d), 1.0, None
        if (kkt <= 100 * self.kkt_tol and feas <= self.feas_tol
                and float(np.max(np.abs(d) / self._scale)) <= STEP_FLOOR):  # fmt: skip
            return Status.SUCCESS, "converged to working precision"
        outcome = self._line_search(data, state.z, d, y, xi0, alpha, solver)
        if outcome is None:
            return Status.NUMERICAL_ERROR, "line search failed"
        d, t, extra, accepted = outcome
        state.t_lin += extra.get("merit_s", 0.0)
        state.t_build += extra.get("build_s", 0.0)
        state.t_qp += extra.get("solve_s", 0.0)
        state.qp_iterations += int(extra.get("iterations", 0))
        return d, t, accepted

    def _solve_qp(self, state: SqpState, data: QpData) -> tuple[QpData, QpResult, QpBackend]:
        """The iteration's QP and its solution: the Gauss-Newton one in the cold start's
        phase, where the convexification shifted a free input the exact QP by the Riccati
        active set (:meth:`_by_riccati`) or the Gauss-Newton one, and where unconvexified
        exact blocks are not definite the Gauss-Newton one; (the QP, its result, the solver
        that solved it)."""
        qp, backend = self._qp, self._backend
        assert qp is not None and backend is not None
        y, kkt, feas = state.y, state.kkt, state.feas
        near = y is not None and kkt <= self.gn_phase_kkt and feas <= self.gn_phase_feas
        if state.gn_phase and near:  # exact Hessian only once near a KKT point
            state.gn_phase = False
        gauss_newton = state.gn_phase or (data.shifted and self.indefinite == "gauss-newton")
        solver: QpBackend = backend
        result: QpResult | None = None
        if gauss_newton and not state.gn_phase and self._exact_qp is not None:
            found = self._by_riccati(state, data)
            if found is not None:
                data, result = found
                solver, gauss_newton = self._exact_qp, False
        if gauss_newton:
            data = qp.gauss_newton(data)
            state.gn_qps += 1
        if result is None:
            if self._time_limited is not None:
                self._time_limited.set_time_limit(state.watch.remaining())
            result = backend.solve(data)
        if result.not_definite and self.hessian == "exact" and not gauss_newton:
            # unconvexified exact blocks whose reduced Hessian is not definite: the
            # Gauss-Newton QP instead (``indefinite``), as sqp_engine.c does
            state.t_build += result.build_s
            state.t_qp += result.solve_s
            state.qp_iterations += result.iterations
            data = qp.gauss_newton(data)
            state.gn_qps += 1
            result = backend.solve(data)
        state.t_build += result.build_s
        state.t_qp += result.solve_s
        state.qp_iterations += result.iterations
        return data, result, solver

    def _by_riccati(self, state: SqpState, data: QpData) -> tuple[QpData, QpResult] | None:
        """Where the convexification had to shift a free input (``data.shifted``): the QP
        and its solution by the Riccati active set: the exact QP unconvexified (its test is
        the reduced Hessian of the inputs its own solution leaves free, where the sweep's
        is that of the inputs the last QP held), else the Gauss-Newton QP; None if it
        solves neither (the backend then takes the Gauss-Newton QP)."""
        qp, solver = self._qp, self._exact_qp
        assert qp is not None and solver is not None
        for kind in ("exact", "gauss-newton"):
            attempt = qp.unconvexified(data) if kind == "exact" else qp.gauss_newton(data)
            result = solver.solve(attempt)
            if kind == "gauss-newton":
                state.gn_qps += 1
            if result.ok:
                state.exact_qps += kind == "exact"
                return attempt, result
            state.t_build += result.build_s
            state.t_qp += result.solve_s
            state.qp_iterations += result.iterations
        return None

    def _result(self, state: SqpState, status: Status, message: str) -> SolveResult:
        """The solve's result from the loop's final ``state``."""
        assert self._qp is not None
        # QP solutions meet the boxes to the QP's tolerance: round-off is projected
        states, inputs = self._qp.unpack(state.z)
        inputs = within_bounds(self._problem, inputs)
        info = {"kkt": state.kkt, "feasibility": state.feas, "linearise_s": state.t_lin,
                "qp_build_s": state.t_build, "qp_solve_s": state.t_qp,
                "qp_iterations": float(state.qp_iterations),
                "gauss_newton_qps": float(state.gn_qps),
                "exact_riccati_qps": float(state.exact_qps),
                "reinitialised": float(state.reinitialised)}  # fmt: skip
        return SolveResult(x=inputs, states=states, fun=state.J, status=status, nit=state.nit,
                           message=message, info=info, warm=state.y)  # fmt: skip

    def _into_box(self, data: QpData, d: FloatArray) -> FloatArray:
        """The QP step with its inputs projected onto the QP's boxes
        ``lb - w <= d_w <= ub - w``: a backend meets them only to its tolerance, and the
        RTI's one step goes to the plant as it is. The RTI only: in the iterating SQP the
        next QP's box pulls the inputs back, while projecting every step would break the
        linearised dynamics by the QP's box error (docs/solvers.md, "The SQP's
        settings")."""
        qp = self._qp
        assert qp is not None
        out = d.copy()
        box = slice(qp.n_eq, None)
        out[qp.w_index] = np.clip(d[qp.w_index], data.lower[box], data.upper[box])
        return out

    def _start_multipliers(self, warm_start: SolveResult | None, shift: bool
                           ) -> FloatArray | None:  # fmt: skip
        """The warm start's multipliers, dynamics rows advanced by one stage if ``shift``."""
        qp = self._qp
        if warm_start is None or not isinstance(warm_start.warm, np.ndarray) or qp is None:
            return None
        y = warm_start.warm.copy()
        if not shift:
            return y
        nx, n_eq = qp.nx, qp.n_eq
        # the dynamics rows one stage on, the last one kept (as a slice copy: no vstack)
        y[nx : n_eq - nx] = warm_start.warm[2 * nx : n_eq]
        return y

    def _merit(self, J: float, c: FloatArray) -> float:
        return J + float(self._rho_vec @ np.abs(c))

    def _line_search(self, data: QpData, z: FloatArray, d: FloatArray, y: FloatArray,
                     xi0: FloatArray, alpha: float, solver: QpBackend
                     ) -> LineSearch | None:  # fmt: skip
        """(direction, step length, time split, linearisation at the full step if that was
        accepted) by Armijo backtracking on the merit, trying a second-order correction
        before the first cut (by ``solver``, the step's QP solver); None if it fails.

        The full step is tried by linearising there (its cost and defects are the merit's
        parts): it is accepted at almost every warm-started iteration, and then the next
        iteration reuses that linearisation instead of evaluating the merit and then
        linearising at the same point."""
        qp = self._qp
        assert qp is not None
        n_eq = qp.n_eq
        self._rho_vec = np.maximum(self._rho_vec, 1.1 * np.abs(y[:n_eq]) + 1e-8)
        merit = self._merit(data.J, data.c)
        grad = data.gradient_or_q()
        slope = float(grad @ d) - float(self._rho_vec @ np.abs(data.c))
        tiny = 1e3 * np.finfo(float).eps * max(1.0, abs(merit))
        extra: dict[str, float] = {}
        tic = time.perf_counter()
        trial = qp.linearise(z + d, xi0, alpha, y)
        if self._merit(trial.J, trial.c) <= merit + 1e-4 * slope or -slope <= tiny:
            extra["merit_s"] = time.perf_counter() - tic
            return d, 1.0, extra, trial
        corrected = self._correction(data, trial, z, d, xi0, alpha, solver, merit + 1e-4 * slope,
                                     extra, tic)  # fmt: skip
        if corrected is not None:
            return corrected, 1.0, extra, None
        tic = time.perf_counter()
        t = 0.5
        for _ in range(30):
            J_t, c_t = qp.merit_parts(z + t * d, xi0, alpha)
            if self._merit(J_t, c_t) <= merit + 1e-4 * t * slope:
                extra["merit_s"] += time.perf_counter() - tic
                return d, t, extra, None
            t *= 0.5
        return None

    def _correction(self, data: QpData, trial: QpData, z: FloatArray, d: FloatArray,
                    xi0: FloatArray, alpha: float, solver: QpBackend, target: float,
                    extra: dict[str, float], tic: float) -> FloatArray | None:  # fmt: skip
        """The second-order correction's step (the same QP with ``A d_total = A d - c(z +
        d)``) where its merit is at most ``target``, else None; not with a convexified QP,
        whose added linear terms hold for the original right-hand side. ``extra`` gets the
        time split (``tic``: when the merit's clock started)."""
        qp = self._qp
        assert qp is not None
        n_eq = qp.n_eq
        if data.correction is not None:
            extra["merit_s"] = time.perf_counter() - tic
            return None
        A_d = qp.A_times(data, d)
        soc = dataclasses.replace(data, lower=data.lower.copy(), upper=data.upper.copy())
        soc.lower[:n_eq] = soc.upper[:n_eq] = A_d[:n_eq] - trial.c
        extra["merit_s"] = time.perf_counter() - tic
        result = solver.solve(soc)
        extra.update(build_s=result.build_s, solve_s=result.solve_s,
                     iterations=float(result.iterations))  # fmt: skip
        if not result.ok:
            return None
        tic = time.perf_counter()
        J_s, c_s = qp.merit_parts(z + result.d, xi0, alpha)
        extra["merit_s"] += time.perf_counter() - tic
        return result.d if self._merit(J_s, c_s) <= target else None
