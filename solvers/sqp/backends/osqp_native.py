"""OSQP through its C API (``native/osqp_qp.c``), linked against the C library inside the
osqp wheel, for :class:`~solvers.sqp.backends.osqp_backend.OsqpBackend`.

The wheel ships OSQP's public headers and exports its C API from its extension module; the
C file includes those headers and links that module, so it runs the very solver that
``import osqp`` loads, called without the Python interface's conversions and, from the C
iterations of :mod:`solvers.sqp.engine`, without Python at all. It is the backend's only
way to OSQP: without a C compiler, or with a wheel that lacks the C API or is built for
other number types, the backend cannot be set up (RuntimeError).
"""

from __future__ import annotations

import ctypes
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from solvers.base import FloatArray
from solvers.sqp import NATIVE
from solvers.sqp.backends.base import QpResult
from solvers.sqp.backends.stage_qp import DOUBLE_P, StageQpCall, build_library, declare
from solvers.sqp.transcription import QpData, QpTranscription

INT_P = ctypes.POINTER(ctypes.c_int)


@cache
def osqp_library() -> ctypes.CDLL:
    """The C wrapper linked against the wheel's OSQP (cached); RuntimeError with the reason
    where it cannot be built (module docstring)."""
    try:
        import osqp.ext_builtin as ext
    except ImportError as error:
        raise RuntimeError(f"osqp_qp: the osqp wheel has no C API to link ({error})") from None
    if ext.OSQP_USE_LONG or ext.OSQP_USE_FLOAT:  # the headers below assume int, double
        raise RuntimeError("osqp_qp: the osqp wheel is built for long ints or floats, "
                           "osqp_qp.c for int and double")  # fmt: skip
    module = Path(ext.__file__).resolve()
    public = module.parent / "codegen" / "codegen_src" / "inc" / "public"
    flags = (f"-I{public}", f"-I{NATIVE}", str(module))
    try:
        library = build_library("osqp_qp", "osqp_qp.c", flags,
                                ("osqp_configure.h", "riccati_qp.h", "riccati_qp.c"))  # fmt: skip
    except OSError as error:  # built, but the wheel's module does not load with it
        raise RuntimeError(f"osqp_qp: the library does not load ({error})") from None
    library.oqp_create.restype = ctypes.c_void_p
    library.oqp_create.argtypes = [
        *[ctypes.c_int] * 4, INT_P, INT_P, ctypes.c_int, INT_P, INT_P, ctypes.c_int, INT_P,
        INT_P, DOUBLE_P, INT_P, *[DOUBLE_P] * 10,
    ]  # fmt: skip
    library.oqp_reset.restype = ctypes.c_int
    library.oqp_reset.argtypes = [ctypes.c_void_p]
    library.oqp_free.argtypes = [ctypes.c_void_p]
    library.oqp_polish_by_riccati.restype = ctypes.c_int
    library.oqp_polish_by_riccati.argtypes = [ctypes.c_void_p, DOUBLE_P, ctypes.c_double,
                                              ctypes.c_double]  # fmt: skip
    library.oqp_polish_counts.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_longlong)]
    declare(library.oqp_solve)
    return library


def _ints(values: Any) -> Any:
    return np.ascontiguousarray(values, dtype=np.intc)


def _doubles(values: Any) -> Any:
    return np.ascontiguousarray(values, dtype=float)


class NativeOsqp:
    """One OSQP solver set up in C on the first QP, updated by value every QP."""

    def __init__(self, library: ctypes.CDLL, qp: QpTranscription, first: QpData,
                 scaling: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
                 options: tuple[float, float, int, int, int, int, float]) -> None:  # fmt: skip
        """``scaling``: (variable scaling s (n), row scaling r (m), P's and A's value
        factors); ``options``: (eps, eps_retry, max_iter, check_termination,
        polish_refine_iter, OSQP's Ruiz iterations, rho). Raises RuntimeError if OSQP's set-up
        fails or the library does not match its headers."""
        maps = qp.csc_maps()
        s, r, P_factor, A_factor = (_doubles(a) for a in scaling)
        ints = [_ints(a) for a in (maps.P_indptr, maps.P_indices, maps.P_source,
                                   maps.P_position, maps.A_indptr, maps.A_indices,
                                   maps.A_dynamics)]  # fmt: skip
        doubles = [_doubles(a) for a in (maps.A_template, s, r, P_factor, A_factor,
                                         first.P_data, first.A_data, first.q, first.lower,
                                         first.upper, options)]  # fmt: skip
        self._keep = (ints, doubles)
        Pp, Pi, P_src, P_dst, Ap, Ai, A_dyn = (a.ctypes.data_as(INT_P) for a in ints)
        A_template, *rest = (a.ctypes.data_as(DOUBLE_P) for a in doubles)
        self._lib = library
        self._handle = library.oqp_create(
            qp.N, qp.nx, qp.nu, int(maps.P_indices.size), Pp, Pi, int(maps.P_source.size),
            P_src, P_dst, int(maps.A_indices.size), Ap, Ai, A_template, A_dyn, *rest,
        )  # fmt: skip
        if not self._handle:
            raise RuntimeError("OSQP's C set-up failed (or its library does not match its "
                               "headers)")  # fmt: skip
        self._address = declare(library.oqp_solve)
        self._call = StageQpCall(qp, library.oqp_solve, self._handle)

    def polish_by_riccati(self, ranges: FloatArray, tol_bound: float, tol_dual: float) -> None:
        """Polish by the Riccati recursion on OSQP's active set from now on (``osqp_qp.c``):
        ``ranges`` the inputs' ranges, the tolerances of its optimality test as
        :class:`~solvers.sqp.backends.riccati_backend.RiccatiBackend`'s."""
        keep = _doubles(ranges)
        if self._lib.oqp_polish_by_riccati(self._handle, keep.ctypes.data_as(DOUBLE_P),
                                           tol_bound, tol_dual) != 0:  # fmt: skip
            raise RuntimeError("osqp_qp: the Riccati polish could not be set up")

    def polish_counts(self) -> tuple[int, int, int]:
        """The QPs polished so far by the Riccati recursion on OSQP's active set, by OSQP's
        own polish, and by the Riccati active-set iterations from OSQP's active set (where
        the one recursion failed its optimality test)."""
        counts = (ctypes.c_longlong * 3)()
        self._lib.oqp_polish_counts(self._handle, counts)
        return int(counts[0]), int(counts[1]), int(counts[2])

    def __del__(self) -> None:
        if getattr(self, "_handle", None):
            self._lib.oqp_free(self._handle)
            self._handle = None

    def reset(self) -> None:
        """Set OSQP up afresh from the first QP."""
        if self._lib.oqp_reset(self._handle) != 0:
            raise RuntimeError("OSQP's C set-up failed on reset")

    def solver(self) -> tuple[int, int]:
        """The C solver's address and handle."""
        return self._address, int(self._handle)

    def solve(self, data: QpData, time_limit: float | None) -> QpResult:
        return self._call(data, time_limit)
