"""The report's tables of details: every score per run, the rankings, the weight
policies, the Pareto fronts, robustness, the physical limit, the limitations, the
environment and the stage timings (the speed tables: :mod:`reports.speed_tables`).
Statistics only; no rendering.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.exit_codes import meaning
from benchmarks.harness.outcome import NO_SCORES
from benchmarks.harness.score_catalogue import column
from benchmarks.harness.store import StoreError, load_environment
from benchmarks.policies.kinds import PLAIN_POLICIES, SOLVING_POLICIES
from benchmarks.studies.bench import STAGES_JSON
from benchmarks.studies.pareto import PARETO_CSV, PARETO_DIR
from benchmarks.studies.physical_limit import LIMITS_CSV
from reports.analysis import RANKED, median_step_ms, ranking_means, wilson_interval
from reports.common import (
    PAPER_SCENARIOS,
    fmt,
    paper_scenarios_text,
    scenario_order,
    side_by_side,
    study_median_ms,
    table,
)

SUMMARY_COLUMNS = [
    ("solver_label", "solver", "{}"), ("weighting", "weighting", "{}"), column("status"),
    ("success_text", "success", "{}"), column("convergence_time_s"),
    ("path_rms_mm", "path RMS (mm)", "{:.2f}"), ("path_max_mm", "path max (mm)", "{:.1f}"),
    column("speed_mean"), column("path_progress"), column("speed_rms"),
    column("constraint_margin"), column("violations"),
    ("effort_kN2s", "effort (kN^2 s)", "{:.3g}"), column("solve_median_ms"),
    column("solve_p95_ms"), column("solve_p99_ms"), column("solve_max_ms"),
    column("solve_first_ms"), ("timed_by", "timed by", "{}"), column("iterations_median"),
    column("failures"), ("stalls", "stalls", "{:.0f}"),
]  # fmt: skip
"""The per-scenario tables' columns: the catalogue's scores (benchmarks/harness/
score_catalogue.py) and the report's derived ones (mm, kN^2 s, the weighting)."""


def robustness_tables(mc: pd.DataFrame) -> list[dict[str, Any]]:
    """Success rate with its Wilson 95 % interval and the convergence-time distribution per
    scenario, solver and weighting, over the seeded initial conditions."""
    if mc.empty:
        return []
    rows = []
    keys = ["scenario", "solver_label", "weighting"]
    order = {name: i for i, name in enumerate(scenario_order(mc.scenario))}
    groups = sorted(mc.groupby(keys, sort=True), key=lambda item: order[str(item[0][0])])
    for (scenario, solver, weighting), g in groups:
        ok = g.success
        n, k = len(g), int(ok.sum())
        lo, hi = wilson_interval(k, n)
        conv = g.convergence_time_s.dropna()
        rt = g.realtime_ok.fillna(False).astype(bool) if "realtime_ok" in g else ok
        rows.append([scenario, solver, weighting, str(n), str(k), f"{k / n:.2f}",
                     f"[{lo:.2f}, {hi:.2f}]", fmt(conv.median() if len(conv) else None, "{:.1f}"),
                     fmt(conv.quantile(0.9) if len(conv) else None, "{:.1f}"),
                     str(int(n - len(conv))), str(int((~rt).sum())),
                     str(int(g.failures.fillna(0).sum())),
                     str(int(g.status.isin(["diverged", *NO_SCORES]).sum()))])  # fmt: skip
    offset = float(mc.initial_offset_m.max()) if "initial_offset_m" in mc else 0.0
    title = (
        f"Monte-Carlo robustness: {mc.seed.nunique()} seeded initial conditions per "
        f"scenario (within {offset:g} m of the start, any heading); success = converged "
        "and moving along the path, no bound violated, never diverged (the code and the inputs "
        "decide it; 'over budget' counts the runs with a solve longer than dt, a timing figure)"
    )
    header = ["scenario", "solver", "weighting", "runs", "successes", "rate", "95 % CI (Wilson)",
              "median conv. (s)", "p90 conv. (s)", "never conv.", "over budget",
              "failed solves", "diverged/error/stopped"]  # fmt: skip
    return [table(title, header, rows, "robustness")]


def limit_table(root: Path, t: pd.DataFrame) -> dict[str, Any] | None:
    """T_min per scenario (``python -m benchmarks limit``) and every successful run's
    convergence time as a multiple of it (a run that reaches the path and stands still on
    it converges fast and follows nothing)."""
    path = root / LIMITS_CSV
    if not path.is_file():
        return None
    limits: Any = pd.read_csv(path).set_index("scenario")
    scenarios = [s for s in scenario_order(t.scenario) if s in limits.index]
    rows = []
    for scenario in scenarios:
        T = float(limits.loc[scenario, "time_s"])
        sc: Any = t[t.scenario == scenario]
        if "success" in sc:
            sc = sc[sc.success.fillna(False).astype(bool)]
        ratios = (sc.convergence_time_s / T).dropna() if T > 0 else pd.Series(dtype=float)
        best = sc.loc[sc.convergence_time_s.idxmin()] if sc.convergence_time_s.notna().any() \
            else None  # fmt: skip
        rows.append([scenario, fmt(T, "{:.3f}"),
                     fmt(float(limits.loc[scenario, "verified_error_m"]), "{:.4f}"),
                     fmt(ratios.min() if len(ratios) else None, "{:.2f}"),
                     fmt(ratios.median() if len(ratios) else None, "{:.2f}"),
                     "-" if best is None
                     else f"{best.solver_label} / {best.weighting}"])  # fmt: skip
    title = (
        "The physical limit: least time to reach within the convergence radius of the path "
        "(5 cm on the Falcon, 5 % of the vehicle's length) under the thrust "
        "bounds (time-optimal OCP, IPOPT), and the controllers' convergence time as a "
        "multiple of it (the nominal runs that are a success)"
    )
    header = ["scenario", "T_min (s)", "re-simulated error (m)", "best ratio", "median ratio",
              "fastest run"]  # fmt: skip
    return table(title, header, rows, "limit")


def summary_tables(t: pd.DataFrame) -> list[dict[str, Any]]:
    """Every score of every run, one table per scenario, the paper's scenarios first."""
    out = []
    for scenario in scenario_order(t.scenario):
        runs = t[t.scenario == scenario]
        rows = [[fmt(r.get(c[0]), c[2]) for c in SUMMARY_COLUMNS] for _, r in runs.iterrows()]
        out.append(
            table(
                f"Scenario {scenario}: every score per run",
                [c[1] for c in SUMMARY_COLUMNS],
                rows,
                f"scenario-{scenario}",
                TIMED_BY_NOTE,
            )
        )
    return out


TIMED_BY_NOTE = (
    "median, p95, p99, max and first (the first, cold solve): the run's step times; timed by "
    "protocol: the timing protocol's CPU time of the run repeated on one pinned CPU, the "
    "median over its passes (max: the worst of them); study: the wall clock inside the "
    "study's own run, beside other runs (rough)"
)
"""What the per-run tables' step-time columns are, by their ``timed by`` column."""

STEP_COLUMN = "solve_median_ms"
"""The rankings' step-time score: not a geometric mean but each solver's one figure."""
STEP_HEADER = "median step time (x fastest)"
"""The rankings' column of :data:`STEP_COLUMN`."""


def _with_step_figures(t: pd.DataFrame, means: dict[str, dict[str, float]],
                       best: dict[str, float]) -> tuple[dict[str, dict[str, float]],
                                                        dict[str, float]]:  # fmt: skip
    """``means`` and ``best`` with the step time replaced by each solver's one median
    step time over its scored runs (:func:`reports.analysis.median_step_ms`: the
    leaderboard's figure, the timing protocol's where it timed them), so that the
    rankings' ratio is that figure's."""
    ok = t[~t.status.isin(NO_SCORES)]
    for s in means:
        runs = ok[ok.solver_label == s]
        means[s][STEP_COLUMN] = median_step_ms(runs) if len(runs) else math.nan
    figures = [means[s][STEP_COLUMN] for s in means if math.isfinite(means[s][STEP_COLUMN])]
    return means, {**best, STEP_COLUMN: min(figures, default=math.nan)}


def rankings(t: pd.DataFrame) -> dict[str, Any] | None:
    """Per solver: shifted geometric mean of each score over all its runs, divided by the
    best solver's (1.0 is best); None without runs of the paper's scenarios. A run that
    never converged counts its duration as convergence time and its whole-run values
    elsewhere; errored runs count as missing."""
    # the same cases for every solver: the paper's scenarios (the others run a subset of the
    # solvers), plain policies (solving policies solve several times a step)
    t = t[t.policy.isin(PLAIN_POLICIES) & t.scenario.isin(PAPER_SCENARIOS)]
    if t.empty:
        return None
    solvers = sorted(t.solver_label.unique())
    header = ["solver", "runs", "success rate"] + [
        STEP_HEADER if col == STEP_COLUMN else f"{title} (x best)" for col, title, _, _ in RANKED
    ]
    means, best = _with_step_figures(t, *ranking_means(t))
    rows = []
    for s in solvers:
        runs = t[t.solver_label == s]
        success = float(np.mean(runs.success.to_numpy(bool))) if len(runs) else math.nan
        cells = [s, str(len(runs)), f"{success:.2f}"]
        for col, *_ in RANKED:
            m, b = means[s][col], best[col]
            cells.append(fmt(m / b if b and math.isfinite(b) and b > 0 else math.nan, "{:.2f}"))
        rows.append(cells)
    rows.sort(key=lambda r: float(r[3]) if r[3] != "-" else math.inf)
    notes = ", ".join(f"{title} shift {shift:g} {unit}" for col, title, shift, unit in RANKED
                      if col != STEP_COLUMN)  # fmt: skip
    title = (
        "Rankings: per score, the shifted geometric mean over a solver's runs divided by "
        "the best solver's: ratios (1.00 = the best), not milliseconds or metres; but the "
        f"step time: {STEP_HEADER}, each solver's one median step time (the leaderboard's "
        "figure, the timing protocol's where it timed the runs) over the fastest solver's, "
        f"the ratio of the two medians; the fixed and logistic runs of {paper_scenarios_text(t)}"
    )
    return table(title, header, rows, "rankings", f"shifts: {notes}")


def untimed_runs(t: pd.DataFrame, mc: pd.DataFrame, held: pd.DataFrame) -> list[str]:
    """The kinds of runs of this report whose step times the timing protocol does not
    take (they keep the study's own wall-clock figures): the solving policies, the
    scenarios beyond the paper, the real-time study's runs in deadline mode ``held``, the
    Monte-Carlo runs ``mc``; only those the report holds."""
    beyond = bool((~t.scenario.isin(PAPER_SCENARIOS)).any())
    kinds = [("the solving policies", bool(t.policy.isin(SOLVING_POLICIES).any())),
             ("the scenarios beyond the paper", beyond), ("the real-time runs", not held.empty),
             ("the Monte-Carlo runs", not mc.empty)]  # fmt: skip
    return [name for name, present in kinds if present]


def limitations(t: pd.DataFrame, speed_runs: bool = False, untimed: list[str] | None = None
                ) -> list[str]:  # fmt: skip
    """Failed solves, stalls and errored runs per solver, and what the timings are
    (``speed_runs``: the study has the one-worker speed runs; ``untimed``: the runs of the
    report the timing protocol did not time, :func:`untimed_runs`)."""
    out = []
    cores = str(t.cores.dropna().iloc[0]) if "cores" in t and t.cores.notna().any() else "-"
    for s in sorted(t.solver_label.unique()):
        runs = t[t.solver_label == s]
        failed = int(runs.failures.fillna(0).sum())
        if failed:
            out.append(f"{s}: {failed} failed solves over {len(runs)} runs (the previous "
                       f"solution, shifted, was applied at those steps).")  # fmt: skip
        stalls = runs.stalls.fillna(0).sum() if "stalls" in runs else 0
        if stalls:
            out.append(f"{s}: {int(stalls)} steps over {len(runs)} runs that the solver "
                       "counted as stalled.")  # fmt: skip
        errors = runs[runs.status == "error"]
        for _, r in errors.iterrows():
            out.append(f"{r['key']}: run error: {r.get('message', '')}")
    protocol = "timed_by" in t and bool((t.timed_by == "protocol").any())
    out.append(_timings_text(t, cores, speed_runs, protocol, untimed or []))
    return out


def _timings_text(t: pd.DataFrame, cores: str, speed_runs: bool, protocol: bool,
                  untimed: list[str]) -> str:  # fmt: skip
    """The limitation of the report's timings: which are the protocol's, which wall-clock
    inside the study (only kinds of runs the report holds)."""
    study = (f"on this machine ({cores} cores), {side_by_side(t)} in the "
             f"study{' (one in the speed runs)' if speed_runs else ''}, with whatever else ran "
             "on it")  # fmt: skip
    across = ": compare ratios within one report, not absolute values across reports."
    if not protocol:
        return f"Timings are wall-clock {study}{across}"
    text = ("The leaderboard's, the speed table's and the peers' step times are the timing "
            "protocol's (CPU time on one pinned CPU, Rankings and speed says how)")  # fmt: skip
    if not untimed:
        return f"{text}, on this machine ({cores} cores){across}"
    return (f"{text}; the other step times ({', '.join(untimed)}) are wall-clock inside the "
            f"study, {study}{across}")  # fmt: skip


POLICY_COLUMNS = [
    ("solver_label", "solver", "{}"), ("weighting", "policy", "{}"), ("status", "status", "{}"),
    ("convergence_time_s", "conv. (s)", "{:.1f}"), ("path_rms_mm", "path RMS (mm)", "{:.2f}"),
    ("speed_mean", "mean surge (m/s)", "{:.3f}"), ("study_median", "median (ms)", "{:.3f}"),
    ("cost_ratio", "x logistic 10", "{:.2f}"), ("solves_per_step", "solves/step", "{:.2f}"),
    ("value_increases", "V rises", "{:.0f}"), ("value_increase_max", "max rise", "{:.3f}"),
    ("weight_increases", "V > bound", "{:.0f}"), ("failures", "failed", "{:.0f}"),
]  # fmt: skip


def policy_tables(t: pd.DataFrame) -> list[dict[str, Any]]:
    """Per scenario: the solving policies next to logistic beta = 10 of the same solver,
    with the per-step cost as a ratio to that logistic run's median solve time."""
    out: list[dict[str, Any]] = []
    if "value_increases" not in t or not t.policy.isin(SOLVING_POLICIES).any():
        return out
    for scenario in scenario_order(t.scenario):
        sc = t[t.scenario == scenario]
        solvers = sorted(sc[sc.policy.isin(SOLVING_POLICIES)].solver_label.unique())
        rows = []
        for solver in solvers:
            mine = sc[sc.solver_label == solver]
            base = mine[(mine.policy == "logistic") & np.isclose(mine.beta.astype(float), 10.0)]
            ref = study_median_ms(base.iloc[0]) if len(base) else math.nan
            picked = pd.concat([base, mine[mine.policy.isin(SOLVING_POLICIES)]])
            for _, r in picked.iterrows():
                r = r.copy()
                r["study_median"] = study_median_ms(r)
                r["cost_ratio"] = r.study_median / ref if ref > 0 else math.nan
                if r.policy == "lexicographic":  # no weighted-sum value: see the caption
                    for col in ("value_increases", "value_increase_max", "weight_increases"):
                        r[col] = math.nan
                rows.append([fmt(r.get(c[0]), c[2]) for c in POLICY_COLUMNS])
        if not rows:
            continue
        title = (
            f"Scenario {scenario}: weight policies (V rises: steps where the value "
            "V = alpha J1 + (1 - alpha) J2 rose; V > bound: steps where the weight put V "
            "above eq. (22)'s bound; none for the lexicographic policy, whose equivalent "
            "weight mu / (1 + mu) sits within 1e-4 of 1 on the path, where V is all "
            "round-off in it); median: the study's own step time of every row (wall clock "
            "inside the study, rough), the logistic run's too, so that the ratio compares "
            "one clock"
        )
        out.append(table(title, [c[1] for c in POLICY_COLUMNS], rows, f"policies-{scenario}"))
    return out


def pareto_tables(root: Path) -> list[dict[str, Any]]:
    """Per scenario with a stored front: per solver, points, non-dominated, failures, the
    J1 and J2 ranges, and the largest J1 gap to the first solver at equal alpha."""
    out = []
    fronts = {p.parent.name: p for p in (root / PARETO_DIR).glob(f"*/{PARETO_CSV}")}
    for name in scenario_order(fronts):
        front_path = fronts[name]
        front = pd.read_csv(front_path)
        solvers = sorted(front.solver.unique())
        ref = front[front.solver == solvers[0]].set_index("alpha")
        rows = []
        for solver in solvers:
            g = front[front.solver == solver]
            mine = g.set_index("alpha")
            gap = (mine.J1 - ref.J1.reindex(mine.index)).abs() / ref.J1.reindex(mine.index)
            rows.append([solver, str(len(g)), str(int(g.non_dominated.sum())),
                         str(int((g.status != "success").sum())),
                         f"{g.J1.min():.4g} .. {g.J1.max():.4g}",
                         f"{g.J2.min():.4g} .. {g.J2.max():.4g}",
                         fmt(float(gap.max()), "{:.1e}")])  # fmt: skip
        title = (
            f"Pareto front at the initial state, {name} (relative J1 gap to "
            f"{solvers[0]} at equal alpha)"
        )
        header = ["solver", "points", "non-dominated", "failed", "J1 range", "J2 range",
                  "max J1 gap"]  # fmt: skip
        out.append(table(title, header, rows, f"pareto-{name}"))
    return out


def environment_table(env: dict[str, Any]) -> list[list[str]]:
    rows = [["date", str(env.get("date", "-"))], ["commit", str(env.get("commit", "-"))]]
    m = env.get("machine", {})
    rows += [["CPU", str(m.get("cpu", "-"))], ["cores", str(m.get("cores", "-"))],
             ["platform", str(m.get("platform", "-"))]]  # fmt: skip
    rows += [[k, v] for k, v in sorted(env.get("versions", {}).items())]
    return rows


def study_limitations(horizon: dict[str, Any] | None, stages: dict[str, Any] | None
                      ) -> list[str]:  # fmt: skip
    """What the horizon study left out and how loaded the machine was during make bench."""
    out = []
    if horizon and horizon.get("note"):
        out.append(f"Horizon study: {horizon['note'][0].lower()}{horizon['note'][1:]}.")
    loads = [float(r[5]) for r in (stages or {}).get("rows", [])[:-1] if r[5] != "-"]
    if loads:
        out.append(f"make bench ran with a 1-minute load average of {min(loads):.1f} to "
                   f"{max(loads):.1f} at the starts of its stages (the previous stage's "
                   "processes and bench's own background compiles count in it): where that "
                   "is well above the number of cores, other work shared the machine and its "
                   "wall times are longer than on an idle one (the CPU times are less "
                   "affected).")  # fmt: skip
    return out


def _compiles(stage: dict[str, Any]) -> str:
    """A stage's gcc time (s) and number of runs, "-" when it was not recorded."""
    if stage.get("compile_s") is None:
        return "-"
    return f"{float(stage['compile_s']):.0f} ({int(stage.get('compiles', 0))})"


def _stage_status(stage: dict[str, Any]) -> str:
    """`` (exit N: what it means)`` for a stage that did not exit 0, else nothing."""
    status = stage.get("status")
    if not isinstance(status, int) or status == 0:
        return ""
    return f" (exit {status}: {meaning(status)})"


def stage_table(root: Path) -> dict[str, Any] | None:
    """The wall time of each stage of ``make bench`` (``root``/stages.json), or None."""
    path = root / STAGES_JSON
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        stages = list(doc["stages"])
    except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError):
        return None
    rows = [[str(s.get("name", "-")) + (" (background)" if s.get("background") else "")
             + _stage_status(s),
             str(s.get("what", "")), fmt(s.get("seconds"), "{:.0f}"),
             fmt(s.get("cpu_s"), "{:.0f}"), _compiles(s), fmt(s.get("load"), "{:.1f}"),
             "; ".join(s.get("commands", []))]
            for s in stages]  # fmt: skip
    total = sum(float(s.get("seconds") or 0.0) for s in stages if not s.get("background"))
    cpu = sum(float(s.get("cpu_s") or 0.0) for s in stages)
    gcc = sum(float(s.get("compile_s") or 0.0) for s in stages)
    rows.append(["total", "every stage above (the wall time of those in order; a background "
                 "one overlapped them)", f"{total:.0f}", f"{cpu:.0f}", f"{gcc:.0f}", "",
                 ""])  # fmt: skip
    speed = doc.get("calibration_ms")
    machine = (f" on a machine that ran the fixed calibration workload in {speed:.1f} ms at "
               "the bench's start (the perf gate's: CasADi calls and Cholesky solves from "
               "Python; a slower hour reads more)"
               if isinstance(speed, (int, float)) else "")  # fmt: skip
    title = (f"make bench, started {doc.get('started', '-')}{machine}: wall time and CPU time "
             "of each stage (s; CPU above wall: the stage kept several cores busy), the time its "
             "processes spent in gcc compiling generated code (s, summed over its gcc runs; 0 "
             "with a warm compile cache) and the machine's "
             "1-minute load average when it started (the previous stage's processes and "
             "bench's own background compiles count in it; well above the number of cores, "
             "other work shared the machine and stretched the wall times)"
             + ("" if any(s.get("name") == "report" for s in stages) else
                "; the report's own rendering comes after and is not in it"))  # fmt: skip
    header = ["stage", "what", "wall time (s)", "CPU time (s)", "gcc (s, runs)", "load at start",
              "commands"]  # fmt: skip
    result = table(title, header, rows, "stages")
    result["total_s"] = total
    result["calibration_ms"] = speed if isinstance(speed, (int, float)) else None
    result["not_run"] = ", ".join(str(t) for t in doc.get("not_run", []))
    result["shared"] = _shared_text(stages, root)
    return result


SHARED_LOAD = 1.5
"""A stage's load average per core above which the bench shared the machine."""


def _shared_text(stages: list[dict[str, Any]], root: Path) -> str:
    """``, beside other work (...)`` when a stage started at a 1-minute load average above
    :data:`SHARED_LOAD` times the machine's cores (environment.json; the bench's own
    workers and background compiles stay below it): its wall times are stretched by that
    work, which the calibration (the fastest of its repeats) does not show; "" otherwise."""
    try:
        cores = int(load_environment(root)["machine"]["cores"])
    except (StoreError, KeyError, TypeError, ValueError):
        return ""
    loads = [float(s["load"]) for s in stages
             if isinstance(s.get("load"), (int, float)) and not s.get("background")]  # fmt: skip
    if not loads or max(loads) <= SHARED_LOAD * cores:
        return ""
    return (
        f", beside other work (load average up to {max(loads):.1f} on {cores} cores: "
        "its times are stretched by it, which the calibration does not show)"
    )
