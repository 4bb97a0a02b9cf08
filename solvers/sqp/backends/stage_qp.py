"""Calling the C stage-wise QP solvers (``native/stage_qp.h``: one signature for
``riccati_qp.c`` and ``osqp_qp.c``) from Python through ctypes.

A C solver takes the QP by stages, as :attr:`~solvers.sqp.transcription.QpData.blocks`
holds it (stage and terminal cost blocks, ``A_k``, ``B_k``), the gradient, the dynamics'
right-hand sides, the initial step and the input boxes, and returns the step and the
multipliers in OSQP's convention (``P d + q + A^T y = 0``). Backends that wrap one declare
:class:`NativeStageQp`, so that the C iterations of :mod:`solvers.sqp.engine` call the same
solver, with the same state, directly.
"""

from __future__ import annotations

import ctypes
import time
from typing import Any, Protocol, runtime_checkable

import numpy as np

from solvers.gcc_compile import compile_c_source
from solvers.sqp import NATIVE
from solvers.sqp.backends.base import QpResult
from solvers.sqp.transcription import QpData, QpTranscription

HEADER = NATIVE / "stage_qp.h"
DOUBLE_P = ctypes.POINTER(ctypes.c_double)


class StageQpReport(ctypes.Structure):
    """``stage_qp_report``: iterations, time limit hit, build and solve seconds, status."""

    _fields_ = [("iterations", ctypes.c_int), ("timed_out", ctypes.c_int),
                ("build_s", ctypes.c_double), ("solve_s", ctypes.c_double),
                ("status", ctypes.c_char * 64)]  # fmt: skip


NOT_DEFINITE = 2
"""``STAGE_QP_NOT_DEFINITE``: the return code of a solver that found a stage's reduced input
Hessian not positive definite."""

ARGTYPES = [ctypes.c_void_p, *[DOUBLE_P] * 9, ctypes.c_double, DOUBLE_P, DOUBLE_P,
            ctypes.POINTER(StageQpReport)]  # fmt: skip
"""ctypes argument types of ``stage_qp_solve``."""


@runtime_checkable
class NativeStageQp(Protocol):
    """A QP backend whose solver is a C ``stage_qp_solve``: its address and handle."""

    def native_solver(self) -> tuple[int, int] | None:
        """(function address, handle address), or None when it has none right now."""
        ...


def build_library(tag: str, source_name: str, extra: tuple[str, ...] = (),
                  companions: tuple[str, ...] = ()) -> ctypes.CDLL:  # fmt: skip
    """The library of ``native/<source_name>`` (with ``stage_qp.h`` and the named
    companions of the native folder), built with gcc (cached)."""
    files = (HEADER, *(NATIVE / c for c in companions))
    return ctypes.CDLL(str(compile_c_source(tag, NATIVE / source_name, extra, files)))


def declare(function: Any) -> int:
    """Give ``function`` (a ctypes function with the stage_qp_solve signature) its
    prototype; its address."""
    function.restype = ctypes.c_int
    function.argtypes = ARGTYPES
    address: int = ctypes.cast(function, ctypes.c_void_p).value or 0
    return address


class StageQpCall:
    """Buffers and pointers to call one C stage QP solver on a :class:`QpData`."""

    def __init__(self, qp: QpTranscription, function: Any, handle: int) -> None:
        N, nx, nu = qp.N, qp.nx, qp.nu
        nb = nx + nu
        self._qp, self._function, self._handle = qp, function, ctypes.c_void_p(handle)
        sizes = {"H": N * nb * nb, "T": nb * nb, "A": N * nx * nx, "B": N * nx * nu,
                 "q": qp.n, "c": N * nx, "x0": nx, "lbu": N * nu, "ubu": N * nu,
                 "d": qp.n, "y": qp.m}  # fmt: skip
        self.buffers = {k: np.zeros(v) for k, v in sizes.items()}
        pointers = {k: v.ctypes.data_as(DOUBLE_P) for k, v in self.buffers.items()}
        self._inputs = [pointers[k] for k in ("H", "T", "A", "B", "q", "c", "x0", "lbu", "ubu")]
        self._outputs = [pointers["d"], pointers["y"]]
        self._report = StageQpReport()

    def __call__(self, data: QpData, time_limit: float | None = None) -> QpResult:
        """Solve ``data`` (``time_limit`` in s, None: none); failures come back as a
        :class:`QpResult` with ``ok`` False and the solver's status."""
        qp, buf = self._qp, self.buffers
        if data.blocks is None:
            raise ValueError("a C stage QP solver needs the QP's stage blocks")
        tic = time.perf_counter()
        data.fill_stage_buffers(buf, qp.nx, qp.n_eq)
        filled = time.perf_counter() - tic
        limit = -1.0 if time_limit is None else float(time_limit)
        code = self._function(self._handle, *self._inputs, limit, *self._outputs,
                              ctypes.byref(self._report))  # fmt: skip
        r = self._report
        status = r.status.decode()
        if code != 0:
            return QpResult(np.zeros(qp.n), np.zeros(qp.m), False, status, r.iterations,
                            filled + r.build_s, r.solve_s, bool(r.timed_out),
                            code == NOT_DEFINITE)  # fmt: skip
        return QpResult(buf["d"].copy(), buf["y"].copy(), True, status, r.iterations,
                        filled + r.build_s, r.solve_s, bool(r.timed_out))  # fmt: skip
