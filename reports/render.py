"""Render a suite's results folder into report.md and a self-contained report.html.

Reads only what the suite stored (results.csv, runs/*.parquet, environment.json); never
runs a solver. Sections come in a fixed order and numbers in fixed formats, so that two
reports of the same results diff cleanly; the date appears only in the environment table.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from jinja2 import Environment, FileSystemLoader, select_autoescape

from benchmarks.io import format_cell
from benchmarks.store import (
    StoreError,
    load_environment,
    load_results,
    load_trace,
    stored_scenario,
)
from formulations.scenario import Scenario
from reports import figures, solver_checks
from reports.realtime import (
    realtime_findings,
    realtime_limitations,
    realtime_tables,
    split_deadline_runs,
)

TEMPLATES = Path(__file__).resolve().parent / "templates"
T_FINAL_S = 20.0

SUMMARY_COLUMNS = [
    ("solver_label", "solver", "{}"), ("weighting", "weighting", "{}"), ("status", "status", "{}"),
    ("success_text", "success", "{}"), ("convergence_time_s", "conv. (s)", "{:.1f}"),
    ("path_rms_mm", "path RMS (mm)", "{:.2f}"),
    ("path_max_mm", "path max (mm)", "{:.1f}"), ("speed_mean", "mean surge (m/s)", "{:.3f}"),
    ("speed_rms", "speed RMS (m/s)", "{:.3f}"), ("constraint_margin", "margin", "{:.1e}"),
    ("violations", "viol.", "{:.0f}"), ("effort_kN2s", "effort (kN^2 s)", "{:.0f}"),
    ("solve_median_ms", "median (ms)", "{:.3f}"), ("solve_p95_ms", "p95 (ms)", "{:.3f}"),
    ("solve_max_ms", "max (ms)", "{:.2f}"), ("solve_first_ms", "first (ms)", "{:.2f}"),
    ("iterations_median", "iter.", "{:.0f}"), ("failures", "failed", "{:.0f}"),
    ("stalls", "stalls", "{:.0f}"),
]  # fmt: skip

RANKED = [
    ("solve_median_ms", "median solve time", 0.1, "ms"),
    ("path_rms_m", "path RMS after convergence", 1e-3, "m"),
    ("convergence_time_s", "convergence time", 0.1, "s"),
    ("speed_rms", "speed RMS (second half)", 0.01, "m/s"),
    ("effort", "effort", 0.0, "N^2 s"),
]  # fmt: skip
"""(column, title, shift, unit) of the shifted-geometric-mean rankings."""


_fmt = format_cell


def shifted_geometric_mean(values: np.ndarray, shift: float) -> float:
    """``exp(mean(log(v + shift))) - shift`` (qpbenchmark's aggregate of positive scores)."""
    v = np.asarray(values, dtype=float)
    return float(np.exp(np.mean(np.log(v + shift))) - shift) if v.size else math.nan


PAPER_SCENARIOS = ("paper", "paper-ff")
"""The scenarios that get the paper's Fig. 1-4; the others share one gallery figure."""
PLAIN_POLICIES = ("fixed", "logistic")
SOLVING_POLICIES = ("stabilizing", "lexicographic")


def weighting_label(row: Any) -> str:
    """``fixed 0.5``, ``logistic 10``, ``stabilizing 10``, ``stabilizing 10 slack 0.05``,
    ``lexicographic 0.05``."""
    kind = row.weights
    if kind == "fixed":
        return f"fixed {row.alpha:g}"
    if kind == "lexicographic":
        return f"lexicographic {getattr(row, 'eps', 0.05):g}"
    slack = getattr(row, "slack", None)
    extra = f" slack {slack:g}" if kind == "stabilizing" and slack and slack == slack else ""
    return f"{kind} {row.beta:g}{extra}"


def _prepare(table: pd.DataFrame) -> pd.DataFrame:
    t = table.copy()
    t["weighting"] = [weighting_label(r) for r in t.itertuples()]
    t["path_rms_mm"] = t.path_rms_m * 1e3
    t["path_max_mm"] = t.path_max_m * 1e3
    t["effort_kN2s"] = t.effort / 1e6
    if "stalls" not in t:
        t["stalls"] = np.nan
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
    return stored & (t.status != "error")


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % for z = 1.96)."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def robustness_tables(mc: pd.DataFrame) -> list[dict[str, Any]]:
    """Success rate with its Wilson 95 % interval and the convergence-time distribution per
    scenario, solver and weighting, over the seeded initial conditions."""
    if mc.empty:
        return []
    rows = []
    keys = ["scenario", "solver_label", "weighting"]
    for (scenario, solver, weighting), g in mc.groupby(keys, sort=True):
        ok = g.success
        n, k = len(g), int(ok.sum())
        lo, hi = wilson_interval(k, n)
        conv = g.convergence_time_s.dropna()
        rt = g.realtime_ok.fillna(False).astype(bool) if "realtime_ok" in g else ok
        rows.append([scenario, solver, weighting, str(n), str(k), f"{k / n:.2f}",
                     f"[{lo:.2f}, {hi:.2f}]", _fmt(conv.median() if len(conv) else None, "{:.1f}"),
                     _fmt(conv.quantile(0.9) if len(conv) else None, "{:.1f}"),
                     str(int(n - len(conv))), str(int((~rt).sum())),
                     str(int(g.failures.fillna(0).sum())),
                     str(int(g.status.isin(["diverged", "error"]).sum()))])  # fmt: skip
    offset = float(mc.initial_offset_m.max()) if "initial_offset_m" in mc else 0.0
    return [{"title": f"Monte-Carlo robustness: {mc.seed.nunique()} seeded initial conditions "
                      f"per scenario (within {offset:g} m of the start, any heading); success = "
                      "converged, no bound violated, never diverged, every solve within dt",
             "header": ["scenario", "solver", "weighting", "runs", "successes", "rate",
                        "95 % CI (Wilson)", "median conv. (s)", "p90 conv. (s)",
                        "never conv.", "over budget", "failed solves", "diverged/error"],
             "rows": rows}]  # fmt: skip


def _plain_paper_runs(t: pd.DataFrame) -> pd.DataFrame:
    """The fixed and logistic runs of the paper's scenarios that did not error: the cases
    every solver runs."""
    return t[t.weights.isin(PLAIN_POLICIES) & t.scenario.isin(PAPER_SCENARIOS)
             & (t.status != "error")]  # fmt: skip


def _is_peer(g: pd.DataFrame) -> bool:
    """The runs' solver declares itself a peer (older stores lack the column: not a peer)."""
    return bool(g.solver_peer.fillna(False).astype(bool).any()) if "solver_peer" in g else False


def fastest_peer(t: pd.DataFrame) -> tuple[str, float] | None:
    """(label, median over its runs of the per-run median step time, ms) of the fastest
    peer on the paper scenarios' plain runs, or None without peers."""
    plain = _plain_paper_runs(t)
    medians = {str(label): float(g.solve_median_ms.median())
               for label, g in plain.groupby("solver_label") if _is_peer(g)}  # fmt: skip
    if not medians:
        return None
    label = min(medians, key=lambda k: medians[k])
    return label, medians[label]


def peer_table(t: pd.DataFrame) -> dict[str, Any] | None:
    """Every solver against the fastest peer on the same runs: median step time, its ratio
    to the fastest peer's, path RMS, mean surge and failed solves."""
    best = fastest_peer(t)
    if best is None:
        return None
    plain = _plain_paper_runs(t)
    rows = []
    for label, g in plain.groupby("solver_label", sort=True):
        median = float(g.solve_median_ms.median())
        rows.append([str(label), "peer" if _is_peer(g) else "ours", str(len(g)),
                     _fmt(median, "{:.3f}"), _fmt(median / best[1], "{:.2f}"),
                     _fmt(float(g.path_rms_m.median()) * 1e3, "{:.2f}"),
                     _fmt(float(g.speed_mean.median()), "{:.3f}"),
                     _fmt(float(g.failures.fillna(0).sum()), "{:.0f}")])  # fmt: skip
    rows.sort(key=lambda r: float(r[3]) if r[3] != "-" else math.inf)
    return {"title": "Peers and the suite's own solvers on the same runs (the paper's two "
                     "scenarios, fixed and logistic weights): median over runs of the per-run "
                     f"median step time, and its multiple of the fastest peer's ({best[0]})",
            "header": ["solver", "role", "runs", "median step (ms)", "/ fastest peer",
                       "path RMS (mm, median)", "mean surge (m/s, median)", "failed solves"],
            "rows": rows}  # fmt: skip


def peer_findings(t: pd.DataFrame) -> list[str]:
    """Which peer is fastest and by how much, and where the suite's own solvers stand."""
    table = peer_table(t)
    best = fastest_peer(t)
    if not table or best is None:
        return []
    peers = [r for r in table["rows"] if r[1] == "peer" and r[0] != best[0] and r[3] != "-"]
    ours = [r for r in table["rows"] if r[1] == "ours" and r[4] != "-"]
    text = f"Peers. The fastest peer is {best[0]} at {best[1]:.3f} ms a step"
    if peers:
        runner = min(peers, key=lambda r: float(r[3]))
        text += f", {float(runner[3]) / best[1]:.1f}x faster than the next peer ({runner[0]})"
    if ours:
        faster = [r[0] for r in ours if float(r[4]) < 1.0]
        text += f"; of the suite's own solvers {len(faster)} of {len(ours)} are faster than it" + (
            f" ({', '.join(faster)})" if faster else ""
        )
    return [text + "."]


def limit_table(root: Path, t: pd.DataFrame) -> dict[str, Any] | None:
    """T_min per scenario (``python -m benchmarks limit``) and every converged run's
    convergence time as a multiple of it."""
    path = root / "limits.csv"
    if not path.is_file():
        return None
    limits = pd.read_csv(path).set_index("scenario")
    scenarios = [s for s in sorted(t.scenario.unique()) if s in limits.index]
    rows = []
    for scenario in scenarios:
        T = float(limits.loc[scenario, "time_s"])
        sc = t[t.scenario == scenario]
        ratios = (sc.convergence_time_s / T).dropna() if T > 0 else pd.Series(dtype=float)
        best = sc.loc[sc.convergence_time_s.idxmin()] if sc.convergence_time_s.notna().any() \
            else None  # fmt: skip
        rows.append([scenario, _fmt(T, "{:.3f}"),
                     _fmt(float(limits.loc[scenario, "verified_error_m"]), "{:.4f}"),
                     _fmt(ratios.min() if len(ratios) else None, "{:.2f}"),
                     _fmt(ratios.median() if len(ratios) else None, "{:.2f}"),
                     "-" if best is None
                     else f"{best.solver_label} / {best.weighting}"])  # fmt: skip
    return {"title": "The physical limit: least time to reach within 5 cm of the path under "
                     "the thrust bounds (time-optimal OCP, IPOPT), and the controllers' "
                     "convergence time as a multiple of it (nominal runs)",
            "header": ["scenario", "T_min (s)", "re-simulated error (m)", "best ratio",
                       "median ratio", "fastest run"], "rows": rows}  # fmt: skip


def summary_tables(t: pd.DataFrame) -> list[dict[str, Any]]:
    out = []
    for scenario in sorted(t.scenario.unique()):
        rows = t[t.scenario == scenario]
        out.append({
            "title": f"Scenario {scenario}: every score per run",
            "header": [c[1] for c in SUMMARY_COLUMNS],
            "rows": [[_fmt(r[c[0]], c[2]) for c in SUMMARY_COLUMNS] for _, r in rows.iterrows()],
        })  # fmt: skip
    return out


def rankings(t: pd.DataFrame) -> dict[str, Any]:
    """Per solver: shifted geometric mean of each score over all its runs, divided by the
    best solver's (1.0 is best). A run that never converged counts with T = 20 s of
    convergence time and its whole-run values elsewhere; errored runs count as missing."""
    # the same cases for every solver: the paper's scenarios (the others run a subset of the
    # solvers), plain policies (solving policies solve several times a step)
    t = t[t.weights.isin(PLAIN_POLICIES) & t.scenario.isin(PAPER_SCENARIOS)]
    solvers = sorted(t.solver_label.unique())
    header = ["solver", "runs", "success rate"] + [f"{title}" for _, title, _, _ in RANKED]
    ok = t[t.status != "error"]
    means: dict[str, dict[str, float]] = {s: {} for s in solvers}
    for col, _, shift, _ in RANKED:
        for s in solvers:
            vals = ok[ok.solver_label == s][col].astype(float)
            if col == "convergence_time_s":
                vals = vals.fillna(T_FINAL_S)
            means[s][col] = shifted_geometric_mean(vals.dropna().to_numpy(), shift)
    best = {col: min((means[s][col] for s in solvers if math.isfinite(means[s][col])),
                     default=math.nan) for col, *_ in RANKED}  # fmt: skip
    rows = []
    for s in solvers:
        runs = t[t.solver_label == s]
        success = float(np.mean(runs.success.to_numpy(bool))) if len(runs) else math.nan
        cells = [s, str(len(runs)), f"{success:.2f}"]
        for col, *_ in RANKED:
            m, b = means[s][col], best[col]
            cells.append(_fmt(m / b if b and math.isfinite(b) and b > 0 else math.nan, "{:.2f}"))
        rows.append(cells)
    rows.sort(key=lambda r: float(r[3]) if r[3] != "-" else math.inf)
    notes = ", ".join(f"{title} shift {shift:g} {unit}" for _, title, shift, unit in RANKED)
    return {"title": "Rankings: shifted geometric means normalised so that the best is 1.0, "
                     "over the fixed and logistic runs of the paper's two scenarios",
            "header": header, "rows": rows, "note": notes}  # fmt: skip


SPEED_RUN_CONDITIONS = "one worker, one run at a time: the targets' conditions"
STUDY_RUN_CONDITIONS = "the study's runs, two workers in parallel: ~10-30 % above one worker"


def speed_target_table(t: pd.DataFrame, conditions: str = STUDY_RUN_CONDITIONS,
                       accuracy: dict[str, tuple[str, str]] | None = None
                       ) -> dict[str, Any] | None:  # fmt: skip
    """Each solver's median over the paper scenarios' fixed and logistic runs of the per-run
    median step time, against the target its registry entry declares (a QP-backend variant
    is held to its solver's) and as a multiple of the fastest peer in the same runs: met or
    missed, never hidden. With ``accuracy`` (conformance results: label -> (setting, error
    reached)) two columns say at which tolerance each solver ran and which error it reached
    on the certified set."""
    plain = _plain_paper_runs(t)
    if "speed_target_ms" not in plain:
        return None
    best = fastest_peer(t)
    rows = []
    for label, g in plain.groupby("solver_label", sort=True):
        target = float(g.speed_target_ms.astype(float).max())
        if not math.isfinite(target):
            continue
        median = float(g.solve_median_ms.median())
        verdict = "met" if median <= target else f"missed ({median / target:.2f}x the target)"
        ratio = _fmt(median / best[1], "{:.2f}") if best else "-"
        row = [str(label), str(len(g)), f"{median:.3f}", f"{target:g}", verdict, ratio]
        if accuracy is not None:
            row += list(accuracy.get(str(label), ("-", "-")))
        rows.append(row)
    if not rows:
        return None
    scenarios = ", ".join(sorted(set(plain.scenario)))
    peer = f"{best[0]}, {best[1]:.3f} ms" if best else "none in these runs"
    header = ["solver", "runs", "median (ms)", "target (ms)", "verdict", "/ fastest peer"]
    if accuracy is not None:
        header += ["ran at", "error reached (median / max cost gap, certified set)"]
    return {"title": "Speed against the targets: median over runs of the per-step median "
                     f"solve time (ms), scenario {scenarios}, fixed and logistic weights, "
                     f"N = 10, warm-started ({conditions}); fastest peer: {peer}",
            "header": header, "rows": rows}  # fmt: skip


def _pick(t: pd.DataFrame, solver: str, scenario: str, beta: float = 1.0) -> pd.Series | None:
    sel = t[(t.solver_label == solver) & (t.scenario == scenario) & (t.weights == "logistic")]
    sel = sel[np.isclose(sel.beta.astype(float), beta)]
    return sel.iloc[0] if len(sel) else None


def findings(t: pd.DataFrame) -> list[str]:
    """What the paper claims against what this run measured (sentences from the numbers)."""
    out: list[str] = []
    ref = "ipopt" if "ipopt" in set(t.solver_label) else sorted(t.solver_label.unique())[0]
    a, b = _pick(t, ref, "paper"), _pick(t, ref, "paper-ff")
    if a is not None and b is not None:
        out.append(
            "Surge. The paper's Fig. 2 shows the surge holding the desired 1 m/s. With the cost "
            "as printed (scenario paper, input penalty |w|^2_R) the measured mean surge over the "
            f"second half is {a.speed_mean:.3f} m/s ({ref}, logistic beta = 1): holding 1 m/s "
            "takes about "
            f"268 N of surge thrust, which the R weight outbids. Penalising the deviation from the "
            f"feed-forward input instead (paper-ff) gives {b.speed_mean:.3f} m/s."
        )
    conv = t[(t.status == "ok") & (t.weights == "logistic")].convergence_time_s.dropna()
    if len(conv):
        out.append(
            f"Convergence. Every converged logistic run reaches the path (error < 5 cm for good) "
            f"between {conv.min():.1f} s and {conv.max():.1f} s."
        )
    picked = [_pick(t, ref, "paper", beta) for beta in figures.BETAS]
    rows = [r for r in picked if r is not None]
    if len(rows) == len(picked):
        times = ", ".join(f"beta = {beta:g}: {_fmt(r.convergence_time_s, '{:.1f}')} s"
                          for beta, r in zip(figures.BETAS, rows, strict=True))  # fmt: skip
        out.append(
            f"Larger beta, faster convergence (paper IV-C)? Measured ({ref}, paper): {times}."
        )
    ok = t[t.status != "error"]
    if len(ok):
        thrust = min(float(ok[c].min()) for c in ("margin_Fu", "margin_Fv", "margin_Fr") if c in ok)
        vs = float(ok["margin_vs"].min()) if "margin_vs" in ok else math.nan
        active = ok[(ok[["margin_Fu", "margin_Fv", "margin_Fr"]].min(axis=1) < 1e-6)]
        where = ("the thrust bounds are never active" if active.empty else
                 f"a thrust bound is active in {len(active)} of {len(ok)} runs: "
                 + ", ".join(sorted(set(active.weighting))))  # fmt: skip
        out.append(
            f"Constraints. {int(ok.violations.sum())} input-bound violations in all runs; the "
            f"smallest thrust margin is {thrust:.3f} of the range ({where}); v_s comes within "
            f"{vs:.1e} of a bound."
        )
    # the runs of the rankings and the speed table: paper scenarios, plain weights
    plain = t[t.weights.isin(PLAIN_POLICIES) & t.scenario.isin(PAPER_SCENARIOS)
              & (t.status != "error")]  # fmt: skip
    speeds = {s: float(plain[plain.solver_label == s].solve_median_ms.median())
              for s in plain.solver_label.unique()}  # fmt: skip
    if "pmp" in speeds and "ipopt" in speeds:
        line = (
            f"Speed. The paper argues that PMP avoids expensive successive linearisations. "
            f"Median over the paper scenarios' fixed and logistic runs of the per-step median "
            f"solve time: pmp {speeds['pmp']:.3f} ms, "
            f"ipopt {speeds['ipopt']:.3f} ms ({speeds['ipopt'] / speeds['pmp']:.1f}x)"
        )
        for name in ("sqp", "sqp-rti", "pmp-rt"):
            if name in speeds:
                line += f", {name} {speeds[name]:.3f} ms"
        out.append(line + ", all measured in the same suite on the same machine.")
    return out


def limitations(t: pd.DataFrame) -> list[str]:
    out = []
    for s in sorted(t.solver_label.unique()):
        runs = t[t.solver_label == s]
        failed = int(runs.failures.fillna(0).sum())
        if failed:
            out.append(f"{s}: {failed} failed solves over {len(runs)} runs (the previous "
                       f"solution, shifted, was applied at those steps).")  # fmt: skip
        stalls = runs.stalls.fillna(0).sum() if "stalls" in runs else 0
        if stalls:
            out.append(f"{s}: {int(stalls)} stalled continuation steps over {len(runs)} runs "
                       f"(updates cut at the input bounds, or GMRES not converging).")  # fmt: skip
        errors = runs[runs.status == "error"]
        for _, r in errors.iterrows():
            out.append(f"{r['key']}: run error: {r.get('message', '')}")
    out.append(
        "Timings are wall-clock on a shared 2-core machine: compare ratios within one "
        "report, not absolute values across reports."
    )
    return out


POLICY_COLUMNS = [
    ("solver_label", "solver", "{}"), ("weighting", "policy", "{}"), ("status", "status", "{}"),
    ("convergence_time_s", "conv. (s)", "{:.1f}"), ("path_rms_mm", "path RMS (mm)", "{:.2f}"),
    ("speed_mean", "mean surge (m/s)", "{:.3f}"), ("solve_median_ms", "median (ms)", "{:.3f}"),
    ("cost_ratio", "x logistic 10", "{:.2f}"), ("solves_per_step", "solves/step", "{:.2f}"),
    ("value_increases", "V rises", "{:.0f}"), ("value_increase_max", "max rise", "{:.3f}"),
    ("weight_increases", "V > bound", "{:.0f}"), ("failures", "failed", "{:.0f}"),
]  # fmt: skip


def policy_tables(t: pd.DataFrame) -> list[dict[str, Any]]:
    """Per scenario: the solving policies next to logistic beta = 10 of the same solver,
    with the per-step cost as a ratio to that logistic run's median solve time."""
    out: list[dict[str, Any]] = []
    if "value_increases" not in t or not t.weights.isin(SOLVING_POLICIES).any():
        return out
    for scenario in sorted(t.scenario.unique()):
        sc = t[t.scenario == scenario]
        solvers = sorted(sc[sc.weights.isin(SOLVING_POLICIES)].solver_label.unique())
        rows = []
        for solver in solvers:
            mine = sc[sc.solver_label == solver]
            base = mine[(mine.weights == "logistic") & np.isclose(mine.beta.astype(float), 10.0)]
            ref = float(base.solve_median_ms.iloc[0]) if len(base) else math.nan
            picked = pd.concat([base, mine[mine.weights.isin(SOLVING_POLICIES)]])
            for _, r in picked.iterrows():
                r = r.copy()
                r["cost_ratio"] = r.solve_median_ms / ref if ref > 0 else math.nan
                if r.weights == "lexicographic":  # no weighted-sum value: see the caption
                    for col in ("value_increases", "value_increase_max", "weight_increases"):
                        r[col] = math.nan
                rows.append([_fmt(r.get(c[0]), c[2]) for c in POLICY_COLUMNS])
        out.append({"title": f"Scenario {scenario}: weight policies (V rises: steps where the "
                             "value V = alpha J1 + (1 - alpha) J2 rose; V > bound: steps where "
                             "the weight put V above eq. (22)'s bound; none for the "
                             "lexicographic policy, whose equivalent weight mu / (1 + mu) sits "
                             "within 1e-4 of 1 on the path, where V is all round-off in it)",
                    "header": [c[1] for c in POLICY_COLUMNS], "rows": rows})  # fmt: skip
    return out


def policy_findings(t: pd.DataFrame) -> list[str]:
    """Sentences on eq. (22) and the lexicographic policy from the numbers."""
    out: list[str] = []
    if "value_increases" not in t:
        return out
    for scenario in sorted(t.scenario.unique()):
        sc = t[(t.scenario == scenario) & (t.solver_label == "ipopt")]
        log = sc[(sc.weights == "logistic") & np.isclose(sc.beta.astype(float), 10.0)]
        stab = sc[(sc.weights == "stabilizing") & (sc.slack.fillna(0) == 0)] if "slack" in sc \
            else sc[sc.weights == "stabilizing"]  # fmt: skip
        if len(log) and len(stab):
            a, b = log.iloc[0], stab.iloc[0]
            out.append(
                f"Eq. (22), {scenario} (ipopt, beta = 10): the weight put the value above the "
                f"shifted-solution bound at {a.weight_increases:.0f} steps with the plain "
                f"logistic weight and at {b.weight_increases:.0f} with the stabilizing weight; "
                f"V still rose at {a.value_increases:.0f} and {b.value_increases:.0f} steps "
                f"(largest rise {a.value_increase_max:.1%} and {b.value_increase_max:.1%}): the "
                f"rest comes from the shifted sequence itself (no terminal ingredients, the speed "
                f"reference restarted each instant). Cost: {b.solves_per_step:.2f} solves per "
                f"step, median {b.solve_median_ms / a.solve_median_ms:.1f}x the logistic step; "
                f"mean surge {b.speed_mean:.3f} against {a.speed_mean:.3f} m/s."
            )
    return out


@cache
def _image_data(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def scenarios_of(t: pd.DataFrame, root: Path) -> dict[str, Scenario]:
    """Each scenario of the table by name, from the resolved scenario the store kept (a
    file's scenario is labelled by its name, which names no file)."""
    return {str(name): stored_scenario(root, g.iloc[0]) for name, g in t.groupby("scenario")}


def _paper_figures(
    t: pd.DataFrame, sc: Scenario, out_dir: Path, traces: Callable[[str], pd.DataFrame | None]
) -> list[tuple[str, Path]]:
    """The paper's Fig. 1-4 and the path error of one scenario."""
    name = sc.name
    sub = t[t.scenario == name]
    return [
        (f"Fig. 1, {name}: trajectories", figures.trajectories(sub, traces, sc, out_dir)),
        (f"Fig. 2, {name}: surge velocity", figures.surge(sub, traces, sc, out_dir)),
        (f"Fig. 3, {name}: inputs and bounds", figures.inputs(sub, traces, sc, out_dir)),
        (f"Fig. 4, {name}: weight alpha", figures.weights(sub, traces, name, out_dir)),
        (f"Path error, {name}", figures.path_error(sub, traces, name, out_dir)),
    ]


def _figures(t: pd.DataFrame, root: Path, traces: Callable[[str], pd.DataFrame | None]
             ) -> list[dict[str, str]]:  # fmt: skip
    out_dir = root / "figures"
    made: list[tuple[str, Path]] = []
    scenarios = scenarios_of(t, root)
    for name in sorted(s for s in scenarios if s in PAPER_SCENARIOS):
        made += _paper_figures(t, scenarios[name], out_dir, traces)
    beyond = t[~t.scenario.isin(PAPER_SCENARIOS)]
    if not beyond.empty:
        made.append(("Scenarios beyond the paper: trajectories (logistic beta = 1)",
                     figures.scenario_gallery(beyond, traces, out_dir, scenarios)))  # fmt: skip
    made.append(("Solve time per step", figures.solve_times(t, traces, out_dir)))
    precision = root / solver_checks.PRECISION
    if precision.is_file():
        made.append(("Work-precision over the certified set (median solve time against the "
                     "median and maximum error per accuracy setting)",
                     figures.work_precision(pd.read_csv(precision), out_dir)))  # fmt: skip
    horizon = root / "horizon.csv"
    if horizon.is_file():
        made.append(("Solve time against the horizon N",
                     figures.horizon(pd.read_csv(horizon), out_dir)))  # fmt: skip
    made.append(("J1 against J2", figures.objectives(t, traces, out_dir)))
    for scenario in sorted(t.scenario.unique()):
        front = root / "pareto" / scenario / "pareto.csv"
        if front.is_file():
            marks = pd.read_csv(front.with_name("marks.csv"))
            made.append((f"Pareto front at the initial state, {scenario}",
                         figures.pareto_figure(pd.read_csv(front), marks, scenario,
                                               out_dir / f"pareto_{scenario}.png")))  # fmt: skip
        if t[(t.scenario == scenario) & t.weights.isin(SOLVING_POLICIES)].size:
            made.append((f"Value function per weight policy, {scenario}",
                         figures.value_traces(t, traces, scenario, out_dir)))  # fmt: skip
    return [{"title": title, "file": str(p.relative_to(root)), "data": _image_data(p)}
            for title, p in made]  # fmt: skip


def pareto_tables(root: Path) -> list[dict[str, Any]]:
    """Per scenario with a stored front: per solver, points, non-dominated, failures, the
    J1 and J2 ranges, and the largest J1 gap to the first solver at equal alpha."""
    out = []
    for front_path in sorted((root / "pareto").glob("*/pareto.csv")):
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
                         _fmt(float(gap.max()), "{:.1e}")])  # fmt: skip
        out.append({"title": f"Pareto front at the initial state, {front_path.parent.name} "
                             f"(relative J1 gap to {solvers[0]} at equal alpha)",
                    "header": ["solver", "points", "non-dominated", "failed", "J1 range",
                               "J2 range", "max J1 gap"], "rows": rows})  # fmt: skip
    return out


def _robustness_figures(mc: pd.DataFrame, root: Path) -> list[dict[str, str]]:
    if mc.empty:
        return []
    p = figures.convergence_distribution(mc, root / "figures")
    title = "Monte-Carlo convergence times per scenario and solver (never converged: at 20 s)"
    return [{"title": title, "file": str(p.relative_to(root)), "data": _image_data(p)}]


def horizon_table(root: Path) -> dict[str, Any] | None:
    """The horizon study's table (``python -m benchmarks horizon``), if it was run."""
    path = root / "horizon.csv"
    if not path.is_file():
        return None
    table = pd.read_csv(path)
    Ns = sorted(table.N.unique())
    rows = []
    for solver, g in table.groupby("solver"):
        by_n = dict(zip(g.N, g.median_ms, strict=True))
        fails = dict(zip(g.N, g.failures, strict=True))
        cells = [_fmt(by_n.get(n), "{:.3f}") + (f" ({fails[n]} failed)" if fails.get(n) else "")
                 for n in Ns]  # fmt: skip
        rows.append([solver, *cells, _fmt(g.loglog_slope.iloc[0], "{:.2f}")])
    return {"title": "Median solve time per step (ms) against the horizon N, and the "
                     "log-log slope", "header": ["solver", *(f"N = {n}" for n in Ns), "slope"],
            "rows": rows}  # fmt: skip


def environment_table(env: dict[str, Any]) -> list[list[str]]:
    rows = [["date", str(env.get("date", "-"))], ["commit", str(env.get("commit", "-"))]]
    m = env.get("machine", {})
    rows += [["CPU", str(m.get("cpu", "-"))], ["cores", str(m.get("cores", "-"))],
             ["platform", str(m.get("platform", "-"))]]  # fmt: skip
    rows += [[k, v] for k, v in sorted(env.get("versions", {}).items())]
    return rows


def _speed_targets(root: Path, t: pd.DataFrame) -> dict[str, Any] | None:
    """From ``root``/speed (``configs/speed.toml`` run with one worker) when it is there,
    else from the study's own runs."""
    speed_root = root / "speed"
    accuracy = solver_checks.accuracy_reached(root)
    if (speed_root / "results.csv").is_file():
        return speed_target_table(_prepare(load_results(speed_root)), SPEED_RUN_CONDITIONS,
                                  accuracy)  # fmt: skip
    return speed_target_table(t, accuracy=accuracy)


def export_timing_table(root: Path) -> dict[str, Any] | None:
    """The exported C controller's step time beside the Python-called solver's on the same
    closed loop, from ``root``/export/export_timing.json (``python -m benchmarks export
    --measure``), if it is there."""
    path = root / "export" / "export_timing.json"
    if not path.is_file():
        return None
    t = json.loads(path.read_text(encoding="utf-8"))
    python = t.get("python_median_ms")

    def row(label: str, key: str, failed: str) -> list[str]:
        median = t.get(f"{key}_median_ms")
        ratio = median / python if median is not None and python else None
        return [label, _fmt(median, "{:.4f}"), _fmt(ratio, "{:.2f}"),
                _fmt(t.get(f"{key}_p95_ms"), "{:.4f}"), _fmt(t.get(f"{key}_max_ms"), "{:.3f}"),
                _fmt(t.get(f"{key}_first_ms"), "{:.3f}"),
                _fmt(t.get(failed), "{:.0f}")]  # fmt: skip

    return {"title": f"The controller as standalone C: {t.get('solver')} on {t.get('scenario')} "
                     f"(logistic beta = {t.get('beta', math.nan):g}, {t.get('steps')} steps), "
                     "step time over the warm-started steps of the exported C library called "
                     f"from its C closed loop ({t.get('compiler', 'gcc')}) and of the same "
                     "solver called from Python, same machine; the two trajectories differ by "
                     f"{_fmt(t.get('max_position_difference_m'), '{:.1e}')} m at most (on a "
                     "shared machine the maxima include preemptions)",
            "header": ["controller", "median step (ms)", "/ Python-called", "p95 step (ms)",
                       "max step (ms)", "first step (ms)", "failed steps"],
            "rows": [row("C library (mompc_step)", "c", "c_failed_steps"),
                     row("Python-called (solve)", "python", "python_failed_steps")]}  # fmt: skip


def render_report(root: Path) -> tuple[Path, Path]:
    """Write ``root``/report.md and ``root``/report.html; returns their paths."""
    table = load_results(root)
    if table.empty:
        raise StoreError(f"{root}: no results to report (run the suite first)")
    prepared = _prepare(table)
    t, mc = prepared[~prepared.monte_carlo], prepared[prepared.monte_carlo]
    if t.empty:
        raise StoreError(f"{root}: only Monte-Carlo runs; the report needs the nominal study")
    # runs in deadline mode go to the real-time section only (unless there are no others)
    free, held = split_deadline_runs(t)
    mc_free, mc_held = split_deadline_runs(mc)
    t = free if not free.empty else t
    timing = (pd.concat([free, mc_free]), pd.concat([held, mc_held]))
    timing_findings = realtime_findings(*timing)
    traces = cache(lambda h: load_trace(root, h))
    context = {
        "environment": environment_table(load_environment(root)),
        "summaries": summary_tables(t),
        "ranking": rankings(t),
        "speed_targets": _speed_targets(root, t),
        "export_timing": export_timing_table(root),
        "horizon": horizon_table(root),
        "conformance": solver_checks.conformance_table(root),
        "conformance_loops": solver_checks.conformance_loops_table(root),
        "precision": solver_checks.precision_table(root),
        "findings": findings(t) + policy_findings(t) + peer_findings(t) + timing_findings,
        "realtime": realtime_tables(*timing),
        "peer": peer_table(t),
        "policies": policy_tables(t),
        "pareto": pareto_tables(root),
        "robustness": robustness_tables(mc),
        "limit": limit_table(root, t),
        "limitations": limitations(t) + realtime_limitations(*timing),
        "figures": _figures(t, root, traces) + _robustness_figures(mc, root),
        "n_runs": len(t),
        "solvers": sorted(t.solver_label.unique()),
        "scenarios": sorted(t.scenario.unique()),
    }
    md_env = Environment(loader=FileSystemLoader(TEMPLATES), autoescape=False,
                         keep_trailing_newline=True)  # fmt: skip
    # autoescape every HTML template (".html.j2" would escape select_autoescape's check)
    html_env = Environment(loader=FileSystemLoader(TEMPLATES),
                           autoescape=select_autoescape(default=True))  # fmt: skip
    md_path, html_path = root / "report.md", root / "report.html"
    from benchmarks.io import atomic_write_text

    atomic_write_text(md_path, md_env.get_template("report.md.j2").render(**context))
    atomic_write_text(html_path, html_env.get_template("report.html.j2").render(**context))
    return md_path, html_path
