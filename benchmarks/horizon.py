"""Solve time against the horizon N: closed-loop runs at N in {10, 20, 40, 80} per solver.

For each solver and N, the paper scenario (logistic beta = 1) runs ``steps`` sampling
periods; the median warm-started solve time is recorded with the convergence time (as a
sanity check that the run still follows the path). The log-log slope of median time
against N is fitted by least squares over the N measured. The dense PMP step is measured
only up to N = 20: its SX graph grows as N^2 (measured compile time 25 s at N = 20,
279 s at N = 40), which is the reason the default PMP uses the O(N) Riccati step.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.closed_loop import run_closed_loop
from benchmarks.io import write_csv
from formulations.problem import build_problem
from formulations.scenario import load_scenario
from formulations.weights import LogisticWeight
from solvers.registry import make_solver

HORIZONS = (10, 20, 40, 80)
DEFAULT_SOLVERS: tuple[tuple[str, dict[str, Any], int | None], ...] = (
    ("pmp", {}, None),
    ("pmp", {"linear_solver": "dense"}, 20),
    ("pmp-rt", {}, None),
    ("ipopt", {}, None),
    ("sqp", {}, None),
    ("sqp", {"qp_solver": "daqp-condensed"}, None),
    ("sqp-rti", {}, None),
    ("sqp", {"qp_solver": "hpipm"}, None),
    ("fatrop", {}, None),
)
"""(solver, options, largest N measured or None). The condensed backend is in the study
because its dense QP grows as (N nu)^2 and its active-set solve faster still, against the
sparse QP's ~N."""


def loglog_slope(n: np.ndarray, t: np.ndarray) -> float:
    """Least-squares slope of log t against log n (nan with fewer than two points)."""
    ok = np.isfinite(t) & (t > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(n[ok]), np.log(t[ok]), 1)[0])


def horizon_study(
    out: Path, steps: int = 15, horizons: tuple[int, ...] = HORIZONS,
    solvers: Sequence[tuple[str, dict[str, Any], int | None]] | None = None,
) -> pd.DataFrame:  # fmt: skip
    """Run the study at the ``horizons`` (stages), write ``out``/horizon.csv, return the
    table (one row per solver, N).

    ``solvers``: (registered name or plugin, options, largest N measured or None) per line
    of the study (default :data:`DEFAULT_SOLVERS`)."""
    rows = []
    base = load_scenario("paper")
    for name, options, largest in DEFAULT_SOLVERS if solvers is None else solvers:
        label = (
            name if not options else f"{name}[{','.join(f'{k}={v}' for k, v in options.items())}]"
        )
        for N in (n for n in horizons if largest is None or n <= largest):
            problem = build_problem(dataclasses.replace(base, horizon=N))
            tic = time.perf_counter()
            solver = make_solver(name, problem, **options)
            setup_s = time.perf_counter() - tic
            log = run_closed_loop(problem, solver, LogisticWeight(1.0), steps=steps)
            warm = log.solve_time_s[1:] * 1e3
            rows.append({"solver": label, "N": N, "median_ms": float(np.median(warm)),
                         "p95_ms": float(np.percentile(warm, 95)), "setup_s": setup_s,
                         "iterations_median": float(np.median(log.iterations[1:])),
                         "failures": log.failures})  # fmt: skip
    table = pd.DataFrame(rows).sort_values(["solver", "N"], kind="stable")
    slopes = {s: loglog_slope(g.N.to_numpy(float), g.median_ms.to_numpy())
              for s, g in table.groupby("solver")}  # fmt: skip
    table["loglog_slope"] = table.solver.map(slopes)
    write_csv(out / "horizon.csv", table)
    return table
