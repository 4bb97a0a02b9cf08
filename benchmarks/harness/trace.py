"""A run's per-step trace, built once from its :class:`RunLog`: the table the store keeps
as runs/<hash>.parquet, whose first columns are ``run``'s steps.csv."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from benchmarks.harness.closed_loop import RunLog
from benchmarks.harness.scores import INPUT_NAMES, FloatArray, input_slots

STEP_COLUMNS = [
    "t", "x", "y", "psi", "u", "v", "r", "s", "Fu", "Fv", "Fr", "vs", "alpha",
    "path_error", "solve_time_s", "iterations", "status",
]  # fmt: skip
"""steps.csv's columns: plant state, applied input, weight, path error and the solve."""

DECISION_COLUMNS = [
    "predicted_J1", "predicted_J2", "shifted_value", "fallback", "deadline_miss",
    "current_est_x", "current_est_y",
]  # fmt: skip
"""The trace's further columns: the decision's predicted objectives, eq. (22)'s bound, the
fallback and deadline flags and the current estimate."""

TRACE_COLUMNS = STEP_COLUMNS + DECISION_COLUMNS


def run_trace(log: RunLog, nu: int, path_error: FloatArray) -> pd.DataFrame:
    """Per sampling instant (one row per state, the last one after the last decision):
    the plant state, then per decision (NaN, False or "" on the last row, which has none)
    the applied input (``nu`` entries, in :data:`INPUT_NAMES` slots), the weight, the
    solve and the :data:`DECISION_COLUMNS`; ``path_error`` (m) is the states' distance to
    the path."""
    n = log.states.shape[0]

    def pad(values: Any, fill: Any = np.nan, dtype: Any = float) -> np.ndarray:
        values = np.asarray(values, dtype=dtype)
        extra = np.full((max(n - len(values), 0), *values.shape[1:]), fill, dtype=dtype)
        return np.concatenate([values, extra])[:n]

    data: dict[str, Any] = {"t": log.t}
    for i, name in enumerate(["x", "y", "psi", "u", "v", "r", "s"]):
        data[name] = log.states[:, i]
    slots = input_slots(log.inputs.reshape(-1, nu))
    for i, name in enumerate(INPUT_NAMES):
        data[name] = pad(slots[:, i])
    data["alpha"] = pad(log.alpha)
    data["path_error"] = path_error
    data["solve_time_s"] = pad(log.solve_time_s)
    data["iterations"] = pd.array(
        list(log.iterations[:n]) + [None] * max(n - len(log.iterations), 0), dtype="Int64"
    )
    data["status"] = (list(log.status) + [""] * n)[:n]
    for name in ("predicted_J1", "predicted_J2", "shifted_value"):
        data[name] = pad(getattr(log, name))
    data["fallback"] = pad(log.fallback, False, bool)
    data["deadline_miss"] = pad(log.deadline_miss, False, bool)
    estimate = pad(log.current_estimate.reshape(-1, 2))
    data["current_est_x"], data["current_est_y"] = estimate[:, 0], estimate[:, 1]
    return pd.DataFrame(data, columns=TRACE_COLUMNS)


def steps_of(trace: pd.DataFrame) -> pd.DataFrame:
    """steps.csv's table: the trace's :data:`STEP_COLUMNS`."""
    return trace[STEP_COLUMNS]
