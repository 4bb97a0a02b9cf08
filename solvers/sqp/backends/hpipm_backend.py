"""The SQP's QP by HPIPM (Frison and Diehl, "HPIPM: a high-performance quadratic programming
framework for model predictive control", IFAC 2020), the Riccati-based interior-point
solver inside acados, called as acados calls it.

HPIPM takes an OCP-structured QP: stage variables ``[dx_k; dw_k]``, gap rows linking stage
k to stage k+1 only, a cost block per stage. The multiple-shooting QP of
:mod:`solvers.sqp.transcription` is that, except that its terminal cost couples ``dx_N``
with the last input ``dw_{N-1}`` (the path-convergence terminal cost depends on the last
path speed). The last stage's state is therefore augmented with a copy of that input,
``[dx_N; c]`` with the gap rows ``c = dw_{N-1}``, and the terminal block acts on
``[dx_N; c]``: the same QP, stage-wise (the do-mpc peer carries the last ``v_s`` as a
state for the same reason). ``dx_0`` is fixed by a bound, the inputs are boxed, the other
states are free.

HPIPM is called through a small C file (``native/hpipm_ocp_qp.c``, built with gcc on first
use and cached) that makes HPIPM's dimensions, QP, solution, options and workspace once and
reuses them: one C call per QP, where CasADi's ``conic("hpipm")`` allocates HPIPM's
workspace at every call and bounds every free state by +-1e8 (docs/solvers.md, "QP
backends of the SQP family"). It links one of two HPIPM builds (:data:`BUILDS`): the
casadi wheel's, or acados's, built for AVX2 and FMA (:func:`for_sqp` says which serves
which SQP).
"""

from __future__ import annotations

import ctypes
import importlib.util
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from solvers.gcc_compile import compile_c_source
from solvers.sqp import NATIVE
from solvers.sqp.backends.base import QpResult
from solvers.sqp.transcription import QpData, QpTranscription

MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
"""HPIPM's presets (its ``enum hpipm_mode``)."""

SOURCE = NATIVE / "hpipm_ocp_qp.c"


BUILDS = ("generic", "haswell")
"""The HPIPM builds it can link: ``generic``, the casadi wheel's (BLASFEO's generic target);
``haswell``, acados's (BLASFEO's X64_INTEL_HASWELL target, AVX2 and FMA), where acados is
installed and the CPU has those instructions."""


def _cpu_has(*flags: str) -> bool:
    """Whether /proc/cpuinfo lists every one of ``flags`` (False where it cannot be read)."""
    try:
        words = set(Path("/proc/cpuinfo").read_text(encoding="utf-8").split())
    except OSError:
        return False
    return all(f in words for f in flags)


def haswell_available() -> bool:
    """Whether the ``haswell`` build can run here: acados installed, AVX2 and FMA."""
    return importlib.util.find_spec("acados_template") is not None and _cpu_has("avx2", "fma")


def _link_flags(build: str) -> tuple[str, ...]:
    """gcc's flags to build against HPIPM's ``build`` (:data:`BUILDS`)."""
    if build == "generic":
        root = Path(ca.__file__).parent
        return (f"-I{root / 'include'}", f"-L{root}", "-lhpipm", "-lblasfeo",
                f"-Wl,-rpath,{root}")  # fmt: skip
    from solvers.peers.acados_install import acados_include, private_libraries

    libs, include = private_libraries(), acados_include()
    return (f"-I{include / 'hpipm' / 'include'}", f"-I{include / 'blasfeo' / 'include'}",
            "-DMOMPC_HPIPM_SOFT_SPLIT", str(libs / "libhpipa.so"), str(libs / "libblasfeo.so"),
            f"-Wl,--disable-new-dtags,-rpath,{libs}")  # fmt: skip


def _library(build: str) -> ctypes.CDLL:
    """The C file built against HPIPM's ``build`` and its BLASFEO (cached)."""
    library = ctypes.CDLL(str(compile_c_source(f"hpipm_ocp_qp_{build}", SOURCE,
                                               _link_flags(build))))  # fmt: skip
    double_p = ctypes.POINTER(ctypes.c_double)
    library.hpipm_ocp_qp_create.restype = ctypes.c_void_p
    library.hpipm_ocp_qp_create.argtypes = [ctypes.c_int] * 5 + [ctypes.c_double]
    library.hpipm_ocp_qp_free.argtypes = [ctypes.c_void_p]
    library.hpipm_ocp_qp_solve.restype = ctypes.c_int
    library.hpipm_ocp_qp_solve.argtypes = [ctypes.c_void_p, *[double_p] * 14,
                                           ctypes.POINTER(ctypes.c_int)]  # fmt: skip
    return library


@dataclass
class HpipmBackend:
    """HPIPM on the stage-structured QP (module docstring).

    Parameters
    ----------
    mode : str
        HPIPM's preset, one of :data:`MODES`. ``robust``: the one preset without a failed
        QP on the paper's scenarios at their horizon (docs/solvers.md, "The backends'
        settings").
    tol : float
        HPIPM's stationarity, equality, inequality and complementarity tolerances; looser
        ones leave the SQP's steps too inexact near convergence for its line search.
    accept_tol : float
        A QP stopped at ``iter_max`` is accepted when its residuals are below this
        (stationarity relative to the largest gradient entry, the others absolute): the
        exact-Hessian QPs near an SQP solution can stall just above ``tol`` in
        stationarity alone.
    iter_max : int
    build : str
        The HPIPM build linked, one of :data:`BUILDS`.
    """

    mode: str = "robust"
    tol: float = 1e-10
    accept_tol: float = 1e-6
    iter_max: int = 100
    build: str = "generic"
    name: str = "hpipm"
    _handle: Any = field(default=None, repr=False)

    def settings(self) -> dict[str, Any]:
        return {"backend": "hpipm (C API, workspace reused)", "build": self.build,
                "mode": self.mode,
                "tol": self.tol, "accept_tol": self.accept_tol, "iter_max": self.iter_max,
                "structure": "stage-wise, last state augmented with the last input"}  # fmt: skip

    def setup(self, qp: QpTranscription, first: QpData) -> None:
        if self.mode not in MODES:
            raise ValueError(f"hpipm mode: expected one of {', '.join(MODES)}, got {self.mode!r}")
        if self.build not in BUILDS:
            raise ValueError(f"hpipm build: expected one of {', '.join(BUILDS)}, "
                             f"got {self.build!r}")  # fmt: skip
        N, nx, nu = qp.N, qp.nx, qp.nu
        self._qp = qp
        self._lib = _library(self.build)
        self._free()
        self._handle = self._lib.hpipm_ocp_qp_create(N, nx, nu, MODES[self.mode],
                                                     self.iter_max, self.tol)  # fmt: skip
        blk = nx + nu
        sizes = {"H": N * blk * blk, "T": blk * blk, "A": N * nx * nx, "B": N * nx * nu,
                 "q": qp.n, "c": N * nx, "x0": nx, "lbu": N * nu, "ubu": N * nu,
                 "d": qp.n, "y0": nx, "y_dyn": N * nx, "y_box": N * nu,
                 "residuals": 4}  # fmt: skip
        self._buffers = {k: np.zeros(v) for k, v in sizes.items()}
        double_p = ctypes.POINTER(ctypes.c_double)
        self._pointers = [self._buffers[k].ctypes.data_as(double_p) for k in sizes]
        self._iterations = ctypes.c_int(0)

    def _free(self) -> None:
        if self._handle is not None:
            self._lib.hpipm_ocp_qp_free(self._handle)
            self._handle = None

    def __del__(self) -> None:
        if getattr(self, "_lib", None) is not None:
            self._free()

    def reset(self) -> None:
        """HPIPM starts every QP afresh (no warm start): nothing to forget."""

    def solve(self, data: QpData) -> QpResult:
        qp, buf = self._qp, self._buffers
        if data.blocks is None:
            raise ValueError("the HPIPM backend needs the QP's stage blocks")
        tic = time.perf_counter()
        data.fill_stage_buffers(buf, qp.nx, qp.n_eq)
        mid = time.perf_counter()
        status = self._lib.hpipm_ocp_qp_solve(self._handle, *self._pointers,
                                              ctypes.byref(self._iterations))  # fmt: skip
        toc = time.perf_counter()
        iterations = int(self._iterations.value)
        d = buf["d"].copy()
        stat, eq, ineq, comp = buf["residuals"]
        accurate = (stat <= self.accept_tol * max(1.0, float(np.max(np.abs(data.q))))
                    and max(eq, ineq, comp) <= self.accept_tol)  # fmt: skip
        ok = (status == 0 or (status == 1 and accurate)) and bool(np.all(np.isfinite(d)))
        if not ok:
            return QpResult(np.zeros(qp.n), np.zeros(qp.m), False,
                            f"hpipm status {status}", iterations, mid - tic, toc - mid)  # fmt: skip
        y = np.concatenate([buf["y0"], buf["y_dyn"], buf["y_box"]])
        text = "solved" if status == 0 else "iteration cap, residuals within accept_tol"
        return QpResult(d, y, True, text, iterations, mid - tic, toc - mid)


def for_sqp(rti: bool) -> HpipmBackend:
    """HPIPM for an SQP. The real-time iteration's Gauss-Newton QPs: the ``haswell`` build
    in mode ``speed`` where it runs (the faster, without a failed QP on the named scenarios;
    its ``robust`` preset fails on them), else the ``generic`` one in mode ``robust``. The
    exact-Hessian SQP's: ``generic``, ``robust`` (the ``haswell`` build fails QPs there in
    every mode). The measurements: docs/solvers.md, "The backends' settings" (HPIPM's build)."""
    if rti and haswell_available():
        return HpipmBackend(mode="speed", build="haswell")
    return HpipmBackend()
