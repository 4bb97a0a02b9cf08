"""The contract between the SQP and its QP backends: the result and the backend protocol.

Every backend solves ``min 1/2 d^T P d + q^T d  s.t.  l <= A d <= u`` on the fixed sparsity
of :class:`~solvers.sqp.transcription.QpTranscription` and returns the primal step and the
row multipliers ``y`` in OSQP's convention (``P d + q + A^T y = 0``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from solvers.base import FloatArray
from solvers.sqp.transcription import QpData, QpTranscription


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
    timed_out: bool = False
    """Stopped by the backend's time limit (:class:`TimeLimitedQp`)."""
    not_definite: bool = False
    """Failed because a stage's reduced input Hessian is not positive definite (a backend
    that takes unconvexified blocks: its registry entry's ``needs_convex`` is False)."""


class QpBackend(Protocol):
    name: str

    def setup(self, qp: QpTranscription, first: QpData) -> None: ...

    def solve(self, data: QpData) -> QpResult: ...

    def reset(self) -> None:
        """Forget any warm start kept inside the backend."""
        ...

    def settings(self) -> dict[str, Any]: ...


@runtime_checkable
class TimeLimitedQp(Protocol):
    """A backend that stops a QP at a wall-time limit (seconds; None: no limit) and says
    so in :attr:`QpResult.timed_out` (the SQP's deadline mode)."""

    def set_time_limit(self, seconds: float | None) -> None: ...
