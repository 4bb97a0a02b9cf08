"""The runs a suite's supervisor stopped or saw die (status ``crashed``, ``timeout``,
``out-of-memory``): a table of their own, with the reason of each, and a mark on their
solver wherever a table of the report names it."""

from __future__ import annotations

from typing import Any

import pandas as pd

from benchmarks.harness.outcome import STOPPED
from reports.common import table

WORDS = {"crashed": "crashed", "timeout": "timed out", "out-of-memory": "out of memory"}
"""How a mark names each status."""


def stopped_runs(t: pd.DataFrame) -> pd.DataFrame:
    """The rows of ``t`` whose status is one of :data:`~benchmarks.harness.outcome.STOPPED`."""
    return t[t.status.isin(STOPPED)]


def _step(value: Any) -> str:
    if value is None or pd.isna(value):
        return "-"
    return "set-up" if int(value) == 0 else str(int(value))


def stopped_table(t: pd.DataFrame) -> dict[str, Any] | None:
    """Every stopped run of ``t``: its key, status, the step it had reached and the
    reason the suite stored (None if there is none)."""
    runs = stopped_runs(t).sort_values("key")
    if runs.empty:
        return None
    rows = [[str(r["key"]), str(r["status"]), _step(r.get("last_step")),
             str(r.get("message", "") or "")] for _, r in runs.iterrows()]  # fmt: skip
    return table("Runs that did not finish: their process crashed, or the suite stopped it at "
                 "its wall-time or memory limit; they have no scores and count as failed runs "
                 "of their solver (every table marks such a solver)",
                 ["run", "status", "last step", "reason"], rows, "stopped-runs")  # fmt: skip


def solver_marks(t: pd.DataFrame) -> dict[str, str]:
    """Per solver label with stopped runs, the mark its cells get: ``sqp (1 crashed, 2 timed
    out)``."""
    marks = {}
    for label, g in stopped_runs(t).groupby("solver_label"):
        counts = [f"{int((g.status == s).sum())} {WORDS[s]}" for s in STOPPED
                  if (g.status == s).any()]  # fmt: skip
        marks[str(label)] = f"{label} ({', '.join(counts)})"
    return marks


def mark_tables(node: Any, marks: dict[str, str]) -> None:
    """Replace, in every table found in ``node`` (the report's context: dicts and lists,
    a table a dict with ``header`` and ``rows``), each cell that is a solver label of
    ``marks`` by its mark."""
    if not marks:
        return
    if isinstance(node, dict):
        if "header" in node and isinstance(node.get("rows"), list):
            node["rows"] = [[marks.get(c, c) if isinstance(c, str) else c for c in row]
                            if isinstance(row, list) else row for row in node["rows"]]  # fmt: skip
            return
        for value in node.values():
            mark_tables(value, marks)
    elif isinstance(node, list):
        for value in node:
            mark_tables(value, marks)


def stopped_limitations(t: pd.DataFrame) -> list[str]:
    """One line for the limitations: how many runs did not finish, and how."""
    runs = stopped_runs(t)
    if runs.empty:
        return []
    counts = [f"{int((runs.status == s).sum())} {WORDS[s]}" for s in STOPPED
              if (runs.status == s).any()]  # fmt: skip
    return [
        f"{len(runs)} {'run' if len(runs) == 1 else 'runs'} did not finish "
        f"({', '.join(counts)}): no scores; listed under Runs that did not finish."
    ]
