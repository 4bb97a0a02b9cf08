"""The contract between the SQP and its QP backends: the result and the backend protocol.

Every backend solves ``min 1/2 d^T P d + q^T d  s.t.  l <= A d <= u`` on the fixed sparsity
of :class:`~solvers.qp_transcription.QpTranscription` and returns the primal step and the
row multipliers ``y`` in OSQP's convention (``P d + q + A^T y = 0``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from solvers.base import FloatArray
from solvers.qp_transcription import QpData, QpTranscription


@dataclass
class QpResult:
    """Step ``d`` (n,), multipliers ``y`` (m,), success flag, backend status, iterations,
    and the time spent building (updating matrices) and solving, in seconds."""

    d: FloatArray
    y: FloatArray
    ok: bool
    status: str
    iterations: int
    build_s: float
    solve_s: float


class QpBackend(Protocol):
    name: str

    def setup(self, qp: QpTranscription, first: QpData) -> None: ...

    def solve(self, data: QpData) -> QpResult: ...

    def reset(self) -> None:
        """Forget any warm start kept inside the backend."""
        ...

    def settings(self) -> dict[str, Any]: ...
