"""The report's first screen: the leaderboard, the data of the headline figure and the
answer to "which solver?" (the study's description: :mod:`reports.study_description`).

Every number is computed here from the stored runs; the templates only render.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.policies.kinds import PLAIN_POLICIES
from benchmarks.studies.conformance import CONFORMANCE_VERDICTS_CSV
from benchmarks.studies.timing import AGREEMENT as AGREEMENT_OF_PASSES
from reports.analysis import CASE_KEYS, fastest_peer, leaderboard_points, pass_ratio
from reports.common import (
    common_runs,
    fmt,
    noun,
    plural,
    scenario_order,
    table,
)
from reports.sections.timing import (
    BUSY_LOAD,
    UNSTABLE_SPREAD,
    busy,
    protocol_conditions,
    spread_unstable,
)

GAP_FLOOR = 1e-9
"""Relative gaps below this are drawn on the headline figure's floor (and printed as 0)."""
GAP_HEADER = "gap to ref. closed loop"
"""The leaderboard's column of the agreement with the reference's closed loop."""
AGREEMENT = 1e-6
"""A relative path-RMS gap below this counts as matching the reference's closed loop in the
answer sentence (:func:`solver_answer`) and the leaderboard's note; on the paper's ~11 mm
path RMS it is ~1e-8 m."""


def conformance(root: Path) -> dict[str, str]:
    """Per solver label, the verdict of ``python -m benchmarks conformance`` stored in
    ``root`` with the contract it was judged by: ``conforms (real-time)``, ``no
    (converged)``, or ``no (barrier, declared)`` when the solver's registry entry declares
    that it does not (without a stored contract, the verdict alone); empty when the study
    holds no conformance results."""
    path = root / CONFORMANCE_VERDICTS_CSV
    if not path.is_file():
        return {}
    verdicts = pd.read_csv(path)
    out = {}
    for r in verdicts.itertuples():
        declared = isinstance(r.declared, str) and bool(r.declared.strip())
        contract = getattr(r, "contract", None)
        within = [str(contract)] if isinstance(contract, str) and contract.strip() else []
        if not bool(r.conforms) and declared:
            within.append("declared")
        verdict = "conforms" if bool(r.conforms) else "no"
        out[str(r.solver)] = f"{verdict} ({', '.join(within)})" if within else verdict
    return out


def conforms(verdict: str | None) -> bool:
    """Whether a verdict of :func:`conformance` is a pass."""
    return verdict is not None and verdict.startswith("conforms")


def _gap_text(gap: float, ref: bool) -> str:
    if ref:
        return "reference"
    if math.isinf(gap):
        return "never converged"
    return f"< {GAP_FLOOR:.0e}" if gap < GAP_FLOOR else fmt(gap, "{:.1e}")


def _yardstick_text(peer: tuple[str, float] | None, points: list[dict[str, Any]]) -> str:
    """Which peer the "x fastest peer" column divides by, worded as the data has it: the
    fastest peer that succeeded in every run, or, when none did, the fastest of all."""
    if peer is None:
        return "the fastest peer (no peer in these runs)"
    rate = next((p["success"] for p in points if p["label"] == peer[0]), math.nan)
    which = ("the fastest peer that succeeded in all these runs" if rate >= 1.0
             else "the fastest peer (no peer succeeded in all these runs)")  # fmt: skip
    return f"{which} ({peer[0]}, {peer[1]:.3f} ms)"


def _timed_by_text(points: list[dict[str, Any]]) -> str:
    """Where the leaderboard's step times come from, and what its median, p99 and max are
    (the timing protocol's per-solver figures, which every section of the report shows,
    where it timed a solver's runs)."""
    timed = [p["label"] for p in points if p["protocol"]]
    protocol = (
        "step times from the timing protocol (one pinned CPU, solvers interleaved pass by "
        "pass, CPU time: how, under Rankings and speed), each solver's figure over these "
        "runs, combined from the protocol's passes as in every section of this report (the "
        "protocol's table combines all of a solver's timed runs): median: the median over "
        "its passes of each pass's median over these runs; p99: the worst run's p99, each "
        "run's the median over the passes (the per-run tables' p99); max: the worst step of "
        "all passes"
    )
    study = (
        "step times as measured inside the study's own runs (side by side with other runs "
        "and compiles: rough; `python -m benchmarks timing` takes them under the protocol): "
        "median: of the per-run median step times; p99 and max: the worst run's"
    )
    if len(timed) == len(points):
        return protocol + "; "
    if not timed:
        return study + "; "
    rest = ", ".join(p["label"] for p in points if not p["protocol"])
    return f"{protocol}; for {rest}, which the protocol did not time, {study}; "


def leaderboard(t: pd.DataFrame, root: Path) -> dict[str, Any] | None:
    """The leaderboard table: one row per solver on the runs every solver makes (the
    timing protocol's figures where it timed them, :func:`leaderboard_points`)."""
    points = leaderboard_points(t)
    if not points:
        return None
    verdicts = conformance(root)
    header = ["solver", "role", GAP_HEADER, "success", "median (ms)",
              "worst run's p99 (ms)", "max (ms)",
              "x fastest peer", "core (ms)", "core x fastest peer", "path RMS (mm)",
              "speed RMS (m/s)", "failed solves"]  # fmt: skip
    if verdicts:
        header.insert(2, "conformance")
    rows = [_leaderboard_row(p, verdicts) for p in points]
    peer = fastest_peer(t)
    note = _leaderboard_note(t, peer, points, bool(verdicts))
    return table(_leaderboard_title(t), header, rows, "leaderboard", note)


def _leaderboard_row(p: dict[str, Any], verdicts: dict[str, str]) -> list[str]:
    """The leaderboard's row of point ``p`` (with its conformance verdict if any)."""
    row = [p["label"], p["role"], _gap_text(p["gap"], p["role"] == "reference"),
           f"{p['success']:.2f}",
           fmt(p["median_ms"], "{:.3f}") + (" (unstable)" if unstable(p) else ""),
           fmt(p["p99_ms"], "{:.3f}"),
           fmt(p["max_ms"], "{:.2f}"), fmt(p["vs_peer"], "{:.2f}"),
           fmt(p["core_ms"], "{:.3f}"), fmt(p["core_vs_peer"], "{:.2f}"),
           fmt(p["path_rms_mm"], "{:.2f}"), fmt(p["speed_rms"], "{:.3f}"),
           str(p["failures"])]  # fmt: skip
    if verdicts:
        row.insert(2, verdicts.get(p["label"], "-"))
    return row


def _leaderboard_title(t: pd.DataFrame) -> str:
    """The leaderboard's title: its cases, scenarios and weights, and the scenarios it
    leaves to the per-scenario tables."""
    plain = common_runs(t)
    cases = plain.groupby(CASE_KEYS).ngroups
    scenarios = ", ".join(scenario_order(plain.scenario))
    policies = [p for p in PLAIN_POLICIES if p in set(plain.policy)]
    title = (
        f"Every solver on the same {plural(cases, 'closed-loop case')} "
        f"({noun(plain.scenario.nunique(), 'scenario')} {scenarios}; "
        f"{', '.join(policies)} {noun(len(policies), 'weight')}), fastest first"
    )
    unranked = [s for s in scenario_order(t.scenario) if s not in set(plain.scenario)]
    if unranked:
        named = ", ".join(unranked) if len(unranked) <= 3 else f"{len(unranked)} more scenarios"
        title += (f"; the runs of {named} are in the per-scenario tables, not "
                  "ranked here (the leaderboard ranks the paper's scenarios when the study "
                  "ran them)")  # fmt: skip
    return title


def _leaderboard_note(t: pd.DataFrame, peer: tuple[str, float] | None,
                      points: list[dict[str, Any]], verdicts: bool) -> str:  # fmt: skip
    """The leaderboard's note: what each column means and how its times were taken."""
    protocol = any(p["protocol"] for p in points)
    return (
        f"{GAP_HEADER}: agreement with the reference's closed loop, the median over the "
        "cases of the relative path-RMS gap to the reference solver's run of the same case "
        "(how close a solver's closed loop is to the reference's, not how close it follows "
        "the path: that is the path RMS column; the solvers at the floor are tied: their closed "
        f"loops are the reference's to that precision; below {AGREEMENT:.0e} a solver's "
        "closed loops count as matching the reference's, the opening answer's criterion; "
        + (
            "the certified set's cost gaps under Solver checks tell their open-loop accuracy "
            "apart); "
            if verdicts
            else "the conformance study's cost gaps on a certified "
            "open-loop set tell their open-loop accuracy apart: `make bench-full` runs it); "
        )
        + (
            "conformance: the verdict on the certified open-loop set and two closed loops, "
            "with the contract the solver declares and was judged by, in brackets (Solver "
            "checks below): converged, its cost gap to the certified optimum; barrier, the "
            "same up to the log barrier's bias; real-time, only finite inputs within their "
            "bounds and its closed loops, so that a real-time solver conforms far from the "
            "optimum; declared: its registry entry says it does not, with the measured "
            "reason; -: not checked (`make bench-full` checks each registered name at its default "
            "options and the QP-backend variants of the speed runs, configs/speed.toml); "
            if verdicts
            else ""
        )
        + "success: converged, then moving along the path (at least a tenth of the "
        "desired speed), no bound violated, never diverged (no timing in it: the code and "
        "the inputs decide it; a run whose closed loop recovered from failed solves can "
        "be a success, their count is the last column); "
        + _timed_by_text(points)
        + "x fastest peer: the step time over that of "
        + _yardstick_text(peer, points)
        + (
            " (where the timing protocol timed the runs, the median of its per-pass ratios, "
            "each pass's solvers timed side by side, so not always the ratio of the medians "
            "shown)"
            if protocol
            else ""
        )
        + "; core: the solver's own clock for the solve where it reports one (its C code's "
        "timer, or CasADi's around the plugin), the rest of the step being the call from "
        "Python (-: not reported; x fastest peer: against that peer's core). The solvers' "
        "own clocks are wall clocks"
        + (
            "; where the protocol timed the runs the median is CPU time, so on a busy "
            "machine, where a process also waits for the CPU, a core can read above the "
            "median (the timing section gives both clocks of every solver)"
            if protocol
            else ""
        )
        + "; path RMS after convergence and speed RMS over the second half, medians "
        f"over the leaderboard's {plural(common_runs(t).groupby(CASE_KEYS).ngroups, 'case')} "
        "(every weighting of its title: the answer on weightings gives one weighting's); "
        "failed solves: summed"
    )


def _times(mine: float, theirs: float) -> str:
    """``2.1x faster than`` / ``1.3x slower than`` / ``about as fast as`` (within 5 %)."""
    if not (math.isfinite(mine) and math.isfinite(theirs)) or mine <= 0 or theirs <= 0:
        return ""
    ratio = theirs / mine
    if abs(ratio - 1.0) < 0.05:
        return "about as fast as"
    return f"{ratio:.1f}x faster than" if ratio > 1 else f"{1 / ratio:.1f}x slower than"


def _kin(p: dict[str, Any], points: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The fastest peer of ``p``'s own kind (real-time or converged) that succeeded in
    every run, or None (also when ``p`` is a peer or the reference)."""
    if p["role"] in ("peer", "reference"):
        return None
    kin = [q for q in points if q["role"] in ("peer", "reference") and q["label"] != p["label"]
           and q["realtime"] == p["realtime"] and q["success"] >= 1.0
           and math.isfinite(q["median_ms"])]  # fmt: skip
    return min(kin, key=lambda q: q["median_ms"]) if kin else None


def _compared(p: dict[str, Any], points: list[dict[str, Any]], peer: str | None
              ) -> list[tuple[dict[str, Any], str]]:  # fmt: skip
    """The peers the answer compares the pick ``p`` with, each with how it names them:
    the fastest peer, and the fastest peer of ``p``'s own kind where that is another."""
    by_label = {q["label"]: q for q in points}
    named = (
        [(by_label[peer], _as_peer(by_label[peer], "the fastest peer"))]
        if peer in by_label and peer != p["label"] else []
    )  # fmt: skip
    kin = _kin(p, points)
    if kin is not None and kin["label"] != peer:
        kind = "real-time" if p["realtime"] else "converged"
        named.append((kin, _as_peer(kin, f"the fastest {kind} peer")))
    return named


def _speed(p: dict[str, Any], named: list[tuple[dict[str, Any], str]]) -> str:
    """The pick's step time from Python and in its own core, against the ``named`` peers
    (:func:`_compared`, each with its own two figures)."""
    core = p["core_ms"]
    own = f", {core:.3f} ms in the solver's own core" if math.isfinite(core) else ""
    parts = []
    for q, what in named:
        theirs = f"{q['median_ms']:.3f} ms"
        core_ratio = _times(core, q["core_ms"])
        if core_ratio:
            theirs += (f"; core {q['core_ms']:.3f} ms, "
                       f"{core_ratio.removesuffix(' than').removesuffix(' as')}")  # fmt: skip
        parts.append(f"{_times(p['median_ms'], q['median_ms'])} {q['label']}, {what} ({theirs})")
    return f"A step takes {p['median_ms']:.3f} ms from Python{own}" + (
        ": " + "; ".join(parts) if parts else ""
    )


STUDY_TIMES = "the study's own timing, rough"
"""How the answer qualifies step times the timing protocol did not take."""


def _as_peer(q: dict[str, Any], what: str) -> str:
    """How the answer names peer ``q``: ``what`` (``the fastest peer``), but the reference
    as the reference, never as a competitor of its own yardstick."""
    return "the reference" if q["role"] == "reference" else what


def unstable(p: dict[str, Any]) -> bool:
    """Whether the protocol's passes of ``p``'s figure range over more than
    :data:`UNSTABLE_SPREAD` of its median (False where the protocol did not time it)."""
    return bool(p["protocol"] and spread_unstable(p["median_ms"], p["lo_ms"], p["hi_ms"]))


def _caveats(timed: list[dict[str, Any]], root: Path) -> str:
    """The caveats on the step times of ``timed`` (the pick first, then the peers it is
    compared with): the pick's timed inside the study (rough), the solvers whose
    protocol passes spread (each named), the protocol run on a busy machine; "" without."""
    notes = []
    if timed and not timed[0]["protocol"]:
        notes.append(f"{STUDY_TIMES}: `python -m benchmarks timing` times it under the "
                     "protocol")  # fmt: skip
    protocol = []
    spread = [p["label"] for p in timed if unstable(p)]
    if spread:
        whose = (f"{spread[0]}'s timing is" if len(spread) == 1
                 else f"the timings of {_and(spread)} are")  # fmt: skip
        protocol.append(f"{whose} marked unstable: the protocol's passes ranged over more "
                        f"than {UNSTABLE_SPREAD:.0%} of the median")  # fmt: skip
    conditions = protocol_conditions(root)
    if any(p["protocol"] for p in timed) and conditions is not None and busy(conditions):
        protocol.append(f"the machine was busy while the protocol timed (load average above "
                        f"{BUSY_LOAD:g}): its step times may read longer than on a quiet "
                        "machine, its per-pass ratios less so")  # fmt: skip
    if protocol:
        notes.append("; ".join(protocol) + "; see the timing section")
    return f" ({'; '.join(notes)})" if notes else ""


def _rms_beside(p: dict[str, Any], points: list[dict[str, Any]]) -> str:
    """`` (path RMS a mm, the reference's b mm)``: how closely ``p`` follows the path
    beside the reference, which the gap does not tell; "" without a reference point."""
    ref = next((q for q in points if q["role"] == "reference"), None)
    if ref is None or not (math.isfinite(p["path_rms_mm"]) and math.isfinite(ref["path_rms_mm"])):
        return ""
    return f" (path RMS {p['path_rms_mm']:.2f} mm, the reference's {ref['path_rms_mm']:.2f} mm)"


def _and(names: list[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} and {names[-1]}"


TIE = AGREEMENT_OF_PASSES
"""Two candidates whose step times are within this share of each other are within the
timing protocol's own resolution (its passes count as agreeing within it): the answer
names them as tied. Under the protocol the share is the median of their per-pass ratios
(each pass times the two side by side, so a pass that the machine's load slowed slows
both), else the ratio of their medians."""


def _within_tie(ratio: float) -> bool:
    """Whether a step-time ratio of two candidates is within :data:`TIE` of one."""
    return abs(ratio - 1.0) <= TIE


def _tied(p: dict[str, Any], q: dict[str, Any]) -> bool:
    """Whether ``q``'s step time is within :data:`TIE` of ``p``'s under the timing
    protocol (the median of their per-pass ratios; False unless it timed both)."""
    if not (p["protocol"] and q["protocol"]):
        return False
    ratio = pass_ratio(q["passes"], p["passes"])
    if not math.isfinite(ratio):
        ratio = q["median_ms"] / p["median_ms"]
    return _within_tie(ratio)


def close_text(pick: dict[str, Any], pool: list[dict[str, Any]]) -> str:
    """The candidates of ``pool`` whose step times are within :data:`TIE` of ``pick``'s:
    under the protocol named as tied with it (:func:`_tied`); without it, the pick named as
    the faster by the study's own timings, which are rough; "" when none is that close."""
    if pick["protocol"]:
        tied = [q for q in pool if q is not pick and _tied(pick, q)]
        if not tied:
            return ""
        others = ", ".join(f"{_named(q)} ({q['median_ms']:.3f} ms)" for q in tied)
        return (f"; tied with {others}, within {TIE:.0%}, the timing protocol's own "
                "resolution")  # fmt: skip
    close = [q for q in pool if q is not pick and not q["protocol"]
             and _within_tie(q["median_ms"] / pick["median_ms"])]  # fmt: skip
    if not close:
        return ""
    others = ", ".join(f"{_named(q)} ({q['median_ms']:.3f} ms)" for q in close)
    return (
        f"; the faster, at {pick['median_ms']:.3f} ms a step, than {others} by "
        f"{STUDY_TIMES} (`python -m benchmarks timing` tells so close a pair apart)"
    )


def _named(p: dict[str, Any]) -> str:
    """A solver's label, with ``(a plugin)`` for one loaded as a plugin."""
    return f"{p['label']} (a plugin)" if p["role"] == "plugin" else str(p["label"])


def _pick_sentence(pick: dict[str, Any], pool: list[dict[str, Any]], checked: bool) -> str:
    """Why ``pick`` is the answer; where candidates of ``pool`` (those it was picked among)
    are within the protocol's resolution of its step time (:func:`_tied`), they are named
    as tied with it."""
    why = (f"its closed loops match the reference's (relative path-RMS gap below "
           f"{AGREEMENT:.0e})" if pick["gap"] < AGREEMENT else
           f"its closed loops differ from the reference's (relative path-RMS gap "
           f"{_gap_text(pick['gap'], False)}) because at the first state it found a "
           "lower minimum than the reference (which stopped at a worse local minimum: "
           "see the first state below)")  # fmt: skip
    passed = " and it passed the conformance check" if checked else ""
    tied = [q for q in pool if q is not pick and _tied(pick, q)]
    if not tied:
        return f"{_named(pick)}: {why}, with every run a success{passed}{close_text(pick, pool)}"
    times = ", ".join(f"{_named(q)} {q['median_ms']:.3f} ms" for q in [pick, *tied])
    return (f"A tie: {times} a step, within {TIE:.0%} of each other, the timing "
            "protocol's own resolution (the agreement it asks of its passes), so none is "
            "picked over the others by speed; each matches the reference's closed loops "
            f"with every run a success{passed}; the first, {_named(pick)}: {why}")  # fmt: skip


def solver_answer(t: pd.DataFrame, root: Path, below_reference: frozenset[str] = frozenset()
                  ) -> str:  # fmt: skip
    """The answer to "which solver?", from the leaderboard's runs: one pick, the fastest
    whose closed loops match the reference's (agreement below :data:`AGREEMENT`) with every
    run a success and that passed the conformance check (without conformance results: the
    fastest that matches), with its step time from Python and in its own core against the
    fastest peer's and the fastest peer's of its kind; then the fastest that matches if it
    is another (with why it was not picked), and the fastest of all with its agreement if it
    does not match; "" without leaderboard runs. A solver in ``below_reference``
    (:func:`reports.first_state.below_reference`: at a first state it found a lower minimum
    than the reference's) counts as matching, and the answer says why its loops differ."""
    points = [p for p in leaderboard_points(t) if math.isfinite(p["median_ms"])]
    if not points:
        return ""
    peer = fastest_peer(t)
    verdicts = conformance(root)

    def step(p: dict[str, Any]) -> str:
        ratio = ""
        if peer and p["label"] != peer[0] and math.isfinite(p["vs_peer"]) and p["vs_peer"] > 0:
            faster = p["vs_peer"] < 1.0
            times = 1.0 / p["vs_peer"] if faster else p["vs_peer"]
            yard = next((q for q in points if q["label"] == peer[0]), None)
            who = _as_peer(yard, "the fastest peer") if yard else "the fastest peer"
            ratio = f", {times:.1f}x {'faster' if faster else 'slower'} than {peer[0]}, {who}"
        return f"{p['label']}, {p['median_ms']:.3f} ms a step{ratio}"

    exact = [p for p in points if p["role"] != "reference" and p["success"] >= 1.0
             and (p["gap"] < AGREEMENT or p["label"] in below_reference)]  # fmt: skip
    checked = [p for p in exact if conforms(verdicts.get(p["label"]))]
    pick = checked[0] if checked else (exact[0] if exact else None)
    sentences = []
    if pick is not None:
        sentences.append(_pick_sentence(pick, checked or exact, bool(checked)))
        named = _compared(pick, points, peer[0] if peer else None)
        sentences.append(_speed(pick, named)
                         + _caveats([pick, *(q for q, _ in named)], root))  # fmt: skip
        if exact[0] is not pick:
            verdict = verdicts.get(exact[0]["label"])
            why = ("it was not conformance-checked (`make bench-full` checks the registered "
                   "solvers at their default options and the speed runs' variants)"
                   if verdict is None
                   else f"it did not pass the conformance check ({verdict})")  # fmt: skip
            speed = ("As fast (within the protocol's resolution)" if _tied(pick, exact[0])
                     else "Faster")  # fmt: skip
            sentences.append(f"{speed}, its closed loops matching too: {step(exact[0])}; {why}")
    if not exact or points[0] is not exact[0]:
        p = points[0]
        sentences.append(f"The fastest of all, {p['label']} ({p['median_ms']:.3f} ms), "
                         + ("is the reference" if p["role"] == "reference" else
                            "has no path-RMS gap to compare (the reference's runs never "
                            "converged)" if math.isnan(p["gap"]) else
                            f"has a relative path-RMS gap of {_gap_text(p['gap'], False)} to "
                            f"the reference's closed loop{_rms_beside(p, points)}"))  # fmt: skip
    return " ".join(f"{x}." for x in sentences)
