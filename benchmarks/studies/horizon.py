"""Solve time against the horizon N: closed-loop runs at N in {10, 20, 40, 80} per solver.

For each solver and N, one scenario (the paper's by default; ``--scenario`` another, e.g.
a named vehicle's ``vehicle-NAME``; logistic beta = 1) runs ``steps`` sampling
periods (:data:`STEPS` by default); the median warm-started solve time is recorded with the
iterations and failures. The log-log slope of median time against N is fitted by least
squares over the N measured.

Every point is set up first on a local process pool, the largest N first (their set-up,
mostly gcc compiling the solver's generated C, is the longest), so that compiles overlap
with each other. Then the points are timed under the timing protocol
(:mod:`benchmarks.studies.timing`): one process pinned to one CPU sets every point up
again (from the compile cache), runs a discarded warm-up, then passes of every point's
closed loop, the solvers interleaved; the figures are CPU time, medians over the passes,
with the wall time beside them, and each pass's decisions are checked against the first
run's. Some
variants stop short of N = 80 because building their generated code there costs more than
the point tells (``configs/studies/horizon.toml`` gives the lines and each reason; the report
prints them).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import multiprocessing
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.harness.closed_loop import run_closed_loop
from benchmarks.harness.environment import usable_cores
from benchmarks.harness.io import write_csv
from benchmarks.harness.suite_config import CONFIG_DIR
from benchmarks.policies.policy_spec import PolicySpec
from benchmarks.studies.contract import Study
from benchmarks.studies.timing import PASSES, TimedCase, run_timing
from formulations.problem import Problem, build_problem
from formulations.scenario import Scenario, load_scenario
from formulations.toml_files import read_toml
from solvers.base import Solver
from solvers.reference import SolverRef
from solvers.registry import check_solver_name, make_solver

HORIZON_CSV = "horizon.csv"
"""The study's rows, one per solver and horizon N."""

STEPS = 60
"""Closed-loop steps per point: 6 s from the paper's start, the approach to the path and 5 s
of following it, so that the median is a step of path following and the approach's steps
are in the p95 (docs/scores.md, Horizon study, says why and what fewer steps measure)."""
HorizonSolver = tuple[SolverRef, int | None]
"""(the solver with its options, largest N measured or None for every N)."""
LINES = CONFIG_DIR / "studies" / "horizon.toml"
POLICY = PolicySpec.of_value("logistic", 1.0)
"""The weight policy of every point."""
"""The study's lines: each solver spec with the largest N it runs at and why."""


@dataclass(frozen=True)
class HorizonLines:
    """The study's horizons and lines, and why a line stops short of the longest N (by
    solver label: the report prints these)."""

    horizons: tuple[int, ...]
    solvers: tuple[HorizonSolver, ...]
    trimmed: dict[str, str]


@cache
def horizon_lines(path: Path = LINES) -> HorizonLines:
    """The lines of the study's config file, every solver spec validated."""
    doc = read_toml(path, "horizon config", path.name)
    solvers, trimmed = [], {}
    for entry in doc.get("lines", []):
        ref = SolverRef.parse(str(entry.get("solver", "")), f"{path.name}: lines")
        largest = entry.get("largest_n")
        solvers.append((ref, None if largest is None else int(largest)))
        if largest is not None:
            trimmed[ref.label] = str(entry.get("why", ""))
    return HorizonLines(tuple(int(n) for n in doc["horizons"]), tuple(solvers), trimmed)


def loglog_slope(n: np.ndarray, t: np.ndarray) -> float:
    """Least-squares slope of log t against log n (nan with fewer than two points)."""
    ok = np.isfinite(t) & (t > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(n[ok]), np.log(t[ok]), 1)[0])


def horizon_scenario(N: int, scenario: str = "paper") -> Scenario:
    """The study's scenario at horizon ``N``: the named ``scenario``, ``N`` stages."""
    return dataclasses.replace(load_scenario(scenario), horizon=N)


def _set_up(name: str, options: dict[str, Any], N: int, scenario: str = "paper"
            ) -> tuple[Problem, Solver, float]:  # fmt: skip
    """The study's problem at horizon ``N``, the solver set up on it, and its set-up time (s,
    compiles included)."""
    problem = build_problem(horizon_scenario(N, scenario).spec)
    tic = time.perf_counter()
    solver = make_solver(name, problem, **options)
    return problem, solver, time.perf_counter() - tic


def _declarations(name: str) -> dict[str, Any]:
    spec = check_solver_name(name)
    return {"solver_peer": spec.peer, "solver_reference": spec.reference,
            "solver_family": spec.family, "solver_realtime": spec.realtime}  # fmt: skip


def horizon_point(name: str, options: dict[str, Any], N: int, steps: int) -> dict[str, Any]:
    """One closed-loop run of the paper scenario at horizon ``N``: its warm-started median
    and p95 solve time (ms), set-up time (s, compiles included), iterations and failures,
    with the solver's registry declarations."""
    problem, solver, setup_s = _set_up(name, options, N)
    log = run_closed_loop(problem, horizon_scenario(N).experiment, solver, POLICY.build(),
                          steps=steps)  # fmt: skip
    warm = log.solve_time_s[1:] * 1e3
    return {"solver": SolverRef(name, options).label, "solver_name": name, "N": N,
            "steps": steps, "median_ms": float(np.median(warm)),
            "p95_ms": float(np.percentile(warm, 95)),
            "setup_s": setup_s, "iterations_median": float(np.median(log.iterations[1:])),
            "failures": log.failures, **_declarations(name)}  # fmt: skip


def horizon_points(solvers: Sequence[HorizonSolver], horizons: tuple[int, ...],
                   steps: int, scenario: str = "paper") -> list[tuple[Any, ...]]:  # fmt: skip
    """Every (name, options, N, steps, scenario) of the study, the largest N first (the
    longest set-ups)."""
    points = [(ref.name, dict(ref.options), n, steps, scenario) for ref, largest in solvers
              for n in horizons if largest is None or n <= largest]  # fmt: skip
    return sorted(points, key=lambda p: -p[2])


def set_up_point(name: str, options: dict[str, Any], N: int, steps: int,
                 scenario: str = "paper") -> float:  # fmt: skip
    """Set the point's solver up once, untimed (gcc compiles what it needs into the
    cache); its set-up time, s."""
    return _set_up(name, options, N, scenario)[2]


def _compile_points(points: list[tuple[Any, ...]], workers: int) -> list[float]:
    """Set every point up once (gcc fills the compile cache), on ``workers`` processes;
    their set-up times, s."""
    if workers <= 1 or len(points) <= 1:
        return [set_up_point(*p) for p in points]
    ctx = multiprocessing.get_context("spawn")
    columns = list(zip(*points, strict=True))
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        return list(pool.map(set_up_point, *columns))


def _timed_point(name: str, options: dict[str, Any], N: int, steps: int,
                 scenario: str = "paper") -> TimedCase:  # fmt: skip
    problem, solver, _ = _set_up(name, options, N, scenario)
    label = SolverRef(name, options).label
    return TimedCase(label, f"{label}/N={N}", problem,
                     horizon_scenario(N, scenario).experiment, solver, POLICY.build, 0,
                     steps)  # fmt: skip


def _run_points(points: list[tuple[Any, ...]], workers: int, passes: int,
                cpu: int | None) -> list[dict[str, Any]]:  # fmt: skip
    """The points' rows: compiled on ``workers`` processes, then timed under the timing
    protocol in this process (pinned to ``cpu`` while it times), ``passes`` passes."""
    setups = _compile_points(points, workers)
    cases = [_timed_point(*p) for p in points]
    rows, _ = run_timing(cases, passes=passes, cpu=cpu)
    out = []
    for (name, _, N, steps, scenario), case, setup in zip(points, cases, setups, strict=True):
        mine = rows[rows.key == case.key]
        out.append({
            "solver": case.label, "solver_name": name, "scenario": scenario, "N": N,
            "steps": steps,
            "median_ms": float(mine.median_ms.median()),
            "median_lo_ms": float(mine.median_ms.min()),
            "median_hi_ms": float(mine.median_ms.max()),
            "p95_ms": float(mine.p95_ms.median()),
            "wall_median_ms": float(mine.wall_median_ms.median()),
            "core_median_ms": float(mine.core_median_ms.median()),
            "setup_s": setup, "iterations_median": float(mine.iterations_median.iloc[0]),
            "failures": int(mine.failures.iloc[0]), "passes": len(mine),
            "replay_equal": bool(mine.replay_equal.all()), **_declarations(name),
        })  # fmt: skip
    return out


def horizon_study(
    out: Path, steps: int = STEPS, horizons: tuple[int, ...] | None = None,
    solvers: Sequence[HorizonSolver] | None = None, workers: int | None = None,
    passes: int = PASSES, cpu: int | None = None, scenario: str = "paper",
) -> pd.DataFrame:  # fmt: skip
    """Run the study on the named ``scenario`` at the ``horizons`` (stages), compiling on
    ``workers`` processes (default: the number of cores) and timing ``passes`` passes on
    ``cpu``, write ``out``/horizon.csv, return the table (one row per solver line and N).
    ``solvers``: the lines of the study; both default to :func:`horizon_lines`'s."""
    lines = horizon_lines()
    points = horizon_points(lines.solvers if solvers is None else solvers,
                            lines.horizons if horizons is None else horizons, steps,
                            scenario)  # fmt: skip
    rows = _run_points(points, workers or usable_cores(), passes, cpu)
    table = pd.DataFrame(rows).sort_values(["solver", "N"], kind="stable")
    slopes = {s: loglog_slope(g.N.to_numpy(float), g.median_ms.to_numpy())
              for s, g in table.groupby("solver")}  # fmt: skip
    table["loglog_slope"] = table.solver.map(slopes)
    write_csv(out / HORIZON_CSV, table)
    return table


def horizon_setups() -> list[Any]:
    """The set-ups of the study's points (its default lines), for ``bench`` to compile
    ahead."""
    from benchmarks.studies.compile_ahead import SolverSetup
    from solvers.reference import SolverRef

    lines = horizon_lines()
    points = horizon_points(lines.solvers, lines.horizons, 1)
    return [SolverSetup(SolverRef(name, options), horizon_scenario(n))
            for name, options, n, _, _ in points]  # fmt: skip


STUDIES = (
    Study("horizon", "horizon", "solve time against the horizon N",
          lambda d: (("horizon", "--out", d),), (HORIZON_CSV,), order=40,
          setups=horizon_setups),
)  # fmt: skip
