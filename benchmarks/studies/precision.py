"""Work-precision: each solver's accuracy knob swept over the certified set.

A solver declares its knob (``SolverSpec.accuracy_option`` and ``accuracy_sweep``, or a
plugin's class attributes of the same names); at every point of the sweep every certified
instance is solved once from a cold start, timed, and its error measured against the
certified minimum nearest to the answer (in the range-scaled inputs: a local solver that
lands on a local minimum is measured against that one): the cost gap
``|f - f*| / max(|f*|, 1)`` and the first-input error ``max_j |w_0j - w*_0j| / range_j``.
Per point: the median solve time against the median and the maximum error, the standard
axes of a work-precision diagram (e.g. Hairer and Wanner's for ODE solvers).
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.studies.certified_set import CertifiedSet, Instance
from benchmarks.studies.contract import Study
from formulations.problem import Problem
from solvers.base import Solver
from solvers.reference import SolverRef
from solvers.registry import check_solver_name, make_solver

PRECISION_CSV = "precision.csv"
PRECISION_INSTANCES_CSV = "precision_instances.csv"


def nearest_minimum_errors(problem: Problem, inst: Instance, x: np.ndarray
                           ) -> tuple[float, float, int]:  # fmt: skip
    """(signed cost gap, first-input error, index of the minimum) of ``x`` (N, 4) against
    the certified minimum nearest to it in range-scaled inputs."""
    width = problem.ub - problem.lb
    distances = [float(np.max(np.abs(x - m.x) / width)) for m in inst.minima]
    i = int(np.argmin(distances))
    m = inst.minima[i]
    cost = problem.evaluate(inst.state, x, inst.alpha)[0]
    gap = (cost - m.certificate.cost) / max(abs(m.certificate.cost), 1.0)
    return gap, float(np.max(np.abs(x[0] - m.x[0]) / width)), i


def point_label(option: str, point: dict[str, float]) -> str:
    """``tol=1e-06`` or, for a point setting several keywords, ``gamma=0.001,step_tol=1e-08``
    (the knob first)."""
    keys = [option, *sorted(k for k in point if k != option)]
    return ",".join(f"{k}={point[k]:g}" for k in keys if k in point)


def _warm_up(solvers: dict[str, Solver], instances: list[Instance]) -> None:
    """One discarded cold solve per solver (its first in the process is slower: lazy
    loading, cold caches), as the timing protocol's warm-up."""
    for scenario, solver in solvers.items():
        first = next((i for i in instances if i.scenario == scenario), None)
        if first is not None:
            solver.reset()
            with contextlib.suppress(Exception):  # the timed solve records any failure
                solver.solve(first.state, first.alpha, None)


def _solve_all(solvers: dict[str, Solver], instances: list[Instance],
               problems: dict[str, Problem]) -> list[dict[str, Any]]:  # fmt: skip
    """Every instance solved once from a cold start, after a warm-up; ``time_ms`` is the
    solve's CPU time (the process's: robust to the other worker beside it, as the timing
    protocol's), ``wall_ms`` its wall time."""
    _warm_up(solvers, instances)
    rows = []
    for inst in instances:
        solver = solvers[inst.scenario]
        solver.reset()
        cpu = time.process_time()
        tic = time.perf_counter()
        try:
            result = solver.solve(inst.state, inst.alpha, None)
        except Exception:  # a crash is a failed point, measured as such
            rows.append({"id": inst.id, "time_ms": (time.process_time() - cpu) * 1e3,
                         "wall_ms": (time.perf_counter() - tic) * 1e3,
                         "status": "failed", "iterations": 0, "cost_gap": math.nan,
                         "first_input_err": math.nan, "minimum": -1})  # fmt: skip
            continue
        wall = time.perf_counter() - tic
        elapsed = time.process_time() - cpu
        x = np.asarray(result.x, dtype=float)
        problem = problems[inst.scenario]
        if x.shape == (problem.N, problem.nu) and np.all(np.isfinite(x)):
            gap, first, i = nearest_minimum_errors(problem, inst, x)
        else:
            gap, first, i = math.nan, math.nan, -1
        rows.append({"id": inst.id, "time_ms": elapsed * 1e3, "wall_ms": wall * 1e3,
                     "status": result.status.value,
                     "iterations": result.nit, "cost_gap": gap, "first_input_err": first,
                     "minimum": i})  # fmt: skip
    return rows


def sweep(name: str, options: dict[str, Any], cset: CertifiedSet, instances: list[Instance]
          ) -> pd.DataFrame:  # fmt: skip
    """One row per (sweep point, instance) of the solver ``name`` with base ``options``
    (empty if it declares no accuracy knob)."""
    spec = check_solver_name(name)
    points = spec.accuracy_points()
    if not points or spec.accuracy_option is None:
        return pd.DataFrame()
    problems = cset.problems()
    label = SolverRef(name, options).label
    frames = []
    for order, point in enumerate(points):
        opts = {**options, **point}
        scenarios = sorted({i.scenario for i in instances})
        solvers = {s: make_solver(name, problems[s], **opts) for s in scenarios}
        rows = pd.DataFrame(_solve_all(solvers, instances, problems))
        rows.insert(0, "solver", label)
        rows.insert(1, "accuracy_option", spec.accuracy_option)
        rows.insert(2, "accuracy_value", float(point[spec.accuracy_option]))
        rows.insert(3, "point", point_label(spec.accuracy_option, point))
        rows.insert(4, "order", order)
        rows["settings"] = json.dumps(point, sort_keys=True)
        frames.append(rows)
    return pd.concat(frames, ignore_index=True)


def summarise(rows: pd.DataFrame) -> pd.DataFrame:
    """Per solver and sweep point: median time, median and maximum errors, failures."""
    out = []
    for (solver, order), g in rows.groupby(["solver", "order"], sort=True):
        gap = g.cost_gap.abs()
        out.append({
            "solver": solver, "accuracy_option": g.accuracy_option.iloc[0],
            "accuracy_value": g.accuracy_value.iloc[0], "point": g.point.iloc[0],
            "order": order, "instances": len(g),
            "not_success": int((g.status != "success").sum()),
            "time_median_ms": float(g.time_ms.median()),
            "cost_gap_median": float(gap.median()), "cost_gap_max": float(gap.max()),
            "first_input_median": float(g.first_input_err.median()),
            "first_input_max": float(g.first_input_err.max()),
            "iterations_median": float(g.iterations.median()),
        })  # fmt: skip
    return pd.DataFrame(out)


STUDIES = (
    Study("precision", "precision",
          "each solver's accuracy knob swept over two instances of each class of the "
          "certified set, two solvers at a time",
          lambda d: (("precision", "--solvers", "registered", "--per-class", "2",
                      "--workers", "2", "--out", d),),
          (PRECISION_CSV, PRECISION_INSTANCES_CSV), order=90),
)  # fmt: skip
