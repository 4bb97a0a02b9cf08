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
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from solvers.sqp.backends.base import QpResult
from solvers.sqp.backends.stage_qp import DOUBLE_P, StageQpCall, build_library, declare
from solvers.sqp.linearisation import dynamics_patterns
from solvers.sqp.transcription import QpData, QpTranscription

INT_P = ctypes.POINTER(ctypes.c_int)


def _csc(pattern: ca.Sparsity) -> tuple[np.ndarray, np.ndarray]:
    """A pattern's column starts and rows (CSC, rows ascending) as C ints."""
    return (np.ascontiguousarray(pattern.colind(), dtype=np.intc),
            np.ascontiguousarray(pattern.row(), dtype=np.intc))  # fmt: skip


def riccati_library(nx: int, nu: int) -> ctypes.CDLL:
    """The C active-set solver for ``nx`` states and ``nu`` inputs, built with gcc -O3 and
    the sizes compiled in (cached), its prototypes declared: half the instructions of -O2
    with the sizes as variables (docs/solvers.md, "The backends' settings")."""
    library = build_library("riccati_qp", "riccati_qp.c",
                            ("-O3", f"-DRQP_NX={nx}", f"-DRQP_NU={nu}"),
                            ("riccati_qp.h",))  # fmt: skip
    library.rqp_create.restype = ctypes.c_void_p
    library.rqp_create.argtypes = [*[ctypes.c_int] * 3, DOUBLE_P, ctypes.c_double,
                                   ctypes.c_double, ctypes.c_int]  # fmt: skip
    library.rqp_free.argtypes = [ctypes.c_void_p]
    library.rqp_set_pattern.restype = None
    library.rqp_set_pattern.argtypes = [ctypes.c_void_p, *[INT_P] * 4]
    declare(library.rqp_solve)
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
        self._lib = riccati_library(qp.nx, qp.nu)
        self._free()
        scale = np.ascontiguousarray(qp.problem.ub - qp.problem.lb, dtype=float)
        self._handle = self._lib.rqp_create(
            qp.N, qp.nx, qp.nu, scale.ctypes.data_as(DOUBLE_P), self.tol_bound, self.tol_dual,
            self.max_iter,
        )  # fmt: skip
        if not self._handle:
            raise RuntimeError("riccati_qp: the library's compiled sizes differ from the QP's")
        patterns = [a for sp in dynamics_patterns(qp.problem) for a in _csc(sp)]
        self._lib.rqp_set_pattern(self._handle, *(a.ctypes.data_as(INT_P) for a in patterns))
        self._address = declare(self._lib.rqp_solve)
        self._call = StageQpCall(qp, self._lib.rqp_solve, self._handle)

    def _free(self) -> None:
        if self._handle is not None:
            self._lib.rqp_free(self._handle)
            self._handle = None

    def __del__(self) -> None:
        if getattr(self, "_lib", None) is not None:
            self._free()

    def reset(self) -> None:
        """Stateless (the warm start is in the QP's data): nothing to forget."""

    def native_solver(self) -> tuple[int, int] | None:
        """The C solver's address and handle
        (:class:`~solvers.sqp.backends.stage_qp.NativeStageQp`)."""
        return None if self._handle is None else (self._address, int(self._handle))

    def solve(self, data: QpData) -> QpResult:
        return self._call(data)


def for_sqp(rti: bool) -> RiccatiBackend:
    """The Riccati active set for an SQP (the same for the real-time iteration)."""
    return RiccatiBackend()
