"""The SQP's QP by qpOASES (Ferreau, Kirches, Potschka, Bock, Diehl, "qpOASES: a parametric
active-set algorithm for quadratic programming", Math. Prog. Comp. 6, 2014), the classic
online active-set MPC solver, through CasADi's ``conic("qpoases")``.

qpOASES is a dense solver; it is used here as acados and the MPC literature use it, on the condensed
QP (:mod:`solvers.sqp.backends.daqp_condensed`: the states eliminated, N nu input steps with box
bounds only), which is far smaller than the multiple-shooting QP (11 N + 7 variables, as many rows;
docs/solvers.md, "QP backends of the SQP family"). CasADi keeps one qpOASES object across calls
and hot-starts it from the last QP's active set, which changes little along a closed loop; the
matrices are new at every QP. Its licence banner (printed to the C standard output when the
object is made) is kept out of the suite's output.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from solvers.base import FloatArray
from solvers.sqp.backends.daqp_condensed import CondensedBackend
from solvers.sqp.transcription import QpData, QpTranscription


@contextlib.contextmanager
def _c_stdout_silenced() -> Iterator[None]:
    """File descriptor 1 sent to /dev/null (what C code prints with printf goes there)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


@dataclass
class CondensedQpoasesBackend(CondensedBackend):
    """Full condensing + qpOASES with hot starts (module docstring).

    Parameters
    ----------
    nWSR : int
        qpOASES's cap on working-set recalculations per QP.
    """

    name: str = "qpoases"
    nWSR: int = 10_000
    _solver: Any = field(default=None, repr=False)
    _fresh: bool = field(default=True, repr=False)

    def settings(self) -> dict[str, Any]:
        return {"backend": "qpoases (CasADi conic, dense, active set) on the condensed QP",
                "nWSR": self.nWSR, "hot_start": True,
                "condensing": self.evaluation}  # fmt: skip

    def setup(self, qp: QpTranscription, first: QpData) -> None:
        super().setup(qp, first)
        self._nw = qp.N * qp.nu
        self.reset()

    def reset(self) -> None:
        """A new qpOASES object: its hot start carries the last QP's active set."""
        options: dict[str, Any] = {"printLevel": "none", "nWSR": self.nWSR, "error_on_fail": False,
                   "print_time": False}  # fmt: skip
        shapes = {"h": ca.Sparsity.dense(self._nw, self._nw), "a": ca.Sparsity(0, self._nw)}
        with _c_stdout_silenced():
            self._solver = ca.conic("sqp_qpoases", "qpoases", shapes, options)
        self._fresh = True

    def solve_dense(self, Hc: FloatArray, hc: FloatArray, lb: FloatArray, ub: FloatArray
                    ) -> tuple[FloatArray | None, str, int]:  # fmt: skip
        args = {"h": Hc, "g": hc, "lbx": lb, "ubx": ub}
        if self._fresh:  # qpOASES makes its object, and prints its banner, at the first call
            with _c_stdout_silenced():
                sol = self._solver(**args)
            self._fresh = False
        else:
            sol = self._solver(**args)
        stats = self._solver.stats()
        iterations = int(stats.get("iter_count", 0) or 0)
        if not stats.get("success", False):
            return None, f"qpoases {stats.get('return_status', '?')}", iterations
        return np.asarray(sol["x"]).ravel(), "solved", iterations


def for_sqp(rti: bool) -> CondensedQpoasesBackend:
    """qpOASES on the condensed QP for an SQP (the same for the real-time iteration)."""
    return CondensedQpoasesBackend()
