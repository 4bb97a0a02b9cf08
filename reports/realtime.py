"""The report's real-time section: worst-case step times against the sampling period, the
real-time verdict per solver, and the measured reasons behind the failed solves left.

Reads the suite's table only (``results.csv`` rows, prepared by :mod:`reports.render`).
Runs in deadline mode (a ``deadline_ms``) are kept apart from the runs without one: they
answer a different question (can the controller be held to its period) and would
otherwise count twice in the tables of the free-running study.
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from benchmarks.harness.outcome import NO_SCORES
from benchmarks.policies.kinds import SOLVING_POLICIES
from reports.common import plural, scenario_order
from solvers.reference import name_of
from solvers.registry import REGISTRY

PERIOD_MS = 100.0
"""The sampling period of every named scenario (dt = 0.1 s), ms: the real-time bound."""


RUN_IDENTITY = ("solver_label", "weighting", "scenario", "seed")
"""What makes two runs the same case apart from the deadline."""


def clean_deadline_runs(held: pd.DataFrame) -> pd.DataFrame:
    """The runs in deadline mode whose deadline never acted: no step over it and no solver
    stopped by its time budget. Their decisions, hence their trajectories and scores, are
    the nominal run's (the deadline only replaces late results and ends budgeted solves)."""
    if held.empty:
        return held
    if "deadline_misses" not in held or "deadline_stops" not in held:
        return held.iloc[0:0]
    acted = (held.deadline_misses.fillna(1) != 0) | (held.deadline_stops.fillna(1) != 0)
    return held.loc[~acted]


def nominal_runs(free: pd.DataFrame, held: pd.DataFrame) -> tuple[pd.DataFrame, int]:
    """The free-running study: the runs without a deadline, and for each case that has no
    such run, its deadline run where the deadline never acted (:func:`clean_deadline_runs`);
    returns them with the number of cases whose only run the deadline did act on (those
    are left to the real-time section)."""
    cases = set(free[list(RUN_IDENTITY)].itertuples(index=False, name=None)) if len(free) else set()
    if held.empty:
        return free, 0
    own = [tuple(r) not in cases for r in held[list(RUN_IDENTITY)].itertuples(index=False)]
    candidates = held[own]
    clean = clean_deadline_runs(candidates)
    return pd.concat([free, clean]), len(candidates) - len(clean)


def split_deadline_runs(t: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(runs without a deadline, runs in deadline mode); older stores have no deadline."""
    if "deadline_ms" not in t:
        return t, t.iloc[0:0]
    on = t.deadline_ms.notna()
    return t[~on], t[on]


def _cell(g: pd.DataFrame) -> str:
    """``p99 / max`` (ms) over the runs of one solver and scenario: the largest per-run p99
    and the worst step (the cold first solve included)."""
    if g.empty:
        return "-"
    p99 = g.solve_p99_ms.astype(float).max() if "solve_p99_ms" in g else math.nan
    worst = g.solve_max_ms.astype(float).max()
    p99_text = "-" if not math.isfinite(p99) else f"{p99:.1f}"
    return f"{p99_text} / {worst:.1f}"


def _over(g: pd.DataFrame) -> int:
    """Steps over the deadline (the period without one) in the runs ``g``."""
    if "deadline_misses" not in g:
        return int((g.solve_max_ms.astype(float) > PERIOD_MS).sum())
    return int(g.deadline_misses.fillna(0).sum())


def verdict(g: pd.DataFrame, deadline: bool) -> str:
    """``real-time`` when no step of the runs ``g`` took longer than the deadline (the
    period), else how many steps in how many runs, and the worst."""
    over = _over(g)
    if over == 0:
        stops = int(g.deadline_stops.fillna(0).sum()) if "deadline_stops" in g else 0
        extra = (f" ({plural(stops, 'solve')} stopped at the budget)"
                 if deadline and stops else "")  # fmt: skip
        return "real-time" + extra
    runs = int((g.deadline_misses.fillna(0) > 0).sum()) if "deadline_misses" in g else over
    word = "missed deadlines" if deadline else "steps over 100 ms"
    return (f"not real-time: {over} {word} in {runs} of {len(g)} runs, worst "
            f"{_worst_ms(float(g.solve_max_ms.astype(float).max()))} ms")  # fmt: skip


def _worst_ms(ms: float) -> str:
    """A worst step in ms to the digits that show it above the period (100.5, not 100)."""
    return f"{ms:.0f}" if ms >= PERIOD_MS + 1 or ms < PERIOD_MS - 1 else f"{ms:.1f}"


def _by_solver_and_policy(runs: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """(row label, runs) per solver: its fixed and logistic runs under its name, and each
    solving policy's apart (``ipopt (lexicographic)``): those solve several times a step."""
    kind = runs.policy.where(runs.policy.isin(SOLVING_POLICIES), "")
    out = []
    for (label, policy), g in runs.groupby([runs.solver_label, kind], sort=True):
        out.append((f"{label} ({policy})" if policy else str(label), g))
    return out


def worst_case_table(runs: pd.DataFrame, deadline: bool) -> dict[str, Any] | None:
    """Per solver: ``p99 / max`` step time (ms) per scenario, the worst cold first solve,
    the steps over the period (or the deadline) and the real-time verdict."""
    runs = runs[~runs.status.isin(NO_SCORES)]
    if runs.empty:
        return None
    scenarios = sorted(runs.scenario.unique())
    rows = []
    for label, g in _by_solver_and_policy(runs):
        cells = [_cell(g[g.scenario == s]) for s in scenarios]
        first = g.solve_first_ms.astype(float).max()
        rows.append([str(label), str(len(g)), *cells, f"{first:.1f}", str(_over(g)),
                     verdict(g, deadline)])  # fmt: skip
    mode = ("under the 100 ms deadline (deadline mode: a budgeted solver stops itself, a late "
            "decision is a miss and the shifted previous plan is applied, so these runs' "
            "decisions and scores depend on the machine's load, unlike every other run's)"
            if deadline else "without a deadline")  # fmt: skip
    return {"title": f"Worst-case step time {mode}: per scenario the largest per-run p99 and "
                     "the worst step, the cold first solve included (ms, p99 / max over the "
                     f"runs), against the {PERIOD_MS:.0f} ms sampling period; timed inside "
                     "the study's own runs, side by side with others: worst cases include "
                     "the machine's preemptions",
            "header": ["solver", "runs", *(f"{s}: the study's p99 / max (ms)" for s in scenarios),
                       "worst first solve (ms)",
                       "missed deadlines" if deadline else "steps over 100 ms", "verdict"],
            "rows": rows}  # fmt: skip


def realtime_tables(free: pd.DataFrame, held: pd.DataFrame) -> list[dict[str, Any]]:
    """The worst-case tables of the runs without and with a deadline (Monte Carlo
    included), those that have runs."""
    tables = [worst_case_table(free, False), worst_case_table(held, True)]
    return [t for t in tables if t is not None]


def realtime_findings(free: pd.DataFrame, held: pd.DataFrame) -> list[str]:
    """One sentence per mode: which solvers (and solving policies) kept every step within
    the period."""
    out = []
    for runs, deadline in ((free, False), (held, True)):
        runs = runs[~runs.status.isin(NO_SCORES)]
        if runs.empty:
            continue
        groups = dict(_by_solver_and_policy(runs))
        ok = [s for s, g in groups.items() if _over(g) == 0]
        late = [f"{s} ({_over(g)})" for s, g in groups.items() if _over(g) > 0]
        mode = "Under the 100 ms deadline" if deadline else "Without a deadline"
        text = (
            f"Real time. {mode}, {len(ok)} of {len(groups)} solvers (a solving policy counted "
            f"apart) kept every decision "
            f"within the {PERIOD_MS:.0f} ms period in all {len(runs)} runs"
        )
        if ok:
            text += f" ({', '.join(ok)})"
        if late:
            word = "missed deadlines" if deadline else "steps over the period"
            text += f"; {word}: {', '.join(late)}"
        out.append(text + ".")
    return out


def _reason(g: pd.DataFrame) -> str:
    """The measured reason for the runs' failed solves that their solver's registry entry
    declares (a QP variant shares its solver's): its ``failure_reason`` for any scenario
    and its ``failure_reason_on`` of each scenario where these runs failed solves (never
    one of a scenario they do not hold); "" without one."""
    names = g.solver if "solver" in g else g.solver_label.map(name_of)
    spec = REGISTRY.get(str(names.iloc[0])) if len(g) else None
    if spec is None:
        return ""
    failing = g[g.failures.fillna(0) > 0].scenario.astype(str)
    pieces = [spec.failure_reason] if spec.failure_reason else []
    pieces += [f"on {name}: {spec.failure_reason_on[name]}"
               for name in scenario_order(failing) if name in spec.failure_reason_on]  # fmt: skip
    return "; ".join(pieces)


def realtime_limitations(free: pd.DataFrame, held: pd.DataFrame) -> list[str]:
    """The measured reason for each solver's failed solves where the method explains them,
    and a note on what the deadline counts on a loaded machine."""
    out = []
    runs = pd.concat([free, held])
    for label, g in runs.groupby("solver_label", sort=True):
        failed = int(g.failures.fillna(0).sum())
        reason = _reason(g)
        if failed and reason:
            out.append(f"{label}: {failed} failed solves; measured reason: {reason}.")
    if not held.empty:
        out.append(
            "Deadline misses are wall-clock: on a shared machine a solve can be descheduled "
            "past the deadline whatever its stopping rule; solvers without a time option "
            "(fatrop, casadi-sqp, dompc, pmp-cgmres) are held to the deadline by the harness "
            "alone."
        )
    return out
