"""The horizon study's section: solve time against the horizon N, from ``horizon.csv``
(``python -m benchmarks horizon``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.studies.horizon import HORIZON_CSV, horizon_lines, loglog_slope
from reports.common import fmt, table
from reports.sections import Section
from solvers.plugins import is_plugin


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


LEVELS = ("wall_median_ms", "core_median_ms")
"""The two clocks of every step: the call from Python, the solver's own core."""


def _fastest_peers(at_n: pd.DataFrame, level: str) -> dict[bool, float]:
    """The fastest peer's median at one N on the clock ``level`` (``wall_median_ms`` or
    ``core_median_ms``) per class (real-time or not), of the peers without a failed solve."""
    peers = at_n[at_n.solver_peer.astype(bool) & (at_n.failures.fillna(0) == 0)]
    return {bool(rt): float(g[level].min()) for rt, g in peers.groupby("solver_realtime")
            if g[level].notna().any()}  # fmt: skip


def _level_cell(row: pd.Series, best: dict[str, dict[bool, float]]) -> str:
    """``wall / core (wall's, core's multiple of the fastest peer's)`` of one solver at one N."""
    realtime = bool(row.solver_realtime)
    values = [row.wall_median_ms, row.core_median_ms]
    multiples = [v / best[level][realtime] if realtime in best[level] and pd.notna(v) else None
                 for v, level in zip(values, LEVELS, strict=True)]  # fmt: skip
    text = " / ".join(fmt(v, "{:.3f}") for v in values)
    return f"{text} ({' / '.join(fmt(m, '{:.2f}') for m in multiples)})"


def horizon_levels_table(root: Path) -> dict[str, Any] | None:
    """The horizon study's two levels of time at each N, each against the fastest peer of
    its class (real-time solvers against real-time peers, converged against converged)."""
    path = root / HORIZON_CSV
    if not path.is_file():
        return None
    study = pd.read_csv(path)
    if not set(LEVELS) | {"solver_peer", "solver_realtime"} <= set(study.columns):
        return None
    Ns = sorted(study.N.unique())
    best = {n: {level: _fastest_peers(study[study.N.eq(n)], level) for level in LEVELS}
            for n in Ns}  # fmt: skip
    rows = []
    for solver, g in study.groupby("solver"):
        by_n = {int(row.N): _level_cell(row, best[row.N]) for _, row in g.iterrows()}
        name = str(g.solver_name.iloc[0]) if "solver_name" in g else str(solver)
        role = "peer" if bool(g.solver_peer.iloc[0]) else "plugin" if is_plugin(name) else "ours"
        kind = "real-time" if bool(g.solver_realtime.iloc[0]) else "converged"
        rows.append([solver, role, kind, *(by_n.get(int(n), "-") for n in Ns)])
    rows.sort(key=lambda r: (r[2], r[1], r[0]))
    title = (
        "The same study at two levels: median wall time of the call from Python / median "
        "core time on the solver's own clock (ms, '-' where it reports none), and in "
        "brackets each one's multiple of the fastest peer's of the same class at that N "
        "(real-time solvers against the fastest real-time peer, converged against the "
        "fastest converged one; peers with a failed solve at that N are not a yardstick). "
        "The difference of the two levels is what the interface from Python costs"
    )
    header = ["solver", "role", "class", *(f"N = {n}" for n in Ns)]
    return table(title, header, rows, "horizon-levels")


def _build(root: Path, runs: pd.DataFrame) -> list[dict[str, Any]]:
    del runs  # the study has its own file
    found = [horizon_table(root), horizon_levels_table(root)]
    return [f for f in found if f is not None]


SECTION = Section("horizon", "Solve time against the horizon", "studies", _build)
