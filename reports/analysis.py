"""The statistics the report renders, computed from the results table: the shifted
geometric means of the rankings, binomial intervals of success rates. Rendering (titles,
formats, order) stays in the report's table modules."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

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
    ok = t[t.status != "error"]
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
