"""The timing protocol's section: its figures replace the step times the study's runs
measured under their own contention, and its table says how they were taken.

Reads ``timing.csv`` and ``timing_conditions.json`` (``python -m benchmarks timing``); a
figure is used only for the stored run it timed (same key and hash).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.studies.timing import TIMING_CONDITIONS_JSON, TIMING_CSV, summarise
from reports.common import STUDY_MEDIAN, fmt, pass_column, table
from reports.sections import Section

TIMED_COLUMNS = {"median_ms": ("solve_median_ms", "median"), "p95_ms": ("solve_p95_ms", "median"),
                 "p99_ms": ("solve_p99_ms", "median"),
                 "max_ms": ("solve_max_ms", "max"), "first_ms": ("solve_first_ms", "median"),
                 "core_median_ms": ("core_median_ms", "median")}  # fmt: skip
"""Protocol figure -> (the run's column it replaces, how the passes are combined)."""
OPTIONAL_FIGURES = {"p95_ms"}
"""Figures a protocol's rows may lack (rows written before it was recorded): a timed run's
column is then left empty rather than holding the study's own figure beside the
protocol's."""

UNSTABLE_SPREAD = 0.2
"""A figure whose passes range over more than this share of its median is marked."""
BUSY_LOAD = 1.5
"""A 1-minute load average above this during timing (the timing process itself is 1)
means something else ran: the figures are marked as timed on a busy machine."""


def protocol_rows(root: Path) -> pd.DataFrame | None:
    """The protocol's rows of ``root`` (one per solver, run and pass), None without."""
    path = root / TIMING_CSV
    if not path.is_file():
        return None
    rows = pd.read_csv(path)
    needed = {"solver_label", "key", "hash", "pass", "wall_median_ms",
              *(f for f in TIMED_COLUMNS if f not in OPTIONAL_FIGURES)}  # fmt: skip
    return rows if not rows.empty and needed <= set(rows.columns) else None


def protocol_conditions(root: Path) -> dict[str, Any] | None:
    path = root / TIMING_CONDITIONS_JSON
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None


def apply_protocol(t: pd.DataFrame, root: Path) -> pd.DataFrame:
    """``t`` with the step-time columns of every run the protocol timed replaced by the
    protocol's figures (combined over its passes) and ``timed_by`` saying which: the
    protocol, or the study's own runs."""
    out = t.copy()
    out["timed_by"] = "study"
    out[STUDY_MEDIAN] = out.solve_median_ms if "solve_median_ms" in out else math.nan
    rows = protocol_rows(root)
    if rows is None:
        return out
    combined = rows.reindex(columns=[*rows.columns, *(OPTIONAL_FIGURES - set(rows.columns))])
    combined = combined.groupby(["key", "hash"]).agg(
        **{figure: (figure, how) for figure, (_, how) in TIMED_COLUMNS.items()}
    )
    index = pd.MultiIndex.from_arrays([out.key.astype(str), out.hash.astype(str)])
    timed = index.isin(combined.index)
    if not timed.any():
        return out
    found = combined.reindex(index[timed])
    for figure, (column, _) in TIMED_COLUMNS.items():
        out.loc[timed, column] = found[figure].to_numpy(float)
    out.loc[timed, "timed_by"] = "protocol"
    return _with_pass_figures(out, rows, timed)


PASS_FIGURES = {"median": "median_ms", "p99": "p99_ms", "max": "max_ms",
                "core": "core_median_ms"}  # fmt: skip
"""The figures each timed run carries for every pass -> the protocol's row column: from
them :func:`reports.analysis.protocol_figures` combines the passes of any set of runs the
way :func:`benchmarks.studies.timing.summarise` combines all of a solver's."""


def _with_pass_figures(out: pd.DataFrame, rows: pd.DataFrame, timed: Any) -> pd.DataFrame:
    """``out`` with each timed run's own figures of every pass (:data:`PASS_FIGURES`,
    :func:`pass_column`), nan in a pass that did not time it."""
    index = pd.MultiIndex.from_arrays([out.key.astype(str), out.hash.astype(str)])
    for k, one in rows.groupby("pass"):
        by_run = one.set_index(["key", "hash"])
        by_run = by_run[~by_run.index.duplicated()]
        found = by_run.reindex(index[timed])
        for figure, column in PASS_FIGURES.items():
            name = pass_column(figure, int(str(k)))
            out[name] = math.nan
            out.loc[timed, name] = found[column].to_numpy(float)
    return out


def busy(conditions: dict[str, Any]) -> bool:
    """Whether the machine was busy with other work while the protocol timed."""
    moments = [conditions.get("start", {}), conditions.get("end", {}),
               *conditions.get("per_pass", [])]  # fmt: skip
    loads = [m.get("load_1min") for m in moments]
    return any(v is not None and v > BUSY_LOAD for v in loads)


def conditions_text(conditions: dict[str, Any]) -> str:
    """One sentence: how the protocol's figures were taken."""
    cpu = conditions.get("cpu")
    pinned = f"one process pinned to CPU {cpu}" if cpu is not None else "one process"
    start, end = conditions.get("start", {}), conditions.get("end", {})
    speed = ""
    if start.get("calibration_s") and end.get("calibration_s"):
        speed = (f"; the fixed calibration workload took {start['calibration_s'] * 1e3:.0f} ms "
                 f"before the timing protocol and {end['calibration_s'] * 1e3:.0f} ms after it "
                 "(how the machine's speed moved while the protocol timed)")  # fmt: skip
    mhz = start.get("cpu_mhz")
    return (
        f"{pinned}, every solver set up and compiled first and nothing else of the study "
        "running; step times are the process's CPU time over the harness's timed region "
        "(what the solve computed, not the time other work held the CPU; the clock reads' "
        f"own {fmt(conditions.get('clock_cost_us'), '{:.2f}')} us taken off), wall time "
        f"beside it; {conditions.get('passes')} timed passes{_pass_rule(conditions)} after "
        f"{conditions.get('warmup_passes')} discarded warm-up pass(es), each pass every "
        f"solver's closed loop of each of the {conditions.get('cases')} cases "
        f"({conditions.get('steps')} steps, the stored run repeated and checked), the "
        "solvers interleaved case by case in an order rotated every pass; figures: the "
        "median over passes, ratios the median of per-pass ratios; load average "
        f"{fmt(start.get('load_1min'), '{:.2f}')} at the start, "
        f"{fmt(end.get('load_1min'), '{:.2f}')} at the end"
        + (f"; CPU clock {mhz:.0f} MHz" if mhz else "")
        + _collector_text(conditions)
        + speed
    )


def _collector_text(conditions: dict[str, Any]) -> str:
    """How the garbage collector stood while the protocol timed, where recorded."""
    count = conditions.get("gc_full_collections")
    if count is None:
        return ""
    return (
        f"; the set-up's objects out of the garbage collector's reach, {count} full "
        "collection(s) while it timed"
    )


def _pass_rule(conditions: dict[str, Any]) -> str:
    """`` (at least 2, up to 3 while ... disagree by more than 5 %)`` where the protocol's
    passes followed its agreement rule, "" for a fixed number of passes."""
    low, high = conditions.get("min_passes"), conditions.get("max_passes")
    agreement = conditions.get("agreement")
    if low is None or high is None or agreement is None or low >= high:
        return ""
    apart = conditions.get("disagreeing") or []
    after = (f"; the last still disagreed for {', '.join(apart)}" if apart else
             "; they agreed")  # fmt: skip
    return (
        f" (at least {low}, up to {high} while some solver's pass medians disagree by "
        f"more than {agreement:.0%}{after})"
    )


def spread_unstable(median: float, lo: float, hi: float) -> bool:
    """Whether a figure's passes ranged over more than :data:`UNSTABLE_SPREAD` of it."""
    return bool(median > 0 and (hi - lo) / median > UNSTABLE_SPREAD)


def protocol_table(root: Path, yardstick: str | None) -> dict[str, Any] | None:
    """Per solver: the protocol's median step with its range over the passes, the ratio
    to the yardstick, p99, worst step, first solve, core time and the replay check."""
    rows = protocol_rows(root)
    conditions = protocol_conditions(root)
    if rows is None or conditions is None:
        return None
    s = summarise(rows, yardstick).sort_values("median_ms")
    body = []
    for r in s.to_dict("records"):
        median, lo, hi = float(r["median_ms"]), float(r["median_lo_ms"]), float(r["median_hi_ms"])
        mark = " (unstable)" if spread_unstable(median, lo, hi) else ""
        body.append([str(r["solver_label"]), f"{median:.3f}{mark}", f"[{lo:.3f}, {hi:.3f}]",
                     fmt(r["vs_yardstick"], "{:.2f}"), fmt(r["wall_median_ms"], "{:.3f}"),
                     fmt(r["wall_vs_yardstick"], "{:.2f}"), fmt(r["p99_ms"], "{:.3f}"),
                     f"{fmt(r['max_ms'], '{:.2f}')} / {fmt(r['wall_max_ms'], '{:.2f}')}",
                     fmt(r["first_ms"], "{:.2f}"),
                     fmt(r["core_median_ms"], "{:.3f}"),
                     "yes" if r["replay_equal"] else "NO: not the stored run"])  # fmt: skip
    title = "How the timings were taken: " + conditions_text(conditions)
    if busy(conditions):
        title += (f". WARNING: the load average exceeded {BUSY_LOAD:g} while timing: other "
                  "work ran, and these figures carry its noise")  # fmt: skip
    name = yardstick or "yardstick"
    header = ["solver", "median CPU (ms)", "range over passes", f"x {name}", "median wall (ms)",
              f"wall x {name}", "worst run's p99 CPU (ms)", "max CPU / wall (ms)",
              "first solve (ms)", "core median (ms)", "same decisions as the study"]  # fmt: skip
    note = (f"(unstable): the passes' CPU medians ranged over more than "
            f"{UNSTABLE_SPREAD:.0%} of the median; wall: the same solves on the wall clock, "
            "preemptions by other work included (a long solve meets more of them, so wall "
            "ratios grow with the machine's load); core: the solver's own clock, where it "
            "reports one (the rest of the step is the call from Python). A solver's median is "
            "the median over passes of each pass's median over the runs, its p99 the worst "
            "run's p99 (each run's the median over the passes), its max the worst step of "
            "all passes, its "
            "ratios the median of the per-pass ratios: the figures every section of the "
            "report shows for these runs (the leaderboard, the answers, the headline "
            "figure, the peers and the speed targets)")  # fmt: skip
    return table(title, header, body, "timing-protocol", note)


def _build(root: Path, runs: pd.DataFrame) -> list[dict[str, Any]]:
    from reports.analysis import yardstick

    found = protocol_table(root, yardstick(runs))
    return [found] if found is not None else []


SECTION = Section("timing", "How the timings were taken", "rankings", _build, apply_protocol)
