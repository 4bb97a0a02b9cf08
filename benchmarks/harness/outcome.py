"""A run's outcome in one vocabulary, the same in summary.json, results.csv and the report.

Four fields (docs/outputs.md describes them for the user):

- ``status``: how the run went mechanically. ``ok`` (every solve succeeded), ``failures``
  (some solves failed and the shifted previous solution was applied; the run completed),
  ``diverged`` (stopped early on a non-finite input or plant state), ``error`` (the run
  raised before it had scores; suite rows only); suite rows only too, the run's process
  ended by the suite's supervisor (:data:`STOPPED`): ``crashed`` (the process died: a
  signal or an exit), ``timeout`` (past the run's wall-time limit), ``out-of-memory``
  (past the run's memory limit).
- ``success``: whether the run met the benchmark's criteria: converged (path error below the
  convergence radius to the end: 5 cm on the Falcon, 5 % of the vehicle's length), moving
  along the path (``path_progress`` at least
  :data:`~benchmarks.harness.scores.MIN_PATH_PROGRESS`: a vehicle that reaches its path and
  stands still on it follows nothing), no input bound violated, not diverged. A run with
  status ``failures`` can be a success; a run with status ``ok`` can miss one. ``success``
  depends on the code and the inputs only, never on the wall clock: whether the solves kept
  up with the sampling period is ``realtime_ok``, a timing figure stored beside the outcome
  and never folded into it.
- ``failures``: the number of failed solves (empty for ``error``).
- ``message``: one line that says both (no timing in it), e.g. ``success: converged at
  3.4 s; all 60 solves succeeded`` or ``not a success: never converged; 2 of 60 solves
  failed (first at t = 1.2 s: iteration_limit)``; for ``error`` the exception; for a
  stopped run what stopped it and at which step.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from benchmarks.harness.closed_loop import RunLog
from benchmarks.harness.scores import CONVERGENCE_RADIUS_M, MIN_PATH_PROGRESS, radius_text
from solvers.base import Status
from solvers.plugins import exception_line

STATUSES = ("ok", "failures", "diverged", "error", "crashed", "timeout", "out-of-memory")

STOPPED = ("crashed", "timeout", "out-of-memory")
"""Statuses of a run whose process the suite's supervisor saw die or stopped: no scores."""

NO_SCORES = ("error", *STOPPED)
"""Statuses of a run that ended without scores."""


def run_status(log: RunLog) -> str:
    """``diverged`` if the run stopped early, else ``failures`` or ``ok``."""
    if log.run_status != "ok":
        return log.run_status
    return "failures" if log.failures else "ok"


def _solves_part(log: RunLog, dt: float) -> str:
    steps = len(log.status)
    if not log.failures:
        return f"all {steps} solves succeeded"
    first = next(k for k, s in enumerate(log.status) if s != Status.SUCCESS.value)
    detail = f"; {log.message}" if log.message and log.run_status == "ok" else ""
    return (f"{log.failures} of {steps} solves failed (first at t = {first * dt:.1f} s: "
            f"{log.status[first]}{detail}), the shifted previous solution applied")  # fmt: skip


def run_outcome(log: RunLog, scores: dict[str, Any], dt: float) -> dict[str, Any]:
    """``status``, ``success``, ``realtime_ok``, ``failures`` and ``message`` of one run
    from its log and its scores; ``dt`` is the sampling period, s. Only ``realtime_ok``
    (every solve, the first included, took at most ``dt``) reads the wall clock."""
    status = run_status(log)
    slowest = float(np.max(log.solve_time_s)) if log.solve_time_s.size else None
    realtime_ok = slowest is not None and slowest <= dt
    converged = scores["convergence_time_s"]
    progress = scores.get("path_progress")
    moving = progress is not None and progress >= MIN_PATH_PROGRESS
    success = (converged is not None and moving and scores["violations"] == 0
               and status != "diverged")  # fmt: skip
    parts = []
    if status == "diverged":
        parts.append(f"diverged at t = {(len(log.status) - 1) * dt:.1f} s ({log.message})")
    parts.append(
        f"converged at {converged:.1f} s" if converged is not None
        else f"never converged (the path error never stayed below "
        f"{radius_text(scores.get('convergence_radius_m', CONVERGENCE_RADIUS_M))} to the end)"
    )  # fmt: skip
    if not moving:
        parts.append("no progress along the path to judge" if progress is None else
                     f"along the path at {progress:.0%} of the desired speed over the second "
                     f"half (a success needs {MIN_PATH_PROGRESS:.0%})")  # fmt: skip
    if scores["violations"]:
        parts.append(f"{scores['violations']} input-bound violations")
    parts.append(_solves_part(log, dt))
    verdict = "success" if success else "not a success"
    message = f"{verdict}: " + "; ".join(parts)
    return {"status": status, "success": bool(success), "realtime_ok": bool(realtime_ok),
            "failures": int(log.failures), "message": message}  # fmt: skip


def error_outcome(exc: BaseException) -> dict[str, Any]:
    """The outcome of a run that raised: status ``error`` and the exception's first line,
    with where it was raised when a plugin's method raised it
    (:func:`solvers.plugins.exception_line`)."""
    text = exception_line(exc)
    return {"status": "error", "success": False, "realtime_ok": None, "failures": None,
            "message": text}  # fmt: skip


def stopped_outcome(status: str, message: str) -> dict[str, Any]:
    """The outcome of a run whose process died or was stopped (``status`` one of
    :data:`STOPPED`): no scores, ``message`` what happened."""
    if status not in STOPPED:
        raise ValueError(f"not a stopped run's status: {status!r}")
    return {"status": status, "success": False, "realtime_ok": None, "failures": None,
            "message": message}  # fmt: skip
