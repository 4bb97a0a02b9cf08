"""The statistics the report renders, computed from the results table: the shifted
geometric means of the rankings, binomial intervals of success rates, the median step
times and their ratios to the fastest peer, the agreement with the reference and the
leaderboard's records. Rendering (titles, formats, order) stays in the report's table
modules."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.harness.outcome import NO_SCORES
from reports.common import (
    common_runs,
    declared,
    family_of,
    is_peer,
    pass_column,
    reference_label,
    role,
    run_success,
)

RANKED = [
    ("solve_median_ms", "median solve time", 0.1, "ms"),
    ("path_rms_m", "path RMS after convergence", 1e-3, "m"),
    ("convergence_time_s", "convergence time", 0.1, "s"),
    ("speed_rms", "speed RMS (second half)", 0.01, "m/s"),
    ("effort", "effort", 0.0, "N^2 s"),
]  # fmt: skip
"""(column, title, shift, unit) of the shifted-geometric-mean rankings."""


def shifted_geometric_mean(values: np.ndarray, shift: float) -> float:
    """``exp(mean(log(v + shift))) - shift`` (qpbenchmark's aggregate of positive scores)."""
    v = np.asarray(values, dtype=float)
    return float(np.exp(np.mean(np.log(v + shift))) - shift) if v.size else math.nan


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % for z = 1.96)."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def ranking_means(t: pd.DataFrame) -> tuple[dict[str, dict[str, float]], dict[str, float]]:
    """Per solver label and :data:`RANKED` score, the shifted geometric mean over the
    runs of ``t`` that did not error (a run that never converged counts its duration as
    convergence time when ``t`` has ``duration_s``); and per score the best (smallest)
    solver's mean."""
    ok = t[~t.status.isin(NO_SCORES)]
    solvers = sorted(t.solver_label.unique())
    means: dict[str, dict[str, float]] = {s: {} for s in solvers}
    for col, _, shift, _ in RANKED:
        for s in solvers:
            runs = ok[ok.solver_label == s]
            vals = runs[col].astype(float)
            if col == "convergence_time_s" and "duration_s" in runs:
                vals = vals.fillna(runs.duration_s)
            means[s][col] = shifted_geometric_mean(vals.dropna().to_numpy(), shift)
    best = {col: min((means[s][col] for s in solvers if math.isfinite(means[s][col])),
                     default=math.nan) for col, *_ in RANKED}  # fmt: skip
    return means, best


CASE_KEYS = ["scenario", "weighting"]
"""What makes two runs of different solvers the same case in the leaderboard's run set."""


def _passes(g: pd.DataFrame) -> list[int]:
    """The protocol's passes whose figures the runs ``g`` carry (:func:`pass_column`)."""
    prefix, suffix = "protocol_pass", "_median_ms"
    return sorted(int(c[len(prefix):-len(suffix)]) for c in g.columns
                  if c.startswith(prefix) and c.endswith(suffix))  # fmt: skip


def protocol_figures(g: pd.DataFrame) -> dict[str, Any] | None:
    """The timing protocol's figures for the runs ``g`` of one solver, when it timed every
    one of them (else None): per pass the median over the runs of their median step, their
    worst step and median core time (``passes``: pass -> median); then, as the protocol's
    table combines a solver's passes (ms), ``median`` the median over the passes with their
    range ``lo``, ``hi``, ``max`` the worst of all, ``core`` the median over the passes, and
    ``p99`` the worst run's (each run's the median over its passes, as the per-run tables
    give it)."""
    if not len(g) or "timed_by" not in g or not bool((g.timed_by == "protocol").all()):
        return None
    passes = [k for k in _passes(g) if g[pass_column("median", k)].notna().all()]
    if not passes:
        return None

    def per_pass(figure: str, how: str) -> pd.Series:
        values = {k: g[pass_column(figure, k)].astype(float) for k in passes}
        return pd.Series({k: float(getattr(v, how)()) for k, v in values.items()})

    medians = per_pass("median", "median")
    return {"median": float(medians.median()), "lo": float(medians.min()),
            "hi": float(medians.max()), "p99": float(_worst_run_p99(g, passes)),
            "max": float(per_pass("max", "max").max()),
            "core": float(per_pass("core", "median").median()),
            "passes": medians.to_dict()}  # fmt: skip


def _worst_run_p99(g: pd.DataFrame, passes: list[int]) -> float:
    """The largest over the runs ``g`` of each run's p99 median over ``passes`` (ms)."""
    per_run = g[[pass_column("p99", k) for k in passes]].astype(float).median(axis=1)
    return float(per_run.max())


def pass_ratio(mine: dict[int, float], theirs: dict[int, float]) -> float:
    """The median over the passes both timed of ``mine`` over ``theirs`` (each pass ->
    a median step time, :func:`protocol_figures`' ``passes``): a load that slowed one pass
    slowed both of its figures and cancels; nan without a common pass."""
    ratios = [mine[k] / theirs[k] for k in mine if k in theirs and theirs[k] > 0]
    return float(np.median(ratios)) if ratios else math.nan


def peer_ratio(g: pd.DataFrame, scope: pd.DataFrame, peer: tuple[str, float] | None) -> float:
    """The runs ``g``'s step time over the fastest peer ``peer``'s runs in ``scope`` (the
    runs being compared): the timing protocol's median of per-pass ratios where it timed
    both, else the ratio of the medians."""
    if peer is None:
        return math.nan
    theirs = protocol_figures(scope[scope.solver_label == peer[0]])
    return _ratio_to_peer(protocol_figures(g), theirs, median_step_ms(g), peer)


def _ratio_to_peer(mine: dict[str, Any] | None, theirs: dict[str, Any] | None, median: float,
                   peer: tuple[str, float]) -> float:  # fmt: skip
    """:func:`peer_ratio` from the two solvers' :func:`protocol_figures` (None where the
    protocol did not time them) and the solver's median step ``median`` (ms)."""
    if mine is not None and theirs is not None:
        ratio = pass_ratio(mine["passes"], theirs["passes"])
        if math.isfinite(ratio):
            return ratio
    return median / peer[1]


def median_text(t: pd.DataFrame) -> str:
    """What :func:`median_step_ms` is on the common runs of ``t``, for a title: the timing
    protocol's figure where it timed them all, else the median over runs of the run
    medians."""
    plain = common_runs(t)
    if len(plain) and all(protocol_figures(g) is not None
                          for _, g in plain.groupby("solver_label")):  # fmt: skip
        return ("median step time: the timing protocol's, the same figure as the "
                "leaderboard's (CPU time, the median over its passes of each pass's median "
                "over the runs)")  # fmt: skip
    return "median step time: the median over runs of the per-run median step time"


def median_step_ms(g: pd.DataFrame) -> float:
    """A solver's median step time (ms) over its runs ``g``: the timing protocol's figure
    where it timed every one of these runs (:func:`protocol_figures`), else the median over the
    runs of the per-run median step time."""
    found = protocol_figures(g)
    if found is not None:
        return float(found["median"])
    return float(g.solve_median_ms.astype(float).median()) if len(g) else math.nan


def fastest_peer(t: pd.DataFrame) -> tuple[str, float] | None:
    """(label, median over its runs of the per-run median step time, ms) of the fastest
    peer on the paper scenarios' plain runs, or None without peers. The yardstick is a
    peer that succeeded in every one of those runs (one that fails some is fast at a
    problem it does not solve); only when none did, the fastest of all peers. Without the
    paper's scenarios, on :func:`common_runs`."""
    plain = common_runs(t)
    peers = {str(label): g for label, g in plain.groupby("solver_label") if is_peer(g)}
    if not peers:
        return None
    solved = {k: g for k, g in peers.items() if bool(run_success(g).all())}
    medians = {k: median_step_ms(g) for k, g in (solved or peers).items()}
    label = min(medians, key=lambda k: medians[k])
    return label, medians[label]


def agreement(t: pd.DataFrame) -> dict[str, float]:
    """Per solver label: the median over the common cases of the relative path-RMS gap to
    the reference solver's run of the same case, ``|rms - rms_ref| / rms_ref`` (inf where
    one of the two never converged, 0 for the reference). Empty without a reference."""
    ref = reference_label(t)
    plain = common_runs(t)
    if ref is None or plain.empty:
        return {}
    base = plain[plain.solver_label == ref].set_index(CASE_KEYS).path_rms_m.astype(float)
    out: dict[str, float] = {}
    for label, g in plain.groupby("solver_label"):
        mine = g.set_index(CASE_KEYS).path_rms_m.astype(float)
        theirs = base.reindex(mine.index)
        gaps = ((mine - theirs).abs() / theirs).to_numpy(float)
        gaps = np.where(np.isnan(gaps) & theirs.notna().to_numpy(), math.inf, gaps)
        gaps = gaps[~np.isnan(gaps)]
        out[str(label)] = float(np.median(gaps)) if gaps.size else math.nan
    out[ref] = 0.0
    return out


def _success_rate(g: pd.DataFrame) -> float:
    """Share of runs that succeeded (converged and moving along the path, no bound
    violated, never diverged; no timing in it)."""
    return float(g.success.to_numpy(bool).mean()) if len(g) else math.nan


def core_ms(g: pd.DataFrame) -> float:
    """The solver's own core time per step (ms; nan where the solver reports none): the
    timing protocol's figure where it timed every one of these runs, else the median over the
    runs."""
    found = protocol_figures(g)
    if found is not None:
        return float(found["core"])
    column = "core_median_ms" if "core_median_ms" in g else "core_time_median_ms"
    values = g[column].astype(float).dropna() if column in g else pd.Series(dtype=float)
    return float(values.median()) if len(values) else math.nan


def worst_ms(g: pd.DataFrame, column: str) -> float:
    """The worst run's ``solve_p99_ms`` or ``solve_max_ms`` (ms): the timing protocol's
    figure where it timed every one of these runs (p99: the worst run's, each run's the
    median over the passes; max: the worst step of all passes, as its table), else the
    largest over the runs."""
    found = protocol_figures(g)
    if found is not None:
        return float(found["p99" if column == "solve_p99_ms" else "max"])
    return _max(g, column)


def _max(g: pd.DataFrame, column: str) -> float:
    values = g[column].astype(float).dropna() if column in g else pd.Series(dtype=float)
    return float(values.max()) if len(values) else math.nan


def yardstick(t: pd.DataFrame) -> str | None:
    """The label of :func:`fastest_peer` (None without peers)."""
    peer = fastest_peer(t)
    return peer[0] if peer else None


def leaderboard_points(t: pd.DataFrame) -> list[dict[str, Any]]:
    """One record per solver over the common runs, fastest first: label, role, family,
    runs, success rate, median step (ms: :func:`median_step_ms`, the protocol's with its
    passes' range ``lo_ms``, ``hi_ms`` where it timed the runs, ``protocol``), the worst
    run's p99 and max (ms, :func:`worst_ms`), ratio to the fastest peer
    (:func:`peer_ratio`: the protocol's median of per-pass ratios where it timed both),
    each pass's median (``passes``, empty where the protocol did not time the runs), path
    RMS (mm) and speed RMS (m/s) medians, failed solves, and the agreement gap to the
    reference."""
    plain = common_runs(t)
    peer = fastest_peer(t)
    peer_runs = plain[plain.solver_label == peer[0]] if peer else plain.iloc[0:0]
    peer_timed = protocol_figures(peer_runs)
    peer_core = core_ms(peer_runs) if peer else math.nan
    gaps = agreement(t)
    points = []
    for label, g in plain.groupby("solver_label"):
        timed = protocol_figures(g)  # once per solver: the figures below derive from it
        median = float(timed["median"]) if timed else median_step_ms(g)
        core = float(timed["core"]) if timed else core_ms(g)
        ratio = _ratio_to_peer(timed, peer_timed, median, peer) if peer else math.nan
        points.append({
            "protocol": timed is not None,
            "lo_ms": timed["lo"] if timed else math.nan,
            "hi_ms": timed["hi"] if timed else math.nan,
            "label": str(label), "role": role(g), "family": family_of(g), "runs": len(g),
            "success": _success_rate(g), "median_ms": median,
            "p99_ms": float(timed["p99"]) if timed else worst_ms(g, "solve_p99_ms"),
            "max_ms": float(timed["max"]) if timed else worst_ms(g, "solve_max_ms"),
            "vs_peer": ratio, "passes": timed["passes"] if timed else {},
            "core_ms": core, "core_vs_peer": core / peer_core,
            "path_rms_mm": float(g.path_rms_m.astype(float).median()) * 1e3,
            "speed_rms": float(g.speed_rms.astype(float).median()),
            "failures": int(g.failures.fillna(0).sum()),
            "gap": gaps.get(str(label), math.nan), "realtime": declared(g, "solver_realtime"),
        })  # fmt: skip
    return sorted(points, key=lambda p: (math.isnan(p["median_ms"]), p["median_ms"]))
