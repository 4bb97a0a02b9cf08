"""SQP on successive linearisations (multiple shooting) with OSQP or any QP solver.

Method: sequential quadratic programming on the multiple-shooting transcription; every
iteration solves the sparse QP of :mod:`solvers.sqp.transcription`, with either the
Gauss-Newton Hessian of the least-squares costs (Bock, "Recent advances in parameter
identification techniques for ODE", 1983) or the exact Lagrangian Hessian made convex by
the sparsity-preserving Riccati sweep of :func:`solvers.sqp.transcription.convexify`
(the QP's solution is unchanged where the reduced Hessian is positive definite).
Globalisation: backtracking line search on the weighted
exact-penalty merit ``M(z) = J(z) + sum_i rho_i |c_i(z)|`` with ``rho_i >= 1.1 |y_i|``
(Han 1977; Nocedal and Wright, Numerical Optimization, ch. 18.3), and one second-order
correction before the first cut. The weights are per row because the rows' multipliers
differ by orders of magnitude, and a single penalty cuts the full steps (docs/solvers.md,
"The SQP's settings"). ``sqp`` iterates to a KKT tolerance; ``sqp-rti`` is the real-time iteration
(Diehl, Bock, Schloeder, SIAM J. Control Optim. 43, 2005): one full Gauss-Newton QP step
per sampling instant from the shifted previous solution.

Converged (``sqp``) when, at the current point, with the multipliers of the last QP,
the scaled stationarity ``max_i |q + A^T y|_i s_i / max(1, J)`` is below ``kkt_tol``
(``s_i`` the input's range for inputs, 1 for states) and the dynamics residual is below
``feas_tol``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from formulations.errors import ConfigError
from formulations.problem import Problem
from solvers.base import (
    CORE_TIME,
    FloatArray,
    SolveResult,
    Status,
    Stopwatch,
    check_time_budget,
)
from solvers.sqp.backends import QpBackend, backend_entry, make_backend
from solvers.sqp.backends.base import QpResult, TimeLimitedQp
from solvers.sqp.backends.riccati_backend import RiccatiBackend
from solvers.sqp.backends.stage_qp import NativeStageQp
from solvers.sqp.fused import FusedSqp, Outcome, SqpState
from solvers.sqp.transcription import Hessian, QpData, QpTranscription
from solvers.warmstart import BOX_TOL, cold_start, initial_trajectory, within_bounds

Indefinite = Literal["gauss-newton", "shift"]

FUSED_OUTCOMES = {
    Outcome.CONVERGED: (Status.SUCCESS, "converged"),
    Outcome.WORKING_PRECISION: (Status.SUCCESS, "converged to working precision"),
    Outcome.REAL_TIME: (Status.SUCCESS, "real-time iteration"),
    Outcome.ITERATION_LIMIT: (Status.ITERATION_LIMIT, "iteration limit"),
    Outcome.DEADLINE: (Status.DEADLINE, "time budget: last accepted iterate"),
    Outcome.NON_FINITE: (Status.NUMERICAL_ERROR, "non-finite cost or constraints"),
    Outcome.LINE_SEARCH_FAILED: (Status.NUMERICAL_ERROR, "line search failed"),
}
"""The Python loop's status and message for each way the fused engine ends a solve."""

STEP_FLOOR = 1e-7
"""A QP step below this (fraction of each input's range; m, rad, m/s for states) with a
KKT residual within 100x of the tolerance counts as converged to working precision: an
inexact QP solver can otherwise stall just above ``kkt_tol`` (docs/solvers.md, "The SQP's
settings")."""


@dataclass
class SqpSolver:
    """Gauss-Newton SQP (see module docstring; the measurements behind its defaults are in
    docs/solvers.md, "The SQP's settings").

    Parameters
    ----------
    qp_solver : str
        ``osqp`` (default; matrices updated in place, through OSQP's C API where it
        builds), ``riccati`` (the Riccati-based active set in C:
        :mod:`solvers.sqp.backends.riccati_backend`), ``hpipm``, ``qpoases`` (on the condensed QP),
        ``daqp-condensed`` (the states eliminated, DAQP on the dense input QP:
        :mod:`solvers.sqp.backends.daqp_condensed`), any installed qpsolvers backend (``daqp``,
        ``proxqp``, ``clarabel``, ``piqp``, ``quadprog``, ``highs``, ``scs``), or ``cvxpy`` (a slow
        reference stated from the problem definition).
    hessian : {"exact", "gauss-newton"}
        ``gauss-newton`` ignores the dynamics' curvature ``y^T d^2 h_d``, which is large
        here (the multipliers carry the 1e5 position weights), so it converges only
        linearly; ``exact`` keeps that curvature (convexified, see
        :mod:`solvers.sqp.transcription`) and converges in a few iterations.
    gn_phase_kkt, gn_phase_feas : float
        With ``hessian="exact"``, a cold start (no warm start, or nodes re-initialised)
        takes Gauss-Newton QPs until the KKT residual and the largest defect are both below
        these, then exact ones: far from a KKT point the exact Hessian carries the
        residuals' own curvature and is strongly indefinite. A warm start is near a KKT
        point and goes exact at once.
    indefinite : {"gauss-newton", "shift"}
        What an exact-Hessian iteration does where the convexification has to shift a
        ``G_ww`` in an input the last QP did not hold on a bound (the reduced Hessian is
        not positive definite on the free inputs: far from a strict local minimum; a
        shift on held inputs alone leaves the QP's solution unchanged and is always
        taken first, :func:`~solvers.sqp.transcription.convexify`): take the exact QP
        unconvexified by the Riccati active set where the reduced Hessian of the inputs
        its solution leaves free is positive definite, else the Gauss-Newton QP (by the
        Riccati active set, else by the backend; the default, as ``pmp`` takes the
        Gauss-Newton matrix where its Newton matrix is indefinite, since a shift of every
        input can freeze the applied input), or keep the exact QP shifted on every input.
    rti : bool
        Real-time iteration: one QP per sampling instant, full step.
    kkt_tol, feas_tol : float
        Convergence tolerances (see module docstring). The defect tolerance is 1e-7 (m, rad,
        m/s, rad/s of the prediction model's nodes), not 1e-9: a QP fewer in many solves,
        the scores unchanged.
    max_iter : int
        SQP iterations per solve.
    reinit_defect : float
        If the warm start's largest dynamics defect (m, rad, m/s, rad/s) exceeds this, its
        states are replaced by the Euler rollout of its inputs from the measured state
        (single-shooting re-initialisation): Euler is unstable for large yaw rates, and
        the RTI's defects otherwise grow until the QP is infeasible.
    qp_max_iter : int or None
        Cap on OSQP's ADMM iterations (None: the backend's 100000): a real-time step
        cannot wait for a failing QP.
    compiled : bool
        Compile the functions to C (see :mod:`solvers.compiled`).
    fused : bool
        Run the iterations in C (:mod:`solvers.sqp.fused`: one call a solve, the same
        branches on the same numbers, a fraction of the Python loop's time) when the QP
        backend has a C solver (``osqp`` through its C API, ``riccati``) and the functions
        are compiled; False keeps the Python loop.
    """

    option_units: ClassVar[dict[str, str]] = {
        "qp_solver": "-",
        "hessian": "-",
        "indefinite": "-",
        "rti": "-",
        "reinit_defect": "m, rad, m/s, rad/s (largest defect)",
        "qp_max_iter": "ADMM iterations",
        "gn_phase_kkt": "dimensionless (scaled KKT residual)",
        "gn_phase_feas": "m, rad, m/s, rad/s (largest defect)",
        "kkt_tol": "dimensionless (scaled KKT residual)",
        "feas_tol": "m, rad, m/s, rad/s (largest defect)",
        "max_iter": "SQP iterations",
        "compiled": "-",
        "fused": "-",
    }
    """Each option's unit (solvers.describe)."""

    qp_solver: str = "osqp"
    hessian: Hessian = "exact"
    indefinite: Indefinite = "gauss-newton"
    rti: bool = False
    reinit_defect: float = math.inf
    qp_max_iter: int | None = None
    gn_phase_kkt: float = 1e-2
    gn_phase_feas: float = 1e-2
    kkt_tol: float = 1e-8
    feas_tol: float = 1e-7
    max_iter: int = 100
    compiled: bool = True
    fused: bool = True
    name: str = "sqp"
    _qp: QpTranscription | None = field(default=None, repr=False)
    _backend: QpBackend | None = field(default=None, repr=False)
    _budget: float | None = field(default=None, repr=False)
    _fused: FusedSqp | None = field(default=None, repr=False)
    _time_limited: TimeLimitedQp | None = field(default=None, repr=False)
    """The backend where it takes a time limit (found once at set-up, not per QP)."""
    _exact_qp: RiccatiBackend | None = field(default=None, repr=False)

    def set_time_budget(self, seconds: float | None) -> None:
        """Wall time (s) a solve may take (None: no budget): another SQP iteration starts
        only while the time so far plus the longest iteration so far fits, and a QP
        backend with a time limit (OSQP) gets what is left; out of time, the last accepted
        iterate (inputs inside their boxes) is returned with status DEADLINE."""
        self._budget = check_time_budget(seconds)

    def __post_init__(self) -> None:
        entry = backend_entry(self.qp_solver)  # a bad backend fails here, before any run
        if self.hessian not in entry.hessians:
            raise ConfigError(f"hessian: qp_solver {self.qp_solver!r} takes "
                              f"{' or '.join(entry.hessians)}, not {self.hessian!r}")  # fmt: skip

    def _backend_options(self) -> dict[str, Any]:
        """The backend options of this SQP that its QP backend reads."""
        given = {"qp_max_iter": self.qp_max_iter}
        return {k: v for k, v in given.items() if k in backend_entry(self.qp_solver).reads}

    def settings(self) -> dict[str, Any]:
        backend = self._backend.settings() if self._backend is not None else {}
        evaluation = self._qp.evaluation if self._qp is not None else "?"
        return {
            "qp_solver": self.qp_solver, "hessian": self.hessian, "rti": self.rti,
            "indefinite": self.indefinite,
            "kkt_tol": self.kkt_tol, "gn_phase_kkt": self.gn_phase_kkt,
            "gn_phase_feas": self.gn_phase_feas, "feas_tol": self.feas_tol,
            "max_iter": self.max_iter,
            "reinit_defect": self.reinit_defect, **self._backend_options(),
            "globalisation": "none (RTI)" if self.rti else "l1 merit line search",
            "evaluation": evaluation,
            "convexification": self._convexification(),
            "iterations_in": "C (sqp_engine.c)" if self._fused is not None else "Python",
            **{f"qp_{k}": v for k, v in backend.items()},
        }  # fmt: skip

    @property
    def library(self) -> Path | None:
        """The compiled library of the linearisation, merit and Euler step (one per
        structure: problems that differ only in their runtime parameters ``theta`` share
        it), None when interpreted or before :meth:`setup`."""
        return self._qp.library if self._qp is not None else None

    def _convexification(self) -> str:
        """How the exact Hessian reaches the QP (see :mod:`solvers.sqp.transcription`)."""
        if self.hessian != "exact":
            return "none (Gauss-Newton)"
        if self._qp is not None and not self._qp.convexified:
            return "none: the backend's Riccati recursion takes the exact blocks"
        return "Riccati sweep (compiled; numpy where a G_ww needs a shift)"

    def setup(self, problem: Problem) -> None:
        if self.indefinite not in ("gauss-newton", "shift"):
            raise ValueError(f"indefinite: expected gauss-newton or shift, got {self.indefinite!r}")
        self._problem = problem
        # a Riccati backend takes the exact blocks unconvexified; the "shift" fallback
        # needs the convexification's shift of every input
        convexified = backend_entry(self.qp_solver).needs_convex or self.indefinite == "shift"
        self._qp = QpTranscription(problem, compiled=self.compiled, hessian=self.hessian,
                                   convexified=convexified)  # fmt: skip
        xi0 = problem.augment(np.array(problem.spec.start))
        states, inputs = cold_start(problem, xi0)
        first = self._qp.linearise(self._qp.pack(states, inputs), xi0, 0.5)
        self._backend = make_backend(self.qp_solver, self.rti, self._backend_options())
        self._backend.setup(self._qp, first)
        self._time_limited = self._backend if isinstance(self._backend, TimeLimitedQp) else None
        scale = np.ones(self._qp.n)
        scale[self._qp.w_index] = np.tile(problem.ub - problem.lb, problem.N)
        self._scale = scale
        self._rho_vec = np.zeros(self._qp.n_eq)
        self._exact_qp = self._exact_qp_solver(first)
        self._fused = None
        native = (self._backend.native_solver()
                  if isinstance(self._backend, NativeStageQp) else None)  # fmt: skip
        if self.fused and native is not None and self._qp.library is not None:
            self._fused = FusedSqp(self._qp, native, self._backend)

    def _exact_qp_solver(self, first: QpData) -> RiccatiBackend | None:
        """The Riccati active set for the exact QPs whose convexification had to shift a
        free input (``indefinite``), or None: not convexified, or it does not build."""
        qp = self._qp
        assert qp is not None
        wanted = qp.convexified and self.hessian == "exact" and self.indefinite == "gauss-newton"
        if not wanted or os.environ.get("MOMPC_NO_COMPILE") == "1":
            return None
        solver = RiccatiBackend()
        try:
            solver.setup(qp, first)
        except (RuntimeError, OSError):
            return None
        return solver

    def reset(self) -> None:
        """Forget the QP backend's internal warm start (penalties restart every solve)."""
        if self._backend is not None:
            self._backend.reset()

    def kkt_residual(self, data: QpData, y: FloatArray) -> float:
        """Scaled stationarity of the NLP at the linearisation point of ``data``."""
        assert self._qp is not None
        r = data.gradient_or_q() + self._qp.A_transpose_times(data, y)
        return float(np.max(np.abs(r) * self._scale)) / max(1.0, abs(data.J))

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        qp = self._qp
        if qp is None or self._backend is None:
            raise RuntimeError("SqpSolver.solve called before setup")
        xi0 = np.asarray(xi0, dtype=float)
        p = self._problem
        if (self._fused is not None and warm_start is not None
                and np.shape(warm_start.states) == (p.N + 1, p.nx)
                and np.shape(warm_start.x) == (p.N, p.nu)):  # fmt: skip
            z = self._fused.warm_start(warm_start.states, warm_start.x, xi0, shift)
        else:
            z = qp.pack(*initial_trajectory(p, xi0, warm_start, shift))
        # only the exact Hessian uses multipliers before the first QP
        y_start = self._start_multipliers(warm_start, shift) if self.hessian == "exact" else None
        state = SqpState(
            z=z, rho=np.zeros(qp.n_eq), reinit=warm_start is not None,
            gn_phase=self.hessian == "exact" and warm_start is None,  # cold: far from a KKT point
            watch=Stopwatch(self._budget),
        )  # fmt: skip
        if self._fused is not None:
            settings = (self.rti, self.max_iter, self.kkt_tol, self.feas_tol,
                        self.reinit_defect, STEP_FLOOR, self.gn_phase_kkt,
                        self.gn_phase_feas)  # fmt: skip
            outcome = self._fused.run(state, xi0, alpha, y_start, settings)
            if outcome is Outcome.QP_FAILED:
                timed_out = self._fused.qp_timed_out and self._budget is not None
                return self._result(state, Status.DEADLINE if timed_out else Status.FAILED,
                                    f"QP {self._fused.qp_status}"
                                    + (": last accepted iterate" if timed_out else ""))  # fmt: skip
            if outcome is not Outcome.HAND_BACK:
                return self._result(state, *FUSED_OUTCOMES[outcome])
            state.handed_back = True
        return self._iterate(state, xi0, alpha, y_start)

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
              ) -> tuple[Status, str] | tuple[FloatArray, float, QpData | None]:  # fmt: skip
        """One QP and its globalisation: ``(d, t, accepted)`` (the step, its length and the
        line search's linearisation at the new point, None without one), or the status at
        which the loop stops (a failed QP or line search, converged to working
        precision)."""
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
        if self._fused is not None:
            states, inputs = self._fused.unpack(state.z, BOX_TOL)
        else:
            states, inputs = self._qp.unpack(state.z)
            inputs = within_bounds(self._problem, inputs)
        info = {"kkt": state.kkt, "feasibility": state.feas, "linearise_s": state.t_lin,
                "qp_build_s": state.t_build, "qp_solve_s": state.t_qp,
                "qp_iterations": float(state.qp_iterations),
                "gauss_newton_qps": float(state.gn_qps),
                "exact_riccati_qps": float(state.exact_qps),
                "handed_back": float(state.handed_back)}  # fmt: skip
        if state.t_engine is not None:
            info[CORE_TIME] = state.t_engine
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

    def _line_search(
        self,
        data: QpData,
        z: FloatArray,
        d: FloatArray,
        y: FloatArray,
        xi0: FloatArray,
        alpha: float,
        solver: QpBackend,
    ) -> tuple[FloatArray, float, dict[str, float], QpData | None] | None:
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
        J_t, c_t = trial.J, trial.c
        if self._merit(J_t, c_t) <= merit + 1e-4 * slope or -slope <= tiny:
            extra["merit_s"] = time.perf_counter() - tic
            return d, 1.0, extra, trial
        # Second-order correction: the same QP with A d_total = A d - c(z + d). Not with a
        # convexified QP, whose added linear terms hold for the original right-hand side.
        result = None
        if data.correction is None:
            A_d = qp.A_times(data, d)
            soc = dataclasses.replace(data, lower=data.lower.copy(), upper=data.upper.copy())
            soc.lower[:n_eq] = soc.upper[:n_eq] = A_d[:n_eq] - c_t
            extra["merit_s"] = time.perf_counter() - tic
            result = solver.solve(soc)
            extra.update(build_s=result.build_s, solve_s=result.solve_s,
                         iterations=float(result.iterations))  # fmt: skip
            tic = time.perf_counter()
        else:
            extra["merit_s"] = time.perf_counter() - tic
            tic = time.perf_counter()
        if result is not None and result.ok:
            J_s, c_s = qp.merit_parts(z + result.d, xi0, alpha)
            if self._merit(J_s, c_s) <= merit + 1e-4 * slope:
                extra["merit_s"] += time.perf_counter() - tic
                return result.d, 1.0, extra, None
        t = 0.5
        for _ in range(30):
            J_t, c_t = qp.merit_parts(z + t * d, xi0, alpha)
            if self._merit(J_t, c_t) <= merit + 1e-4 * t * slope:
                extra["merit_s"] += time.perf_counter() - tic
                return d, t, extra, None
            t *= 0.5
        return None
