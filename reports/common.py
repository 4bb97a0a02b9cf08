"""What the report's sections share: number formats, the derived columns, the common run
set, the solvers' declarations as the runs stamp them, the scenarios as the store kept
them, and the order of scenarios.

The report never tests a solver's name: what a solver is (a peer, the reference, its
family, a real-time variant) comes from its registry entry, stamped into every run row
(``solver_peer``, ``solver_reference``, ``solver_family``, ``solver_realtime``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.harness.io import format_cell
from benchmarks.harness.outcome import NO_SCORES
from benchmarks.harness.store import stored_scenario
from benchmarks.policies.kinds import PLAIN_POLICIES, POLICIES, POLICY_PARAMETERS
from formulations.scenario import Scenario
from solvers.plugins import is_plugin

PAPER_SCENARIOS = ("paper", "paper-ff")
"""The paper's scenarios: first in every table, and the runs every solver makes."""


fmt = format_cell
"""``pattern.format(value)``, ``-`` for a missing or non-finite value (one formatter for
every table of the report)."""


def noun(n: int, word: str, several: str | None = None) -> str:
    """``word`` for one, else ``several`` (default ``word + "s"``)."""
    return word if n == 1 else (several if several is not None else word + "s")


def plural(n: int, word: str, several: str | None = None) -> str:
    """``1 run``, ``3 runs``: the count and :func:`noun`."""
    return f"{n} {noun(n, word, several)}"


def side_by_side(t: pd.DataFrame) -> str:
    """How many runs the suites computed at a time, from the stored rows."""
    counts = (sorted({int(n) for n in t.runs_side_by_side.dropna()})
              if "runs_side_by_side" in t else [])  # fmt: skip
    if not counts:
        return "an unrecorded number of runs at a time"
    span = str(counts[0]) if len(counts) == 1 else f"{counts[0]} to {counts[-1]}"
    return f"{span} {noun(counts[-1], 'run')} at a time"


def paper_scenarios_text(t: pd.DataFrame) -> str:
    """The paper's scenarios that ``t`` holds, for a title: ``the paper's two scenarios``,
    ``the paper's scenario paper``."""
    present = [s for s in PAPER_SCENARIOS if s in set(t.scenario)]
    if len(present) == len(PAPER_SCENARIOS):
        return "the paper's two scenarios"
    return f"the paper's scenario {present[0]}" if present else "the paper's scenarios"


def scenario_order(names: Any) -> list[str]:
    """The paper's scenarios first (in their order), then the others alphabetically."""
    unique = sorted({str(n) for n in names})
    return [s for s in PAPER_SCENARIOS if s in unique] + [
        s for s in unique if s not in PAPER_SCENARIOS
    ]


def weighting_label(row: Any) -> str:
    """``fixed 0.5``, ``logistic 10``, ``stabilizing 10``, ``stabilizing 10 slack 0.05``,
    ``lexicographic 0.05`` (:meth:`benchmarks.policies.kinds.PolicyKind.short_label`)."""
    options = {p: getattr(row, p, None) for p in POLICY_PARAMETERS}
    return POLICIES[row.policy].short_label(options)


def prepare(table: pd.DataFrame) -> pd.DataFrame:
    """The results table with the report's derived columns: the weighting label, mm and
    kN^2 s units, and the Monte-Carlo flag."""
    t = table.copy()
    t["weighting"] = [weighting_label(r) for r in t.itertuples()]
    t["path_rms_mm"] = t.path_rms_m * 1e3
    t["path_max_mm"] = t.path_max_m * 1e3
    t["effort_kN2s"] = t.effort / 1e6
    for column in ("stalls", "solve_p99_ms"):
        if column not in t:
            t[column] = np.nan
    offset = t["initial_offset_m"].fillna(0.0) if "initial_offset_m" in t else 0.0
    heading = t["initial_heading"].fillna("scenario") if "initial_heading" in t else "scenario"
    t["monte_carlo"] = (offset > 0) | (heading == "any")
    t["success"] = run_success(t)
    t["success_text"] = np.where(t.success, "yes", "no")
    return t


def run_success(t: pd.DataFrame) -> pd.Series:
    """Each run's ``success`` (docs/outputs.md): the stored field; a table from before the
    field existed falls back to status ``ok`` (error rows are never a success)."""
    if "success" not in t:
        return t.status == "ok"
    stored = t.success.map(lambda v: str(v).lower() in ("true", "1", "1.0"))
    return stored & (~t.status.isin(NO_SCORES))


def scenarios_of(t: pd.DataFrame, root: Path) -> dict[str, Scenario]:
    """Each scenario of the table by name, from the resolved scenario the store kept (a
    file's scenario is labelled by its name, which names no file)."""
    return {str(name): stored_scenario(root, g.iloc[0]) for name, g in t.groupby("scenario")}


def plain_paper_runs(t: pd.DataFrame) -> pd.DataFrame:
    """The fixed and logistic runs of the paper's scenarios that did not error: the cases
    every solver runs."""
    return t[t.policy.isin(PLAIN_POLICIES) & t.scenario.isin(PAPER_SCENARIOS)
             & (~t.status.isin(NO_SCORES))]  # fmt: skip


def common_runs(t: pd.DataFrame) -> pd.DataFrame:
    """The cases every solver runs, on which solvers are ranked: the paper scenarios' fixed
    and logistic runs, or, in a study that ran none of the paper's scenarios, the fixed
    and logistic runs of every scenario it ran."""
    plain = plain_paper_runs(t)
    if not plain.empty:
        return plain
    return t[t.policy.isin(PLAIN_POLICIES) & (~t.status.isin(NO_SCORES))]


def declared(g: pd.DataFrame, column: str) -> bool:
    """A boolean declaration stamped into the runs (``solver_peer``, ...); False where the
    store predates it."""
    return bool(g[column].fillna(False).astype(bool).any()) if column in g else False


def family_of(g: pd.DataFrame) -> str:
    """The runs' solver family as stamped (empty where the store predates it)."""
    if "solver_family" not in g:
        return ""
    values = g.solver_family.dropna().astype(str)
    return str(values.iloc[0]) if len(values) else ""


def is_peer(g: pd.DataFrame) -> bool:
    """The runs' solver declares itself a peer."""
    return declared(g, "solver_peer")


def is_plugin_run(g: pd.DataFrame) -> bool:
    """The runs' solver was loaded as a plugin (its ``solver`` is ``where:Class``)."""
    return "solver" in g and bool(g.solver.astype(str).map(is_plugin).any())


def role(g: pd.DataFrame) -> str:
    """``reference``, ``peer``, ``plugin`` (a solver loaded as a plugin, never the suite's
    own) or ``ours``, as the runs' solver declares itself."""
    if declared(g, "solver_reference"):
        return "reference"
    if is_peer(g):
        return "peer"
    return "plugin" if is_plugin_run(g) else "ours"


def reference_label(t: pd.DataFrame) -> str | None:
    """The label of the declared reference solver's plain variant (the one without options
    when it ran), or None when no run declares it."""
    groups = t.groupby("solver_label")
    refs = sorted({str(label) for label, g in groups if declared(g, "solver_reference")})
    if not refs:
        return None
    plain = [r for r in refs if "[" not in r]
    return (plain or refs)[0]


def table(title: str, header: list[str], rows: list[list[Any]], ident: str = "",
          note: str = "") -> dict[str, Any]:  # fmt: skip
    """A table as the templates render it (``id`` for its anchor, ``note`` under it)."""
    return {"title": title, "header": header, "rows": rows, "id": ident, "note": note}


def with_durations(t: pd.DataFrame, scenarios: dict[str, Scenario]) -> pd.DataFrame:
    """``t`` with ``duration_s``: each run's simulated time (its steps times its scenario's
    sampling period), which counts as the convergence time of a run that never converged."""
    dt = t.scenario.map({name: sc.dt for name, sc in scenarios.items()}).astype(float)
    return t.assign(duration_s=t.steps.astype(float) * dt)


def pass_column(figure: str, k: int) -> str:
    """The column of a timed run's timing-protocol ``figure`` (``median``, ``p99``, ``max``,
    ``core``) in pass ``k`` (ms; :mod:`reports.sections.timing` stamps them)."""
    return f"protocol_pass{k}_{figure}_ms"


STUDY_MEDIAN = "study_solve_median_ms"
"""Every run's median step as its study measured it (ms), kept beside the timing protocol's
(which replaces ``solve_median_ms`` where it timed the run): for ratios between runs the
protocol timed and runs it did not, on one clock."""


def study_median_ms(run: pd.Series) -> float:
    """A run's median step as its study measured it (ms): the wall clock inside the study,
    also where the timing protocol replaced its ``solve_median_ms``."""
    value = run.get(STUDY_MEDIAN)
    value = run.get("solve_median_ms") if value is None or pd.isna(value) else value
    return float(value) if value is not None and not pd.isna(value) else math.nan
