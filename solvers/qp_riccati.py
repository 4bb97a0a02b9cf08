"""The SQP's QP by a Riccati-based primal active-set method in C (``native/riccati_qp.c``).

The multiple-shooting QP has the dynamics as equality rows and boxes on the inputs only, so
with a working set of inputs held on their bounds what is left is an equality-constrained
QP in stage form, which one Riccati recursion solves in O(N (nx + nu)^3). The active-set
method (Nocedal and Wright, Numerical Optimization, 2nd ed., ch. 16.5) adds a blocking bound
or releases a held input with a wrong-signed multiplier per subproblem; after a change at
stage j only stages 0..j are swept again. Its warm start is the inputs already on a bound
at the linearisation point: the shifted previous MPC solution, or the previous QP's solution
within an SQP solve. The solution is the QP's exact minimiser (to round-off) once the
active set is found; the multipliers are in OSQP's convention (``P d + q + A^T y = 0``).
"""

from __future__ import annotations

import ctypes
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from solvers.compiled import compile_c_source
from solvers.qp_result import QpResult
from solvers.qp_transcription import QpData, QpTranscription

SOURCE = Path(__file__).with_name("native") / "riccati_qp.c"
HEADER = SOURCE.with_suffix(".h")
STATUS = {0: "solved", 1: "iteration cap", 2: "reduced Hessian not positive definite",
          3: "empty box"}  # fmt: skip
"""The C solver's return codes."""


def riccati_library() -> ctypes.CDLL:
    """The C active-set solver, built with gcc (cached) and its prototypes declared."""
    library = ctypes.CDLL(str(compile_c_source("riccati_qp", SOURCE, companions=(HEADER,))))
    double_p, int_p = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
    library.rqp_create.restype = ctypes.c_void_p
    library.rqp_create.argtypes = [ctypes.c_int] * 3
    library.rqp_free.argtypes = [ctypes.c_void_p]
    library.rqp_solve.restype = ctypes.c_int
    library.rqp_solve.argtypes = [ctypes.c_void_p, *[double_p] * 10, ctypes.c_double,
                                  ctypes.c_double, ctypes.c_int, *[double_p] * 4, int_p,
                                  int_p]  # fmt: skip
    return library


@dataclass
class RiccatiBackend:
    """The Riccati active-set QP solver (module docstring); stateless between solves.

    Parameters
    ----------
    tol_bound : float
        An input whose room to a bound is below this fraction of its range starts held
        there (the warm start).
    tol_dual : float
        A held input is released when its multiplier times its range is below ``-tol_dual``
        times the largest such product (at least 1): round-off never releases one.
    max_iter : int
        Subproblems (Riccati sweeps) per QP; every bound added or released is one.
    """

    tol_bound: float = 1e-9
    tol_dual: float = 1e-11
    max_iter: int = 500
    name: str = "riccati"
    _handle: Any = field(default=None, repr=False)

    def settings(self) -> dict[str, Any]:
        return {"backend": "riccati (C, primal active set, Riccati subproblems)",
                "tol_bound": self.tol_bound, "tol_dual": self.tol_dual,
                "max_iter": self.max_iter,
                "warm_start": "inputs on a bound at the linearisation point"}  # fmt: skip

    def setup(self, qp: QpTranscription, first: QpData) -> None:
        self._qp = qp
        self._lib = riccati_library()
        self._free()
        self._handle = self._lib.rqp_create(qp.N, qp.nx, qp.nu)
        N, nx, nu = qp.N, qp.nx, qp.nu
        sizes = {"H": N * (nx + nu) ** 2, "T": (nx + nu) ** 2, "A": N * nx * nx,
                 "B": N * nx * nu, "q": qp.n, "c": N * nx, "x0": nx, "lbu": N * nu,
                 "ubu": N * nu, "scale": nu, "d": qp.n, "y": qp.m}  # fmt: skip
        self._buffers = {k: np.zeros(v) for k, v in sizes.items()}
        self._buffers["scale"][:] = qp.problem.ub - qp.problem.lb
        self._active = np.zeros(N * nu, dtype=np.intc)
        self._iterations = ctypes.c_int(0)
        double_p = ctypes.POINTER(ctypes.c_double)
        b = self._buffers
        y = b["y"]
        ptr = {k: v.ctypes.data_as(double_p) for k, v in b.items()}
        views = [y[:nx], y[nx : qp.n_eq], y[qp.n_eq :]]
        self._y_ptrs = [v.ctypes.data_as(double_p) for v in views]
        self._in_ptrs = [ptr[k] for k in ("H", "T", "A", "B", "q", "c", "x0", "lbu", "ubu",
                                          "scale")]  # fmt: skip
        self._d_ptr = ptr["d"]
        self._active_ptr = self._active.ctypes.data_as(ctypes.POINTER(ctypes.c_int))

    def _free(self) -> None:
        if self._handle is not None:
            self._lib.rqp_free(self._handle)
            self._handle = None

    def __del__(self) -> None:
        if getattr(self, "_lib", None) is not None:
            self._free()

    def reset(self) -> None:
        """Stateless (the warm start is in the QP's data): nothing to forget."""

    def solve(self, data: QpData) -> QpResult:
        qp, buf = self._qp, self._buffers
        if data.blocks is None:
            raise ValueError("the Riccati backend needs the QP's stage blocks")
        tic = time.perf_counter()
        H, HT, A, B = data.blocks
        nx, n_eq = qp.nx, qp.n_eq
        buf["H"][:], buf["T"][:], buf["A"][:], buf["B"][:] = H, HT, A, B
        buf["q"][:] = data.q
        buf["c"][:] = data.lower[nx:n_eq]  # dynamics rows: lower == upper
        buf["x0"][:] = data.lower[:nx]
        buf["lbu"][:] = data.lower[n_eq:]
        buf["ubu"][:] = data.upper[n_eq:]
        mid = time.perf_counter()
        status = self._lib.rqp_solve(self._handle, *self._in_ptrs, self.tol_bound,
                                     self.tol_dual, self.max_iter, self._d_ptr,
                                     *self._y_ptrs, self._active_ptr,
                                     ctypes.byref(self._iterations))  # fmt: skip
        toc = time.perf_counter()
        iterations = int(self._iterations.value)
        d = buf["d"].copy()
        ok = status == 0 and bool(np.all(np.isfinite(d)))
        if not ok:
            return QpResult(np.zeros(qp.n), np.zeros(qp.m), False,
                            f"riccati: {STATUS.get(status, status)}", iterations,
                            mid - tic, toc - mid)  # fmt: skip
        return QpResult(d, buf["y"].copy(), True, "solved", iterations, mid - tic, toc - mid)
