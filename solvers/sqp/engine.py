"""The SQP's solve as one C call (``native/sqp_engine.c``), for QP backends with a C solver
(:class:`~solvers.sqp.backends.stage_qp.NativeStageQp`: the Riccati active set, OSQP
through its C API).

The C engine is the implementation of the SQP for those backends: the warm start (shifted,
headings re-wrapped), the compiled linearisation and merit (called in the library CasADi
generated, with the problem's runtime parameters ``theta`` that the engine holds a copy
of), the re-initialisation of a drifted warm start by the rollout of its inputs, the
convergence tests, the QP assembled from the stage blocks and solved by the backend's C
solver (the same solver object the backend's Python calls use), the multipliers mapped
back through the convexification, the line search (the full step's linearisation as the
merit's parts, the second-order correction, backtracking) and the unpacking of the
solution. Where the compiled convexification finds a ``G_ww`` not positive definite, the
sweep with shifts in C (``native/sqp_sweep.c``, :func:`solvers.sqp.convexify.convexify`'s),
and where that has to shift an input the last QP left free, the exact QP by the Riccati
active set (the solver's second C QP solver, :meth:`SqpEngine.__init__`), else the
Gauss-Newton QP, as :meth:`solvers.sqp.loop.SqpLoop._by_riccati` does.

The boundary is the structures of ``native/sqp_engine.h``, mirrored here field for field
(:class:`Settings`, :class:`Counters`, :class:`Report`, :class:`Io`); the arrays are
numpy buffers bound once, so that a solve is one ctypes call on preallocated memory.
"""

from __future__ import annotations

import ctypes
import math
import time
from enum import IntEnum
from typing import Any

import numpy as np

from solvers.base import BUDGET_USE, CORE_TIME, FloatArray, SolveResult, Status
from solvers.sqp import NATIVE
from solvers.sqp.backends.stage_qp import build_library
from solvers.sqp.transcription import QpTranscription

HEADER = NATIVE / "sqp_engine.h"
"""The C declaration of the boundary that the structures below mirror."""


class EngineOutcome(IntEnum):
    """How a call of the engine ended (its ``ENG_`` codes)."""

    CONVERGED = 0
    WORKING_PRECISION = 1
    REAL_TIME = 2
    ITERATION_LIMIT = 3
    DEADLINE = 4
    NON_FINITE = 5
    QP_FAILED = 6
    LINE_SEARCH_FAILED = 7


OUTCOMES: list[EngineOutcome] = list(EngineOutcome)
"""The outcomes by code (faster than constructing the enum)."""

_C_INT, _C_DOUBLE = ctypes.c_int, ctypes.c_double
_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


class Settings(ctypes.Structure):
    """``sqp_settings``: what one solve is asked (sqp_engine.h documents each field)."""

    _fields_ = [(name, _C_INT) for name in ("rti", "max_iter", "warm", "shift", "warm_y",
                                            "reinit", "gn_phase", "indefinite_shift")] + [
        (name, _C_DOUBLE) for name in ("alpha", "kkt_tol", "feas_tol", "reinit_defect",
                                       "step_floor", "gn_phase_kkt", "gn_phase_feas",
                                       "box_tol", "watch_start", "planned")]  # fmt: skip


class Counters(ctypes.Structure):
    """``sqp_counters``: what a solve counted."""

    _fields_ = [(name, _C_INT) for name in ("nit", "have_y", "reinit", "reinitialised",
                                            "qp_iterations", "timed_out", "gn_phase",
                                            "gauss_newton_qps", "exact_qps")]  # fmt: skip


class Report(ctypes.Structure):
    """``sqp_report``: the solve's residuals, cost and time split (s)."""

    _fields_ = [*[(name, _C_DOUBLE) for name in ("kkt", "feas", "J", "t_lin", "t_build",
                                                 "t_qp", "watch_last", "watch_slowest")],
                ("status", ctypes.c_char * 64)]  # fmt: skip


class Io(ctypes.Structure):
    """``sqp_io``: the arrays a solve reads and writes (bound once)."""

    _fields_ = [(name, _DOUBLE_P) for name in ("z", "y", "rho", "xi0", "warm_states",
                                               "warm_inputs", "warm_y", "states",
                                               "inputs")]  # fmt: skip


STRUCTURES: dict[str, type[ctypes.Structure]] = {
    "sqp_settings": Settings, "sqp_counters": Counters, "sqp_report": Report, "sqp_io": Io,
}  # fmt: skip
"""Each C structure of the header and its mirror, in ``sqp_engine_layout``'s order."""


def _engine_library() -> ctypes.CDLL:
    library = build_library("sqp_engine", "sqp_engine.c",
                            companions=("sqp_engine.h", "sqp_engine_internal.h", "sqp_merit.c",
                                        "sqp_sweep.h", "sqp_sweep.c"))  # fmt: skip
    int_p = ctypes.POINTER(ctypes.c_int)
    library.sqp_engine_create.restype = ctypes.c_void_p
    library.sqp_engine_create.argtypes = [
        *[ctypes.c_int] * 4, *[ctypes.c_void_p] * 3, ctypes.POINTER(ctypes.c_longlong),
        ctypes.c_int, int_p, _DOUBLE_P, _DOUBLE_P, ctypes.c_int, _DOUBLE_P, ctypes.c_void_p,
        ctypes.c_void_p,
    ]  # fmt: skip
    library.sqp_engine_warm_start.argtypes = [ctypes.c_void_p, *[_DOUBLE_P] * 3, ctypes.c_int,
                                              _DOUBLE_P]  # fmt: skip
    library.sqp_engine_unpack.argtypes = [ctypes.c_void_p, _DOUBLE_P, ctypes.c_double,
                                          _DOUBLE_P, _DOUBLE_P]  # fmt: skip
    library.sqp_engine_free.argtypes = [ctypes.c_void_p]
    library.sqp_engine_bind.argtypes = [ctypes.c_void_p, ctypes.POINTER(Io)]
    library.sqp_engine_exact_solver.argtypes = [ctypes.c_void_p] * 3
    library.sqp_engine_layout.restype = ctypes.c_int
    library.sqp_engine_layout.argtypes = [ctypes.c_int]
    library.sqp_engine_solve.restype = ctypes.c_int
    library.sqp_engine_solve.argtypes = [
        ctypes.c_void_p, ctypes.POINTER(Settings), ctypes.POINTER(Counters),
        ctypes.POINTER(Report),
    ]  # fmt: skip
    return library


def layout_sizes() -> dict[str, int]:
    """``sizeof`` of each structure of the header, as the compiled engine has it."""
    library = _engine_library()
    return {name: library.sqp_engine_layout(i) for i, name in enumerate(STRUCTURES)}


def _hessian_code(qp: QpTranscription) -> int:
    """The engine's ``hessian``: 0 Gauss-Newton, 1 exact and convexified, 2 exact as it is."""
    if qp.hessian != "exact":
        return 0
    return 1 if qp.convexified else 2


def _pointer(array: FloatArray) -> Any:
    return array.ctypes.data_as(_DOUBLE_P)


class SqpEngine:
    """The engine for one transcription and one C QP solver (module docstring)."""

    def __init__(self, qp: QpTranscription, solver: tuple[int, int], owner: object,
                 settings: Settings, exact: tuple[tuple[int, int], object] | None = None
                 ) -> None:  # fmt: skip
        """``solver``: the C QP solver's (function address, handle address), owned by
        ``owner`` (kept alive with the engine); ``settings``: the solver's constant
        settings (the per-solve fields are set by :meth:`solve`); ``exact``: the Riccati
        active set's (address, handle) and its owner, for the exact QPs where the
        convexification has to shift a free input (None: the Gauss-Newton QP there)."""
        self._owner = owner, exact
        if qp.library is None:
            raise ValueError("the C engine needs the compiled linearisation")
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
        address = [ctypes.cast(self._casadi[f.name()], ctypes.c_void_p) for f in fns]
        self._handle = self._lib.sqp_engine_create(
            qp.N, qp.nx, qp.nu, _hessian_code(qp), *address, work, lin.n_out(),
            sizes, _pointer(lb), _pointer(ub), qp.theta.size, _pointer(qp.theta),
            ctypes.c_void_p(solver[0]), ctypes.c_void_p(solver[1]),
        )  # fmt: skip
        self._bind(qp)
        if exact is not None:
            self._lib.sqp_engine_exact_solver(self._handle, ctypes.c_void_p(exact[0][0]),
                                              ctypes.c_void_p(exact[0][1]))  # fmt: skip
        self.settings = settings
        self.counters, self.report = Counters(), Report()
        self._args = (self._handle, ctypes.byref(settings), ctypes.byref(self.counters),
                      ctypes.byref(self.report))  # fmt: skip

    def _bind(self, qp: QpTranscription) -> None:
        N, nx, nu = qp.N, qp.nx, qp.nu
        self._z, self._y, self._rho, self._xi0 = (np.zeros(qp.n), np.zeros(qp.m),
                                                  np.zeros(qp.n_eq), np.zeros(nx))  # fmt: skip
        self._warm_states, self._warm_inputs = np.zeros((N + 1, nx)), np.zeros((N, nu))
        self._warm_y = np.zeros(qp.m)
        self._states, self._inputs = np.zeros((N + 1, nx)), np.zeros((N, nu))
        self._shape = ((N + 1, nx), (N, nu))
        self.y_shape = (qp.m,)
        """The shape of the multipliers a warm start carries."""
        arrays = (self._z, self._y, self._rho, self._xi0, self._warm_states, self._warm_inputs,
                  self._warm_y, self._states, self._inputs)  # fmt: skip
        self._io = Io(*(_pointer(a) for a in arrays))
        self._lib.sqp_engine_bind(self._handle, ctypes.byref(self._io))

    def usable(self, warm: SolveResult) -> bool:
        """Whether ``warm``'s states and inputs have this problem's shapes."""
        return np.shape(warm.states) == self._shape[0] and np.shape(warm.x) == self._shape[1]

    def solve(self, xi0: FloatArray, warm: SolveResult | None, z: FloatArray | None,
              warm_y: FloatArray | None) -> tuple[EngineOutcome, float]:  # fmt: skip
        """One solve from ``warm`` (usable, see :meth:`usable`) or, if None, from ``z``;
        ``warm_y`` the first linearisation's multipliers (None: zeros). The per-solve
        settings other than these (alpha, shift, reinit, gn_phase, watch_start, planned)
        are the caller's to set in :attr:`settings` before. Returns (the outcome, the
        call's wall time in s)."""
        s = self.settings
        self._xi0[:] = xi0
        if warm is not None:
            self._warm_states[:] = warm.states
            self._warm_inputs[:] = warm.x
            s.warm = 1
        else:
            self._z[:] = z
            s.warm = 0
        if warm_y is not None:
            self._warm_y[:] = warm_y
        s.warm_y = warm_y is not None
        tic = time.perf_counter()
        code = self._lib.sqp_engine_solve(*self._args)
        return OUTCOMES[code], time.perf_counter() - tic

    def result(self, status: Status, message: str, t_engine: float) -> SolveResult:
        """The finished solve's result (copies of the engine's buffers)."""
        c, r = self.counters, self.report
        info = {"kkt": r.kkt, "feasibility": r.feas, "linearise_s": r.t_lin,
                "qp_build_s": r.t_build, "qp_solve_s": r.t_qp,
                "qp_iterations": float(c.qp_iterations),
                "gauss_newton_qps": float(c.gauss_newton_qps),
                "exact_riccati_qps": float(c.exact_qps), "reinitialised": float(c.reinitialised),
                CORE_TIME: t_engine}  # fmt: skip
        return SolveResult(x=self._inputs.copy(), states=self._states.copy(), fun=r.J,
                           status=status, nit=c.nit, message=message, info=info,
                           warm=self._y.copy() if c.have_y else None)  # fmt: skip

    def qp_failure(self) -> tuple[str, bool]:
        """(the QP solver's status text, whether it stopped at its time limit) after a call
        that ended in a failed QP."""
        return self.report.status.decode(), bool(self.counters.timed_out)

    def warm_start(self, states: FloatArray, inputs: FloatArray, xi0: FloatArray,
                   shift: bool) -> FloatArray:  # fmt: skip
        """The starting ``z`` that a solve from this warm start's states (N+1, nx) and
        inputs (N, nu) iterates from (:func:`solvers.warmstart.initial_trajectory` and
        :meth:`~solvers.sqp.transcription.QpTranscription.pack`, in C)."""
        states, inputs = np.ascontiguousarray(states, float), np.ascontiguousarray(inputs, float)
        xi0, z = np.ascontiguousarray(xi0, float), np.zeros(self._z.size)
        self._lib.sqp_engine_warm_start(self._handle, _pointer(states), _pointer(inputs),
                                        _pointer(xi0), int(shift), _pointer(z))  # fmt: skip
        return z

    def unpack(self, z: FloatArray, box_tol: float) -> tuple[FloatArray, FloatArray]:
        """(states (N+1, nx), inputs (N, nu)) of ``z``, the inputs as
        :func:`solvers.warmstart.within_bounds` returns them, in C."""
        z = np.ascontiguousarray(z, float)
        states, inputs = np.zeros(self._shape[0]), np.zeros(self._shape[1])
        self._lib.sqp_engine_unpack(self._handle, _pointer(z), box_tol, _pointer(states),
                                    _pointer(inputs))  # fmt: skip
        return states, inputs

    def __del__(self) -> None:
        if getattr(self, "_handle", None) is not None:
            self._lib.sqp_engine_free(self._handle)
            self._handle = None


def planned(budget: float | None) -> float:
    """The seconds after the start a solve's iterations may use (inf without a budget)."""
    return math.inf if budget is None else BUDGET_USE * budget
