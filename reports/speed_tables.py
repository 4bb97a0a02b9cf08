"""The report's speed tables: the peers against the fastest peer, the speed targets, and
the exported C controller's timing. Statistics only; no rendering."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.harness.store import RESULTS_CSV, load_results
from benchmarks.studies.export_c import EXPORT_DIR, EXPORT_TIMING_JSON
from reports import solver_checks
from reports.analysis import core_ms, fastest_peer, median_step_ms, median_text, peer_ratio
from reports.common import (
    common_runs,
    fmt,
    is_peer,
    paper_scenarios_text,
    prepare,
    role,
    scenario_order,
    side_by_side,
    table,
)

SPEED_DIR = "speed"
"""Where a store of ``configs/speed.toml``'s runs is read from, if a user made one
(``make bench`` times those solvers under the timing protocol instead)."""


def peer_table(t: pd.DataFrame) -> dict[str, Any] | None:
    """Every solver against the fastest peer on the same runs: median step time, its ratio
    to the fastest peer's, path RMS, mean surge and failed solves."""
    best = fastest_peer(t)
    if best is None:
        return None
    plain = common_runs(t)
    best_core = core_ms(plain[plain.solver_label == best[0]])
    rows = []
    for label, g in plain.groupby("solver_label", sort=True):
        median = median_step_ms(g)
        core = core_ms(g)
        rows.append([str(label), "peer" if is_peer(g) else role(g), str(len(g)),
                     fmt(median, "{:.3f}"), fmt(peer_ratio(g, plain, best), "{:.2f}"),
                     fmt(core, "{:.3f}"), fmt(core / best_core, "{:.2f}"),
                     fmt(float(g.path_rms_m.median()) * 1e3, "{:.2f}"),
                     fmt(float(g.speed_mean.median()), "{:.3f}"),
                     fmt(float(g.failures.fillna(0).sum()), "{:.0f}")])  # fmt: skip
    rows.sort(key=lambda r: float(r[3]) if r[3] != "-" else math.inf)
    title = (
        f"Peers and the suite's own solvers on the same runs ({paper_scenarios_text(plain)}, "
        f"fixed and logistic weights): {median_text(t)}, "
        f"and its multiple of the fastest peer's ({best[0]}; the leaderboard's, the median of "
        "the per-pass ratios where the protocol timed the runs); core: the same on the "
        "solver's own clock where it reports one (the step less the call from Python)"
    )
    header = [
        "solver",
        "role",
        "runs",
        "median step (ms)",
        "/ fastest peer",
        "core (ms)",
        "core / fastest peer's",
        "path RMS (mm, median)",
        "mean surge (m/s, median)",
        "failed solves",
    ]
    return table(title, header, rows, "peers")


def peer_findings(t: pd.DataFrame) -> list[str]:
    """Which peer is fastest and by how much, and where the suite's own solvers stand."""
    peers_table = peer_table(t)
    best = fastest_peer(t)
    if not peers_table or best is None:
        return []
    rows = peers_table["rows"]
    peers = [r for r in rows if r[1] == "peer" and r[0] != best[0] and r[3] != "-"]
    ours = [r for r in rows if r[1] == "ours" and r[4] != "-"]
    text = f"Peers. The fastest peer is {best[0]} at {best[1]:.3f} ms a step"
    if peers:
        runner = min(peers, key=lambda r: float(r[3]))
        ratio = float(runner[3]) / best[1]
        text += ((f", {ratio:.1f}x faster than the next peer ({runner[0]})" if ratio >= 1.05
                  else f", about as fast as the next peer ({runner[0]}, "
                  f"{float(runner[3]):.3f} ms)") if ratio >= 1.0
                 else f" of the peers that succeeded in every run ({runner[0]}, at "
                 f"{float(runner[3]):.3f} ms, is faster but did not)")  # fmt: skip
    if ours:
        faster = [r[0] for r in ours if float(r[4]) < 1.0]
        text += f"; of the suite's own solvers {len(faster)} of {len(ours)} are faster than it" + (
            f" ({', '.join(faster)})" if faster else ""
        )
    return [text + "."]


SPEED_RUN_CONDITIONS = "one worker, one run at a time: the targets' conditions"
PROTOCOL_CONDITIONS = "the timing protocol: one pinned CPU, solvers interleaved pass by pass"
STUDY_RUN_CONDITIONS = "the study's runs"
"""The conditions of the study's own timings; the title adds how many ran at a time."""


def speed_target_table(t: pd.DataFrame, conditions: str | None = None,
                       accuracy: dict[str, tuple[str, str]] | None = None
                       ) -> dict[str, Any] | None:  # fmt: skip
    """Each solver's median over the paper scenarios' fixed and logistic runs of the per-run
    median step time, against the target its registry entry declares (a QP-backend variant
    is held to its solver's) and as a multiple of the fastest peer in the same runs: met or
    missed, never hidden. With ``accuracy`` (conformance results: label -> (setting, error
    reached)) two columns say at which tolerance each solver ran and which error it reached
    on the certified set."""
    plain = common_runs(t)
    if conditions is None:
        conditions = f"{STUDY_RUN_CONDITIONS}, {side_by_side(t)}"
    if "speed_target_ms" not in plain:
        return None
    best = fastest_peer(t)
    rows = []
    for label, g in plain.groupby("solver_label", sort=True):
        target = float(g.speed_target_ms.astype(float).max())
        if not math.isfinite(target):
            continue
        median = median_step_ms(g)
        verdict = "met" if median <= target else f"missed ({median / target:.2f}x the target)"
        ratio = fmt(peer_ratio(g, plain, best), "{:.2f}") if best else "-"
        row = [
            str(label),
            str(len(g)),
            f"{median:.3f}",
            fmt(core_ms(g), "{:.3f}"),
            f"{target:g}",
            verdict,
            ratio,
        ]
        if accuracy is not None:
            row += list(accuracy.get(str(label), ("-", "-")))
        rows.append(row)
    if not rows:
        return None
    scenarios = ", ".join(scenario_order(plain.scenario))
    peer = f"{best[0]}, {best[1]:.3f} ms" if best else "none in these runs"
    if best and best[0] not in {r[0] for r in rows}:
        peer += " (it declares no target of its own, so it has no row)"
    title = (
        f"Speed against the targets: {median_text(t)} (ms), scenario {scenarios}, fixed and "
        "logistic weights, N = 10, warm-started "
        f"({conditions}); fastest peer in these runs (of the peers that solved all of "
        f"them): {peer}"
    )
    header = [
        "solver",
        "runs",
        "median (ms)",
        "core (ms)",
        "target (ms)",
        "verdict",
        "/ fastest peer",
    ]
    if accuracy is not None:
        header += ["ran at", "error reached (median / max cost gap, certified set)"]
    return table(title, header, rows, "speed-targets")


def _realtime_peer_cores(t: pd.DataFrame | None, scenario: str, beta: float
                         ) -> list[tuple[str, float]]:  # fmt: skip
    """(label, median core time in ms) of every real-time peer's runs of ``scenario`` at
    logistic ``beta`` that report a core time."""
    if t is None or "solver_realtime" not in t or "solver_peer" not in t:
        return []
    column = "core_median_ms" if "core_median_ms" in t else "core_time_median_ms"
    if column not in t:
        return []
    runs = t[(t.scenario == scenario) & (t.policy == "logistic") & (t.beta == beta)
             & t.solver_peer.fillna(False).astype(bool)
             & t.solver_realtime.fillna(False).astype(bool)]  # fmt: skip
    out = []
    for label, g in runs.groupby("solver_label", sort=True):
        core = g[column].astype(float).dropna()
        if len(core):
            out.append((str(label), float(core.median())))
    return out


def export_timing_table(root: Path, runs: pd.DataFrame | None = None) -> dict[str, Any] | None:
    """The exported C controller's step time beside the Python-called solver's on the same
    closed loop, from ``root``/export/export_timing.json (``python -m benchmarks export
    --measure``), if it is there; and beside the core time of every real-time peer on the
    same case in ``runs``."""
    path = root / EXPORT_DIR / EXPORT_TIMING_JSON
    if not path.is_file():
        return None
    t = json.loads(path.read_text(encoding="utf-8"))
    python = t.get("python_median_ms")

    def row(label: str, key: str, failed: str) -> list[str]:
        median = t.get(f"{key}_median_ms")
        ratio = median / python if median is not None and python else None
        if key == "c" and t.get("c_over_python") is not None:
            ratio = t["c_over_python"]
        return [label, fmt(median, "{:.4f}"), fmt(ratio, "{:.2f}"),
                fmt(t.get(f"{key}_p95_ms"), "{:.4f}"), fmt(t.get(f"{key}_max_ms"), "{:.3f}"),
                fmt(t.get(f"{key}_first_ms"), "{:.3f}"),
                fmt(t.get(failed), "{:.0f}")]  # fmt: skip

    title = (
        f"The controller as standalone C: {t.get('solver')} on {t.get('scenario')} "
        f"(logistic beta = {t.get('beta', math.nan):g}, {t.get('steps')} steps), step time "
        "over the warm-started steps of the exported C library called from its C closed "
        f"loop ({t.get('compiler', 'gcc')}) and of the same solver called from Python, same "
        + (
            f"machine, timed on one pinned CPU after a discarded run of each, the two in turn "
            f"for {t['passes']} passes (medians over the passes, the ratio the median of "
            "per-pass ratios, wall clock); "
            if t.get("passes")
            else "machine; "
        )
        + "the two trajectories differ by "
        f"{fmt(t.get('max_position_difference_m'), '{:.1e}')} m at most (on a shared machine "
        "the maxima include preemptions)"
    )
    header = ["controller", "median step (ms)", "/ Python-called", "p95 step (ms)",
              "max step (ms)", "first step (ms)", "failed steps"]  # fmt: skip
    rows = [row("C library (mompc_step)", "c", "c_failed_steps"),
            row("Python-called (solve)", "python", "python_failed_steps")]  # fmt: skip
    c_median = t.get("c_median_ms")
    for label, core in _realtime_peer_cores(runs, str(t.get("scenario")),
                                            float(t.get("beta", math.nan))):  # fmt: skip
        ratio = fmt(c_median / core if c_median else None, "{:.2f}")
        rows.append([f"{label}: its own core time (peer, real-time)", fmt(core, "{:.4f}"),
                     f"C library / this: {ratio}", "-", "-", "-", "-"])  # fmt: skip
    return table(title, header, rows, "export-timing")


def _speed_targets(root: Path, t: pd.DataFrame) -> dict[str, Any] | None:
    """From the study's runs when the timing protocol timed them all, else from
    ``root``/speed (``configs/speed.toml`` run with one worker) when it is there, else from
    the study's own runs as they were timed; with the conformance results' accuracy columns when
    ``root`` holds them."""
    speed_root = root / SPEED_DIR
    accuracy = solver_checks.accuracy_reached(root)
    if "timed_by" in t and bool((common_runs(t).timed_by == "protocol").all()):
        return speed_target_table(t, PROTOCOL_CONDITIONS, accuracy)
    if (speed_root / RESULTS_CSV).is_file():
        return speed_target_table(prepare(load_results(speed_root)), SPEED_RUN_CONDITIONS,
                                  accuracy)  # fmt: skip
    return speed_target_table(t, f"{STUDY_RUN_CONDITIONS}, {side_by_side(t)}", accuracy)
