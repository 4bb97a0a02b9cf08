"""The SQP's iterations as one C call per solve (``native/sqp_engine.c``), for QP backends
with a C solver (:class:`~solvers.sqp.backends.stage_qp.NativeStageQp`: the Riccati active set, OSQP
through its C API).

The C engine runs :meth:`solvers.sqp.solver.SqpSolver.solve`'s loop: the compiled
linearisation and merit (``sqp_linearise``, ``sqp_merit``, called in the library CasADi
generated, with the problem's runtime parameters ``theta`` that the engine holds a copy
of), the convergence tests, the QP assembled from the stage blocks and solved by the
backend's C solver (the same solver object the Python loop calls), the multipliers mapped
back through the convexification, and the line search (the full step's linearisation as the
merit's parts, the second-order correction, backtracking). Two cases it hands back to
the Python loop, with the state at the start of that iteration and before any QP: a warm
start to re-initialise (a rollout) and an exact-Hessian convexification that needs a shift
(a numpy sweep). The cold start's Gauss-Newton phase runs in C too, and so does the
Gauss-Newton QP that replaces an unconvexified exact one whose reduced Hessian the QP
solver finds not definite. Both loops take the same branches on the same numbers.
"""

from __future__ import annotations

import ctypes
import math
import time
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from solvers.base import BUDGET_USE, FloatArray, Stopwatch
from solvers.sqp.backends.stage_qp import build_library
from solvers.sqp.transcription import QpTranscription


class Outcome(IntEnum):
    """How a call of the engine ended (its ``ENG_`` codes)."""

    CONVERGED = 0
    WORKING_PRECISION = 1
    REAL_TIME = 2
    ITERATION_LIMIT = 3
    DEADLINE = 4
    NON_FINITE = 5
    QP_FAILED = 6
    LINE_SEARCH_FAILED = 7
    HAND_BACK = 8


OUTCOMES: list[Outcome] = list(Outcome)
"""The outcomes by code (faster than constructing the enum)."""


@dataclass
class SqpState:
    """The SQP loop's state between iterations, shared by the engine and the Python loop.

    ``z`` (n,) the iterate, ``y`` (m,) the last QP's multipliers (None before the first
    QP), ``rho`` (n_eq,) the merit's penalties, ``kkt`` and ``feas`` the last convergence
    measures, ``J`` the cost at the last linearisation, ``reinit`` whether the warm start
    may still be re-initialised, ``gn_phase`` whether Gauss-Newton QPs are taken (cold
    start), and the counters (``exact_qps``: the Python loop's exact QPs by the Riccati
    active set where the convexification had to shift a free input) and time split (s)
    of the solve so far (``t_engine``: the C engine's calls, timed around each, None
    without the engine); ``handed_back``
    whether the C engine handed the solve to the Python loop."""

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
    t_engine: float | None = None
    handed_back: bool = False
    watch: Stopwatch = field(default_factory=lambda: Stopwatch(None))


def _engine_library() -> ctypes.CDLL:
    library = build_library("sqp_engine", "sqp_engine.c")
    double_p, int_p = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
    library.sqp_engine_create.restype = ctypes.c_void_p
    library.sqp_engine_create.argtypes = [
        *[ctypes.c_int] * 4, *[ctypes.c_void_p] * 3, ctypes.POINTER(ctypes.c_longlong),
        ctypes.c_int, int_p, double_p, double_p, ctypes.c_int, double_p, ctypes.c_void_p,
        ctypes.c_void_p,
    ]  # fmt: skip
    library.sqp_engine_warm_start.argtypes = [ctypes.c_void_p, *[double_p] * 3, ctypes.c_int,
                                              double_p]  # fmt: skip
    library.sqp_engine_unpack.argtypes = [ctypes.c_void_p, double_p, ctypes.c_double,
                                          double_p, double_p]  # fmt: skip
    library.sqp_engine_free.argtypes = [ctypes.c_void_p]
    library.sqp_engine_solve.restype = ctypes.c_int
    library.sqp_engine_solve.argtypes = [
        ctypes.c_void_p, double_p, double_p, ctypes.c_double, *[double_p] * 4, int_p, double_p,
        ctypes.c_char_p,
    ]  # fmt: skip
    return library


def _hessian_code(qp: QpTranscription) -> int:
    """The engine's ``hessian``: 0 Gauss-Newton, 1 exact and convexified, 2 exact as it is."""
    if qp.hessian != "exact":
        return 0
    return 1 if qp.convexified else 2


class FusedSqp:
    """The engine for one transcription and one C QP solver (module docstring)."""

    def __init__(self, qp: QpTranscription, solver: tuple[int, int], owner: object) -> None:
        """``solver``: the C QP solver's (function address, handle address), owned by
        ``owner`` (kept alive with the engine)."""
        self._owner = owner
        if qp.library is None:
            raise ValueError("the fused SQP needs the compiled linearisation")
        self._lib = _engine_library()
        self._casadi = ctypes.CDLL(str(qp.library))  # kept loaded with the engine
        lin, merit, step = qp.linearise_function, qp.merit_function, qp.step_function
        fns = (lin, merit, step)
        work = (ctypes.c_longlong * 4)(
            max(f.sz_arg() for f in fns),
            max(f.sz_res() for f in fns),
            max(f.sz_iw() for f in fns),
            max(f.sz_w() for f in fns),
        )
        sizes = (ctypes.c_int * lin.n_out())(*(lin.nnz_out(i) for i in range(lin.n_out())))
        p = qp.problem
        lb, ub = np.ascontiguousarray(p.lb, float), np.ascontiguousarray(p.ub, float)
        double_p = ctypes.POINTER(ctypes.c_double)
        address = [ctypes.cast(self._casadi[f.name()], ctypes.c_void_p) for f in fns]
        self._handle = self._lib.sqp_engine_create(
            qp.N, qp.nx, qp.nu, _hessian_code(qp), *address, work, lin.n_out(),
            sizes, lb.ctypes.data_as(double_p), ub.ctypes.data_as(double_p),
            qp.theta.size, qp.theta.ctypes.data_as(double_p),
            ctypes.c_void_p(solver[0]), ctypes.c_void_p(solver[1]),
        )  # fmt: skip
        self._N, self._nx, self._nu = qp.N, qp.nx, qp.nu
        self._z, self._y = np.zeros(qp.n), np.zeros(qp.m)
        self._y_first, self._rho = np.zeros(qp.m), np.zeros(qp.n_eq)
        self._xi0 = np.zeros(qp.nx)
        self._settings = np.zeros(10)
        self._counters = np.zeros(7, dtype=np.intc)
        self._report = np.zeros(8)
        self._status = ctypes.create_string_buffer(64)
        self._ptrs = [a.ctypes.data_as(double_p) for a in (self._z, self._xi0)]
        self._tail = [a.ctypes.data_as(double_p) for a in (self._y_first, self._y, self._rho,
                                                          self._settings)]  # fmt: skip
        self._states, self._inputs = np.zeros((qp.N + 1, qp.nx)), np.zeros((qp.N, qp.nu))
        self._shift_ptrs = [a.ctypes.data_as(double_p) for a in (self._states, self._inputs,
                                                                self._xi0)]  # fmt: skip
        self._counters_ptr = self._counters.ctypes.data_as(ctypes.POINTER(ctypes.c_int))
        self._report_ptr = self._report.ctypes.data_as(double_p)
        self.qp_status = ""
        """The QP solver's status text after a call that ended in a failed QP."""
        self.qp_timed_out = False
        """Whether that QP stopped at its time limit."""

    def warm_start(self, states: FloatArray, inputs: FloatArray, xi0: FloatArray,
                   shift: bool) -> FloatArray:  # fmt: skip
        """The starting ``z`` of :func:`solvers.warmstart.initial_trajectory` (and
        :meth:`~solvers.sqp.transcription.QpTranscription.pack`) from a warm start's
        states (N+1, nx) and inputs (N, nu), in C."""
        self._states[:] = states
        self._inputs[:] = inputs
        self._xi0[:] = xi0
        self._lib.sqp_engine_warm_start(self._handle, *self._shift_ptrs, int(shift),
                                        self._ptrs[0])  # fmt: skip
        return self._z.copy()

    def unpack(self, z: FloatArray, box_tol: float) -> tuple[FloatArray, FloatArray]:
        """(states (N+1, nx), inputs (N, nu)) of ``z``, the inputs as
        :func:`solvers.warmstart.within_bounds` returns them, in C."""
        self._z[:] = z
        self._lib.sqp_engine_unpack(self._handle, self._ptrs[0], box_tol, *self._shift_ptrs[:2])
        return self._states.copy(), self._inputs.copy()

    def __del__(self) -> None:
        if getattr(self, "_handle", None) is not None:
            self._lib.sqp_engine_free(self._handle)
            self._handle = None

    def run(self, state: SqpState, xi0: FloatArray, alpha: float, y_first: FloatArray | None,
            settings: tuple[bool, int, float, float, float, float, float, float]
            ) -> Outcome:  # fmt: skip
        """Iterate from ``state`` (updated in place) in C; ``y_first`` the multipliers of
        the first linearisation when ``state.y`` is None (zeros if None); ``settings``
        (rti, max_iter, kkt_tol, feas_tol, reinit_defect, step_floor, gn_phase_kkt,
        gn_phase_feas)."""
        watch = state.watch
        self._z[:] = state.z
        self._xi0[:] = xi0
        if state.y is not None:
            self._y[:] = state.y
        self._y_first[:] = 0.0 if y_first is None else y_first
        self._rho[:] = state.rho
        planned = math.inf if watch.budget is None else BUDGET_USE * watch.budget
        self._settings[:] = (*settings[:6], watch.start, planned, *settings[6:])
        self._counters[:] = (state.nit, state.y is not None, state.reinit, state.qp_iterations,
                             0, state.gn_phase, state.gn_qps)  # fmt: skip
        self._report[:] = (state.kkt, state.feas, state.J, state.t_lin, state.t_build,
                           state.t_qp, watch.last, watch.slowest)  # fmt: skip
        tic = time.perf_counter()
        code = self._lib.sqp_engine_solve(self._handle, *self._ptrs, alpha, *self._tail,
                                          self._counters_ptr, self._report_ptr,
                                          self._status)  # fmt: skip
        state.t_engine = (state.t_engine or 0.0) + time.perf_counter() - tic
        nit, have_y, reinit, qp_iterations, timed_out, gn_phase, gn_qps = self._counters.tolist()
        kkt, feas, J, t_lin, t_build, t_qp, last, slowest = self._report.tolist()
        state.z = self._z.copy()
        state.y = self._y.copy() if have_y else None
        state.rho = self._rho.copy()
        state.kkt, state.feas, state.J = kkt, feas, J
        state.nit, state.reinit, state.qp_iterations = nit, bool(reinit), qp_iterations
        state.gn_phase, state.gn_qps = bool(gn_phase), gn_qps
        state.t_lin, state.t_build, state.t_qp = t_lin, t_build, t_qp
        watch.last, watch.slowest = last, slowest
        outcome: Outcome = OUTCOMES[int(code)]
        if outcome is Outcome.QP_FAILED:
            self.qp_status, self.qp_timed_out = self._status.value.decode(), bool(timed_out)
        return outcome
