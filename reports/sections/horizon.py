"""The horizon study's section: solve time against the horizon N, from ``horizon.csv``
(``python -m benchmarks horizon``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.studies.horizon import HORIZON_CSV, horizon_lines, loglog_slope
from reports.common import fmt, table
from reports.sections import Section


def _steps(study: pd.DataFrame) -> str:
    """``"60 closed-loop steps, "`` from the study's steps column ("" without one)."""
    if "steps" not in study or study.steps.isna().all():
        return ""
    counts = sorted({int(n) for n in study.steps.dropna()})
    return f"{'/'.join(str(n) for n in counts)} closed-loop steps, "


def _scenario(study: pd.DataFrame) -> str:
    """``Paper scenario`` or ``Scenario vehicle-otter`` (the study's ``scenario`` column)."""
    if "scenario" not in study or study.scenario.isna().all() or \
            set(study.scenario.dropna()) == {"paper"}:  # fmt: skip
        return "Paper scenario"
    return f"Scenario {', '.join(sorted(set(study.scenario.dropna())))}"


def horizon_table(root: Path) -> dict[str, Any] | None:
    """The horizon study's table (``python -m benchmarks horizon``), if it was run."""
    path = root / HORIZON_CSV
    if not path.is_file():
        return None
    study = pd.read_csv(path)
    Ns = sorted(study.N.unique())
    rows = []
    for solver, g in study.groupby("solver"):
        by_n = dict(zip(g.N, g.median_ms, strict=True))
        fails = dict(zip(g.N, g.failures, strict=True))
        cells = [fmt(by_n.get(n), "{:.3f}") + (f" ({fails[n]} failed)" if fails.get(n) else "")
                 for n in Ns]  # fmt: skip
        g = g.sort_values("N")
        iterations = g.iterations_median.to_numpy(float)
        per_iteration = loglog_slope(g.N.to_numpy(float), g.median_ms.to_numpy() / iterations)
        rows.append(
            [
                solver,
                *cells,
                fmt(g.loglog_slope.iloc[0], "{:.2f}"),
                ", ".join(f"{i:g}" for i in iterations),
                fmt(per_iteration, "{:.2f}"),
            ]
        )
    short = sorted(set(study.solver) - set(study[max(Ns) == study.N].solver))
    note = "; ".join(f"{s}: {horizon_lines().trimmed.get(s, 'not run at every N')}" for s in short)
    title = (
        'Median solve time per step (ms) against the horizon N ("(k failed)": failed solves '
        "at that N) and its log-log slope; the median iterations a step at each N, in the "
        "order of the N columns, and the log-log slope of the time divided by the "
        "iterations, which separates the work an iteration from the iterations' growth "
        "(equal to the slope where the iterations do not change). "
        f"{_scenario(study)} from its start, {_steps(study)}logistic beta = 1; "
        + (f"timed under the timing protocol (CPU time, one pinned CPU, median over "
           f"{int(study.passes.max())} passes, the solvers interleaved)"
           if "passes" in study else "timed on two workers in parallel")
        + "; docs/scores.md (Horizon study) says why the study runs the steps it does"
    )  # fmt: skip
    return table(
        title,
        [
            "solver",
            *(f"N = {n}" for n in Ns),
            "slope",
            "iterations at each N",
            "slope of time / iteration",
        ],
        rows,
        "horizon",
        f"Measured at short horizons only: {note}" if note else "",
    )


def _build(root: Path, runs: pd.DataFrame) -> list[dict[str, Any]]:
    del runs  # the study has its own file
    found = horizon_table(root)
    return [found] if found is not None else []


SECTION = Section("horizon", "Solve time against the horizon", "studies", _build)
