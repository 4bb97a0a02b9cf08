"""The report's first screen: what was compared, the leaderboard and the data of the
headline figure, and the description of the study generated from the runs themselves.

Every number is computed here from the stored runs; the templates only render.
"""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.harness.outcome import NO_SCORES
from benchmarks.harness.scores import input_labels
from benchmarks.policies.kinds import PLAIN_POLICIES, POLICIES
from benchmarks.studies.files import CONFORMANCE_VERDICTS_CSV
from formulations.scenario import Scenario
from formulations.vehicle import Vehicle, VehicleParams
from reports.analysis import CASE_KEYS, fastest_peer, leaderboard_points, yardstick
from reports.common import (
    PAPER_SCENARIOS,
    common_runs,
    fmt,
    noun,
    plural,
    reference_label,
    role,
    run_success,
    scenario_order,
    table,
)
from reports.sections.timing import protocol_ratios

POLICY_ORDER = {kind: i for i, kind in enumerate(POLICIES)}
"""The order in which the study's weightings are listed (the policy registry's)."""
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


def timed_points(t: pd.DataFrame, root: Path) -> list[dict[str, Any]]:
    """:func:`leaderboard_points` with the timing protocol's per-pass ratios where
    ``root`` holds them."""
    return leaderboard_points(t, protocol_ratios(root, yardstick(t)))


def _timed_by_text(t: pd.DataFrame) -> str:
    """Where the leaderboard's step times come from."""
    plain = common_runs(t)
    if "timed_by" in plain and bool((plain.timed_by == "protocol").all()):
        return ("step times from the timing protocol (one pinned CPU, solvers interleaved "
                "pass by pass: how, under Rankings and speed), ")  # fmt: skip
    return ("step times as measured inside the study's own runs (side by side with other "
            "runs and compiles: rough; `python -m benchmarks timing` takes them under the "
            "protocol), ")  # fmt: skip


def leaderboard(t: pd.DataFrame, root: Path, protocol: bool = True) -> dict[str, Any] | None:
    """The leaderboard table: one row per solver on the runs every solver makes
    (``protocol``: with the timing protocol's ratios where ``root`` holds them; else the
    ratios of the runs' own medians)."""
    points = timed_points(t, root) if protocol else leaderboard_points(t)
    if not points:
        return None
    verdicts = conformance(root)
    header = ["solver", "role", GAP_HEADER, "success", "median (ms)", "p99 (ms)", "max (ms)",
              "x fastest peer", "core (ms)", "core x fastest peer", "path RMS (mm)",
              "speed RMS (m/s)", "failed solves"]  # fmt: skip
    if verdicts:
        header.insert(2, "conformance")
    rows = []
    for p in points:
        row = [p["label"], p["role"], _gap_text(p["gap"], p["role"] == "reference"),
               f"{p['success']:.2f}", fmt(p["median_ms"], "{:.3f}"), fmt(p["p99_ms"], "{:.3f}"),
               fmt(p["max_ms"], "{:.2f}"), fmt(p["vs_peer"], "{:.2f}"),
               fmt(p["core_ms"], "{:.3f}"), fmt(p["core_vs_peer"], "{:.2f}"),
               fmt(p["path_rms_mm"], "{:.2f}"), fmt(p["speed_rms"], "{:.3f}"),
               str(p["failures"])]  # fmt: skip
        if verdicts:
            row.insert(2, verdicts.get(p["label"], "-"))
        rows.append(row)
    plain = common_runs(t)
    cases = plain.groupby(CASE_KEYS).ngroups
    scenarios = ", ".join(scenario_order(plain.scenario))
    peer = fastest_peer(t)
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
    note = (
        f"{GAP_HEADER}: agreement with the reference's closed loop, the median over the "
        "cases of the relative path-RMS gap to the reference solver's run of the same case "
        "(how close a solver's closed loop is to the reference's, not how close it follows "
        "the path: that is the path RMS column; the solvers at the floor are tied: their closed "
        f"loops are the reference's to that precision; below {AGREEMENT:.0e} a solver's "
        "closed loops count as matching the reference's, the opening answer's criterion; "
        "the certified set's cost gaps under Solver checks tell their open-loop accuracy "
        "apart); "
        + (
            "conformance: the verdict on the certified open-loop set and two closed loops, "
            "with the contract the solver declares and was judged by, in brackets (Solver "
            "checks below): converged, its cost gap to the certified optimum; barrier, the "
            "same up to the log barrier's bias; real-time, only finite inputs within their "
            "bounds and its closed loops, so that a real-time solver conforms far from the "
            "optimum; declared: its registry entry says it does not, with the measured "
            "reason; -: not checked (make bench checks each registered name at its default "
            "options and the QP-backend variants of the speed runs, configs/speed.toml); "
            if verdicts
            else ""
        )
        + "success: converged, then moving along the path (at least a tenth of the "
        "desired speed), no bound violated, never diverged (no timing in it: the code and "
        "the inputs decide it); "
        + _timed_by_text(t)
        + "median: of the per-run median step times; p99 and max: "
        "the worst run's; x fastest peer: the step time over that of "
        + _yardstick_text(peer, points)
        + " (where the timing protocol timed the runs, the median of its per-pass ratios, "
        "each pass's solvers timed side by side, so not always the ratio of the medians "
        "shown)"
        + "; core: the solver's own clock for the solve where it reports one (its C code's "
        "timer, or CasADi's around the plugin), the rest of the step being the call from "
        "Python (-: not reported; x fastest peer: against that peer's core)"
        + "; path RMS after convergence and speed RMS over the second half, medians "
        "over the runs; failed solves: summed"
    )
    return table(title, header, rows, "leaderboard", note)


def _times(mine: float, theirs: float) -> str:
    """``2.1x faster`` / ``1.3x slower`` / ``as fast`` (within 5 %)."""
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


def _speed(p: dict[str, Any], points: list[dict[str, Any]], peer: str | None) -> str:
    """The pick's step time from Python and in its own core, against the fastest peer and
    the fastest peer of its own kind (each with its own two figures)."""
    core = p["core_ms"]
    own = f", {core:.3f} ms in the solver's own core" if math.isfinite(core) else ""
    by_label = {q["label"]: q for q in points}
    named = (
        [(by_label[peer], "the fastest peer")] if peer in by_label and peer != p["label"] else []
    )
    kin = _kin(p, points)
    if kin is not None and kin["label"] != peer:
        kind = "real-time" if p["realtime"] else "converged"
        named.append((kin, f"the fastest {kind} peer"))
    parts = []
    for q, what in named:
        theirs = f"{q['median_ms']:.3f} ms"
        core_ratio = _times(core, q["core_ms"])
        if core_ratio:
            theirs += f"; core {q['core_ms']:.3f} ms, {core_ratio.removesuffix(' than')}"
        parts.append(f"{_times(p['median_ms'], q['median_ms'])} {q['label']}, {what} ({theirs})")
    return f"A step takes {p['median_ms']:.3f} ms from Python{own}" + (
        ": " + "; ".join(parts) if parts else ""
    )


def solver_answer(t: pd.DataFrame, root: Path) -> str:
    """The answer to "which solver?", from the leaderboard's runs: one pick, the fastest
    whose closed loops match the reference's (agreement below :data:`AGREEMENT`) with every
    run a success and that passed the conformance check (without conformance results: the
    fastest that matches), with its step time from Python and in its own core against the
    fastest peer's and the fastest peer's of its kind; then the fastest that matches if it
    is another (with why it was not picked), and the fastest of all with its agreement if it
    does not match; "" without leaderboard runs."""
    points = [p for p in timed_points(t, root) if math.isfinite(p["median_ms"])]
    if not points:
        return ""
    peer = fastest_peer(t)
    verdicts = conformance(root)

    def step(p: dict[str, Any]) -> str:
        ratio = ""
        if peer and p["label"] != peer[0] and math.isfinite(p["vs_peer"]) and p["vs_peer"] > 0:
            faster = p["vs_peer"] < 1.0
            times = 1.0 / p["vs_peer"] if faster else p["vs_peer"]
            ratio = (f", {times:.1f}x {'faster' if faster else 'slower'} than {peer[0]}, the "
                     "fastest peer")  # fmt: skip
        return f"{p['label']}, {p['median_ms']:.3f} ms a step{ratio}"

    exact = [p for p in points if p["role"] != "reference" and p["gap"] < AGREEMENT
             and p["success"] >= 1.0]  # fmt: skip
    checked = [p for p in exact if conforms(verdicts.get(p["label"]))]
    pick = checked[0] if checked else (exact[0] if exact else None)
    sentences = []
    if pick is not None:
        sentences.append(f"{pick['label']}: its closed loops match the reference's (relative "
                         f"path-RMS gap below {AGREEMENT:.0e}) with every run a success"
                         + (" and it passed the conformance check" if checked else ""))  # fmt: skip
        sentences.append(_speed(pick, points, peer[0] if peer else None))
        if exact[0] is not pick:
            verdict = verdicts.get(exact[0]["label"])
            why = ("it was not conformance-checked (make bench checks the registered "
                   "solvers at their default options and the speed runs' variants)"
                   if verdict is None
                   else f"it did not pass the conformance check ({verdict})")  # fmt: skip
            sentences.append(f"Faster, its closed loops matching too: {step(exact[0])}; {why}")
    if not exact or points[0] is not exact[0]:
        p = points[0]
        sentences.append(f"The fastest of all, {p['label']} ({p['median_ms']:.3f} ms), "
                         + ("is the reference" if p["role"] == "reference" else
                            "has no path-RMS gap to compare (the reference's runs never "
                            "converged)" if math.isnan(p["gap"]) else
                            f"has a relative path-RMS gap of {_gap_text(p['gap'], False)} to "
                            "the reference's closed loop"))  # fmt: skip
    return " ".join(f"{x}." for x in sentences)


def weighting_list(t: pd.DataFrame) -> list[str]:
    """The study's weightings: fixed, logistic, then the weight policies, by value."""
    order = t.assign(kind=t.policy.map(POLICY_ORDER).fillna(len(POLICY_ORDER)))
    ordered = order.sort_values(["kind", "alpha", "beta", "weighting"], kind="stable")
    return list(dict.fromkeys(ordered.weighting))


def _durations(t: pd.DataFrame, scenarios: dict[str, Scenario]) -> str:
    """``20 s (200 steps of 0.1 s)`` for the runs' lengths (all of them if they differ)."""
    parts = []
    for name in scenario_order(t.scenario):
        sc = scenarios.get(name)
        steps = sorted({int(s) for s in t[t.scenario == name].steps.dropna()})
        if sc is None or not steps:
            continue
        parts += [f"{n * sc.dt:g} s ({n} steps of {sc.dt:g} s)" for n in steps]
    unique = list(dict.fromkeys(parts))
    return " or ".join(unique) if unique else "-"


def _horizons(t: pd.DataFrame, scenarios: dict[str, Scenario]) -> str:
    values = sorted({scenarios[s].horizon for s in t.scenario.unique() if s in scenarios})
    return ", ".join(str(v) for v in values) or "-"


def _standing(t: pd.DataFrame) -> int:
    """How many of the nominal runs ``t`` are deadline runs whose deadline never acted."""
    return int(t.deadline_ms.notna().sum()) if "deadline_ms" in t else 0


def _deadline_text(t: pd.DataFrame) -> str:
    """:func:`_standing` in words ("" for none)."""
    n = _standing(t)
    return f"{n} of them from the deadline study, whose deadline never acted" if n else ""


def _deadline_runs_text(t: pd.DataFrame, deadline_runs: int, acted: int) -> str:
    """Where the ``deadline_runs`` runs in deadline mode went: the real-time section has
    them all; some stand among the nominal runs ``t``, some repeat a case that ran free
    too, and ``acted`` are there only, their deadline having acted."""
    standing = _standing(t)
    repeats = deadline_runs - standing - acted
    parts = [f"those {standing}"] if standing else []
    if repeats > 0:
        parts.append(f"{repeats} that repeat cases run without a deadline too")
    if acted:
        parts.append(f"{acted} whose deadline acted")
    return "all in the real-time section" + (f": {', '.join(parts)}" if parts else "")


def what_was_compared(t: pd.DataFrame, mc: pd.DataFrame, scenarios: dict[str, Scenario],
                      deadline_runs: int = 0, acted: int = 0) -> str:  # fmt: skip
    """One paragraph: the solvers (peers, reference), scenarios, weightings, run length and
    horizon, and the number of runs (``deadline_runs`` nominal runs in deadline mode, some
    of which may stand in ``t`` for cases without a free run; ``acted`` of those could
    not, their deadline having acted), all read from the stored runs (``scenarios`` as the
    store kept them)."""
    solvers = sorted(t.solver_label.unique())
    by_role = {lbl: role(g) for lbl, g in t.groupby("solver_label")}
    peers = [s for s in solvers if by_role[s] in ("peer", "reference")]
    ref = reference_label(t)
    names = scenario_order(t.scenario)
    paper = [s for s in names if s in PAPER_SCENARIOS]
    others = [s for s in names if s not in PAPER_SCENARIOS]
    weightings = weighting_list(t)
    registered = t.solver.nunique() if "solver" in t else len(solvers)
    variants = (f"{registered} registered and their QP-backend variants; "
                if registered < len(solvers) else "")  # fmt: skip
    text = (f"{plural(len(solvers), 'solver')} ({variants}{plural(len(peers), 'peer')}"
            + (f", the reference {ref} among them" if ref else "") + ") in closed loop "
            "against a simulated "
            f"plant: {plural(len(t), 'nominal run')}"
            + (f" ({_deadline_text(t)})" if _deadline_text(t) else "")
            + (f", {plural(deadline_runs, 'run')} in deadline mode"
               f" ({_deadline_runs_text(t, deadline_runs, acted)})" if deadline_runs else "")
            + (f" and {plural(len(mc), 'Monte-Carlo run')}" if len(mc) else "") + ". "
            + (f"The paper's {noun(len(paper), 'scenario')} {', '.join(paper)}"
               if paper else "Scenarios ")
            + (f" and {len(others)} beyond the paper ({', '.join(others)})" if others and paper
               else (", ".join(others) if others else ""))
            + f"; weightings {', '.join(weightings)}; runs of {_durations(t, scenarios)}, "
            f"horizon N = {_horizons(t, scenarios)}.")  # fmt: skip
    return text


def _bounds_text(sc: Scenario) -> str:
    parts = []
    for _, label, lo, hi in input_labels(sc):  # "F_u (N)" -> "F_u in [lo, hi] N"
        name, unit = label[:-1].split(" (", 1)
        parts.append(f"{name} in [{lo:g}, {hi:g}]" + ("" if unit == "1" else f" {unit}"))
    return ", ".join(parts)


def _penalty_text(sc: Scenario) -> str:
    return ("|w|^2_R as printed" if sc.input_penalty == "absolute"
            else "the deviation from the feed-forward input")  # fmt: skip


def _changed(vehicle: Vehicle) -> str:
    """The coefficients that differ from the Falcon's, ``m 139.2, I_z 15.72``; "" if none
    (a matrix vehicle: ``matrix model, inputs ...``)."""
    if not isinstance(vehicle, VehicleParams):
        return f"matrix model, inputs {', '.join(vehicle.inputs)}"
    falcon = VehicleParams()
    return ", ".join(f"{f.name} {getattr(vehicle, f.name):g}" for f in fields(vehicle)
                     if getattr(vehicle, f.name) != getattr(falcon, f.name))  # fmt: skip


def _vehicle_text(sc: Scenario) -> str:
    """What the scenario changes of the vehicle (SI units, docs/problem.md), "" if nothing."""
    model, plant = _changed(sc.vehicle), _changed(sc.plant_vehicle)
    parts = []
    if model.startswith("matrix"):
        parts.append(f"a matrix vehicle ({model})")
    elif model:
        parts.append(f"vehicle coefficients {model} (the Falcon's otherwise)")
    if plant != model:
        parts.append(f"the simulated plant's {plant or 'the Falcon'} (the controller's model "
                     f"{'as above' if model else 'the Falcon'})")  # fmt: skip
    return f"; {'; '.join(parts)}" if parts else ""


def _plant_text(sc: Scenario) -> str:
    """What only the simulated plant has (current, measurement noise, thrust saturation,
    the controller's current estimate), "" if nothing."""
    p, parts = sc.plant, []
    if any(p.current):
        turn = f", turning at {p.current_turn_rate:g} rad/s" if p.current_turn_rate else ""
        parts.append(f"an ocean current of ({p.current[0]:g}, {p.current[1]:g}) m/s{turn} in "
                     "the plant only")  # fmt: skip
    if any(p.noise_std):
        parts.append("measurement noise (std " + ", ".join(f"{v:g}" for v in p.noise_std[:6])
                     + " on x, y, psi, u, v, r)")  # fmt: skip
    if p.thrust_limit is not None:
        parts.append(f"the plant's thrusters saturating at {p.thrust_limit:g} N")
    if sc.estimate_current:
        parts.append("the controller estimating the current from its measurements")
    return f"; {'; '.join(parts)}" if parts else ""


def problem_brief(t: pd.DataFrame, scenarios: dict[str, Scenario]) -> list[str]:
    """Paragraphs on the problem as the stored runs posed it: per scenario its path, start,
    duration, horizon, bounds and input penalty; then the objectives and the weightings."""
    lines = []
    for name in scenario_order(t.scenario):
        sc = scenarios.get(name)
        if sc is None:
            lines.append(f"Scenario {name}: its resolved scenario is not in the store.")
            continue
        x0 = ", ".join(f"{v:g}" for v in sc.initial_state[:3])
        duration = _durations(t[t.scenario == name], scenarios)
        lines.append(
            f"Scenario {name}: the {sc.path.describe()}, from (x, y, psi) = ({x0}), for "
            f"{duration}; horizon N = {sc.horizon} Euler stages of {sc.dt:g} s; inputs "
            f"{_bounds_text(sc)}; input penalty {_penalty_text(sc)}; desired surge "
            f"{sc.surge_ref:g} m/s{_vehicle_text(sc)}{_plant_text(sc)}."
        )
    weightings = weighting_list(t)
    lines.append(
        "The vehicle is the Saab SeaEye Falcon (3 DOF) where a scenario does not say "
        "otherwise. The controller minimises alpha J1 + "
        "(1 - alpha) J2: J1 penalises the distance to the zero-path-error manifold (path "
        "convergence), J2 the distance to a reference moving at the desired surge (speed "
        f"assignment); alpha per run: {', '.join(weightings)} (fixed alpha, or the paper's "
        "logistic weight of the path error with slope beta, or a weight policy). Scores come "
        "from the simulated plant (RK4), never from the controller's predictions."
    )
    return lines


RECOMMEND_SURGE_SHARE = 0.5
"""The answer to "which weighting?" recommends only weightings whose mean surge over the
second half is at least this share of u_r: below it the speed-assignment objective is
lost, whatever the path error (such runs can still be a success, which asks only that
the vehicle moves along the path)."""


def weighting_answer(t: pd.DataFrame, scenarios: dict[str, Scenario]) -> str:
    """The answer to "which weighting?" (which follows the path best), from the reference
    solver's runs, one clause per paper scenario (their costs differ, so do their
    answers): among the weightings whose runs are all a success (converged and moving
    along the path, docs/outputs.md) and that hold at least :data:`RECOMMEND_SURGE_SHARE`
    of u_r (when any does), the lowest path RMS with the mean surge it costs,
    and the trade-off in one line (the weighting whose surge is closest to u_r, with its
    path RMS); the weightings left out are named; "" without those runs."""
    ref = reference_label(t)
    runs = t[
        (t.solver_label == ref) & t.scenario.isin(PAPER_SCENARIOS) & (~t.status.isin(NO_SCORES))
    ]
    clauses = [c for name in PAPER_SCENARIOS if name in scenarios
               and (c := _weighting_clause(runs[runs.scenario == name], name,
                                           scenarios[name].surge_ref))]  # fmt: skip
    if ref is None or not clauses:
        return ""
    return f"From {ref}'s runs (the reference; medians per weighting): " + " ".join(clauses)


def _weighting_clause(runs: pd.DataFrame, name: str, u_r: float) -> str:
    """The answer on one scenario's runs (medians per weighting), or ""."""
    per = (
        runs.assign(ok=run_success(runs))
        .groupby("weighting")
        .agg(rms=("path_rms_mm", "median"), surge=("speed_mean", "median"), ok=("ok", "all"))
    )
    per = per.dropna(subset=["surge"])
    if per.empty:
        return ""
    if {"policy", "alpha", "beta"} <= set(runs.columns):  # the study's order of weightings
        order = {w: i for i, w in enumerate(weighting_list(runs))}
        per = per.sort_index(key=lambda idx: idx.map(order))
    good = per[per.ok & per.rms.notna()]
    left_out = [str(w) for w in per.index if w not in good.index]
    out = (f" Left out, their runs not all a success: {', '.join(left_out)}."
           if left_out else "")  # fmt: skip
    brisk = good[good.surge >= RECOMMEND_SURGE_SHARE * u_r]
    slow = [str(w) for w in good.index if w not in brisk.index]
    holding = ""
    if slow and not brisk.empty:
        holding = f" and hold at least {RECOMMEND_SURGE_SHARE:.0%} of u_r"
        out += (
            f" Also left out, slower than {RECOMMEND_SURGE_SHARE:.0%} of u_r (they "
            f"follow the path by barely moving along it): "
            + ", ".join(f"{w} ({good.surge[w]:.2f} m/s)" for w in slow)
            + "."
        )
        good = brisk
    if good.empty:
        return (f"On {name}, no weighting's runs are all a success (converged and moving "
                f"along the path), so none is recommended.{out}")  # fmt: skip
    best = str(good.rms.idxmin())
    closest = str((good.surge - u_r).abs().idxmin())
    among = (
        f"of the {plural(len(good), 'weighting')} whose runs are a success (converged, "
        f"moving along the path){holding}, "
        if len(per) > 1
        else ""
    )
    text = (f"On {name}, {among}{best} follows the path closest: "
            f"{good.rms[best]:.2f} mm path RMS at a mean surge of {good.surge[best]:.2f} m/s "
            f"({good.surge[best] / u_r:.0%} of u_r = {u_r:g} m/s)")  # fmt: skip
    if len(per) == 1:
        return text + f", the study's only weighting.{out}"
    if closest == best:
        return text + f", and none of them holds the surge closer to u_r: no trade-off.{out}"
    return (text + f"; the trade-off: {closest} holds the surge closest to u_r, "
            f"{good.surge[closest]:.2f} m/s, at {good.rms[closest]:.2f} mm.{out}")  # fmt: skip
