"""SQP on successive linearisations (multiple shooting) with OSQP or any QP solver.

Method: sequential quadratic programming on the multiple-shooting transcription; every
iteration solves the sparse QP of :mod:`solvers.sqp.transcription`, with either the
Gauss-Newton Hessian of the least-squares costs (Bock, "Recent advances in parameter
identification techniques for ODE", 1983) or the exact Lagrangian Hessian made convex by
the sparsity-preserving Riccati sweep of :mod:`solvers.sqp.convexify`
(the QP's solution is unchanged where the reduced Hessian is positive definite).
Globalisation: backtracking line search on the weighted
exact-penalty merit ``M(z) = J(z) + sum_i rho_i |c_i(z)|`` with ``rho_i >= 1.1 |y_i|``
(Han 1977; Nocedal and Wright, Numerical Optimization, ch. 18.3), and one second-order
correction before the first cut. The weights are per row because the rows' multipliers
differ by orders of magnitude, and a single penalty cuts the full steps (docs/solvers.md,
"The SQP's settings"). ``sqp`` iterates to a KKT tolerance; ``sqp-rti`` is the real-time
iteration (Diehl, Bock, Schloeder, SIAM J. Control Optim. 43, 2005): one full Gauss-Newton
QP step per sampling instant from the shifted previous solution.

Converged (``sqp``) when, at the current point, with the multipliers of the last QP,
the scaled stationarity ``max_i |q + A^T y|_i s_i / max(1, J)`` is below ``kkt_tol``
(``s_i`` the input's range for inputs, 1 for states) and the dynamics residual is below
``feas_tol``.

The QP backends ``osqp`` (OSQP's C API) and ``riccati`` are C solvers built with gcc
(without it their set-up raises RuntimeError); on them, with the functions compiled, a
solve is one call of the C engine (:mod:`solvers.sqp.engine`); the other backends, and
interpreted functions, iterate in the Python loop of :mod:`solvers.sqp.loop`.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from formulations.errors import ConfigError
from formulations.problem import Problem
from formulations.spec import state_on_path
from solvers.base import FloatArray, SolveResult, Status, Stopwatch, check_time_budget
from solvers.sqp.backends import QpBackend, backend_entry, make_backend
from solvers.sqp.backends.base import TimeLimitedQp
from solvers.sqp.backends.riccati_backend import RiccatiBackend
from solvers.sqp.backends.stage_qp import NativeStageQp
from solvers.sqp.engine import EngineOutcome, Settings, SqpEngine, planned
from solvers.sqp.linearisation import Hessian
from solvers.sqp.loop import STEP_FLOOR, SqpLoop, SqpState
from solvers.sqp.transcription import QpData, QpTranscription
from solvers.warmstart import BOX_TOL, cold_start, initial_trajectory

Indefinite = Literal["gauss-newton", "shift"]

ENGINE_OUTCOMES = {
    EngineOutcome.CONVERGED: (Status.SUCCESS, "converged"),
    EngineOutcome.WORKING_PRECISION: (Status.SUCCESS, "converged to working precision"),
    EngineOutcome.REAL_TIME: (Status.SUCCESS, "real-time iteration"),
    EngineOutcome.ITERATION_LIMIT: (Status.ITERATION_LIMIT, "iteration limit"),
    EngineOutcome.DEADLINE: (Status.DEADLINE, "time budget: last accepted iterate"),
    EngineOutcome.NON_FINITE: (Status.NUMERICAL_ERROR, "non-finite cost or constraints"),
    EngineOutcome.LINE_SEARCH_FAILED: (Status.NUMERICAL_ERROR, "line search failed"),
}
"""The status and message for each way the C engine ends a solve (the Python loop's)."""


@dataclass
class SqpSolver(SqpLoop):
    """Gauss-Newton SQP (see module docstring; the measurements behind its defaults are in
    docs/solvers.md, "The SQP's settings").

    Parameters
    ----------
    qp_solver : str
        ``osqp`` (default; matrices updated in place, through OSQP's C API), ``riccati``
        (the Riccati-based active set in C:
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
    name: str = "sqp"
    _qp: QpTranscription | None = field(default=None, repr=False)
    _backend: QpBackend | None = field(default=None, repr=False)
    _budget: float | None = field(default=None, repr=False)
    _engine: SqpEngine | None = field(default=None, repr=False)
    _time_limited: TimeLimitedQp | None = field(default=None, repr=False)
    """The backend where it takes a time limit (found once at set-up, not per QP)."""
    _exact_qp: RiccatiBackend | None = field(default=None, repr=False)
    _set_up_at_first_solve: bool = field(default=False, repr=False)
    """The backend's set-up reads the first QP's values: the first solve sets it up again
    at its own state (:meth:`_set_up_again`)."""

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
            "shifted_convexification": self._shifted_convexification(),
            "iterations_in": "C (sqp_engine.c)" if self._engine is not None else "Python",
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

    def _shifted_convexification(self) -> str:
        """What an iteration takes where the convexification shifts a free input's
        ``G_ww`` (``indefinite``; the fallback where the Riccati active set does not
        build)."""
        if self.hessian != "exact" or (self._qp is not None and not self._qp.convexified):
            return "none (no convexification)"
        if self.indefinite == "shift":
            return "the QP shifted on every input"
        if self._qp is not None and self._exact_qp is None:
            return "the Gauss-Newton QP by the backend (no Riccati active set: not compiled)"
        return "the exact QP by the Riccati active set, else the Gauss-Newton QP"

    def setup(self, problem: Problem) -> None:
        if self.indefinite not in ("gauss-newton", "shift"):
            raise ValueError(f"indefinite: expected gauss-newton or shift, got {self.indefinite!r}")
        self._problem = problem
        # a Riccati backend takes the exact blocks unconvexified; the "shift" fallback
        # needs the convexification's shift of every input
        convexified = backend_entry(self.qp_solver).needs_convex or self.indefinite == "shift"
        self._qp = QpTranscription(problem, compiled=self.compiled, hessian=self.hessian,
                                   convexified=convexified)  # fmt: skip
        # a first QP at a state of the spec's: the backend's libraries build here
        first = self._first_qp(problem.augment(np.array(state_on_path(problem.spec))))
        self._backend = make_backend(self.qp_solver, self.rti, self._backend_options())
        self._backend.setup(self._qp, first)
        self._set_up_at_first_solve = backend_entry(self.qp_solver).reads_first_qp
        self._time_limited = self._backend if isinstance(self._backend, TimeLimitedQp) else None
        scale = np.ones(self._qp.n)
        scale[self._qp.w_index] = np.tile(problem.ub - problem.lb, problem.N)
        self._scale = scale
        self._rho_vec = np.zeros(self._qp.n_eq)
        self._exact_qp = self._exact_qp_solver(first)
        self._engine = self._make_engine()

    def _first_qp(self, xi0: FloatArray) -> QpData:
        """The Gauss-Newton-or-exact QP at the cold start from ``xi0`` (alpha 0.5)."""
        assert self._qp is not None
        states, inputs = cold_start(self._problem, xi0)
        return self._qp.linearise(self._qp.pack(states, inputs), xi0, 0.5)

    def start_at(self, xi0: FloatArray) -> None:
        """:class:`~solvers.base.StartsAtState`: the set-up at the run's first state, outside
        the timed solve, where the backend reads the first QP's values (once after
        :meth:`setup`); otherwise nothing."""
        if self._set_up_at_first_solve:
            self._set_up_again(xi0)

    def _set_up_again(self, xi0: FloatArray) -> None:
        """Set a backend whose set-up reads the first QP's values up again on the first
        QP at the first solve's state ``xi0`` (once after :meth:`setup`), and its engine."""
        assert self._qp is not None and self._backend is not None
        self._set_up_at_first_solve = False
        self._backend.setup(self._qp, self._first_qp(np.asarray(xi0, dtype=float)))
        self._engine = self._make_engine()

    def _make_engine(self) -> SqpEngine | None:
        """The C engine where the backend has a C solver and the functions are compiled."""
        qp, backend = self._qp, self._backend
        assert qp is not None and backend is not None
        native = backend.native_solver() if isinstance(backend, NativeStageQp) else None
        if native is None or qp.library is None:
            return None
        settings = Settings(rti=self.rti, max_iter=self.max_iter, kkt_tol=self.kkt_tol,
                            feas_tol=self.feas_tol, reinit_defect=self.reinit_defect,
                            step_floor=STEP_FLOOR, gn_phase_kkt=self.gn_phase_kkt,
                            gn_phase_feas=self.gn_phase_feas, box_tol=BOX_TOL,
                            indefinite_shift=self.indefinite == "shift")  # fmt: skip
        exact_qp = self._exact_qp
        exact = exact_qp.native_solver() if exact_qp is not None else None
        return SqpEngine(qp, native, backend, settings,
                        None if exact is None else (exact, exact_qp))  # fmt: skip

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
        """Forget the QP backend's internal warm start (penalties restart every solve), and
        set a backend whose set-up reads the first QP up again at the next first state
        (:meth:`start_at`), so that a run's result does not depend on the solver's earlier
        runs."""
        if self._backend is not None:
            self._backend.reset()
            self._set_up_at_first_solve = backend_entry(self.qp_solver).reads_first_qp

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        qp = self._qp
        if qp is None or self._backend is None:
            raise RuntimeError("SqpSolver.solve called before setup")
        if self._set_up_at_first_solve:
            self._set_up_again(xi0)
        if self._engine is not None:
            return self._solve_in_c(self._engine, xi0, alpha, warm_start, shift)
        xi0 = np.asarray(xi0, dtype=float)
        z = qp.pack(*initial_trajectory(self._problem, xi0, warm_start, shift))
        # only the exact Hessian uses multipliers before the first QP
        y_start = self._start_multipliers(warm_start, shift) if self.hessian == "exact" else None
        state = SqpState(
            z=z, rho=np.zeros(qp.n_eq), reinit=warm_start is not None,
            gn_phase=self.hessian == "exact" and warm_start is None,  # cold: far from a KKT point
            watch=Stopwatch(self._budget),
        )  # fmt: skip
        return self._iterate(state, xi0, alpha, y_start)

    def _solve_in_c(self, engine: SqpEngine, xi0: FloatArray, alpha: float,
                     warm_start: SolveResult | None, shift: bool) -> SolveResult:  # fmt: skip
        """:meth:`solve` by the C engine (one call)."""
        s = engine.settings
        s.watch_start = time.perf_counter()
        s.planned = planned(self._budget)
        s.alpha, s.shift = alpha, shift
        s.reinit = warm_start is not None
        s.gn_phase = self.hessian == "exact" and warm_start is None
        usable = warm_start is not None and engine.usable(warm_start)
        z = None
        if not usable:
            z = self._qp_pack(xi0, warm_start, shift)
        warm_y = None
        if self.hessian == "exact" and warm_start is not None:
            y = warm_start.warm
            warm_y = y if isinstance(y, np.ndarray) and y.shape == engine.y_shape else None
        outcome, t_engine = engine.solve(xi0, warm_start if usable else None, z, warm_y)
        if outcome is EngineOutcome.QP_FAILED:
            status, timed_out = engine.qp_failure()
            timed_out = timed_out and self._budget is not None
            return engine.result(Status.DEADLINE if timed_out else Status.FAILED,
                                f"QP {status}" + (": last accepted iterate" if timed_out else ""),
                                t_engine)  # fmt: skip
        return engine.result(*ENGINE_OUTCOMES[outcome], t_engine)

    def _qp_pack(self, xi0: FloatArray, warm_start: SolveResult | None, shift: bool
                 ) -> FloatArray:  # fmt: skip
        """The starting ``z`` by :func:`~solvers.warmstart.initial_trajectory`."""
        assert self._qp is not None
        xi0 = np.asarray(xi0, dtype=float)
        return self._qp.pack(*initial_trajectory(self._problem, xi0, warm_start, shift))
