"""The Pareto front of the two objectives at one state, traced by the weighted sum.

Sweep alpha upwards over ``[alpha_min, alpha_max]`` (logit-spaced: the front bends most
near both ends), cold-start the first point and warm-start every later one from the
previous (continuation at the same instant, no stage shift); recompute J1, J2 on the Euler
rollout of each returned input sequence; mark the points that no other point dominates.
For a global optimum at every alpha, J1 is non-increasing and J2 non-decreasing in alpha;
a point that breaks this is a local minimum, and the sweep says so rather than hiding it.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pandas as pd

from benchmarks.studies.contract import Argv, Study
from formulations.errors import ConfigError
from formulations.problem import Problem
from solvers.base import FloatArray, Solver, SolveResult

PARETO_DIR = "pareto"
"""One folder per scenario, each with :data:`PARETO_CSV` and :data:`PARETO_MARKS_CSV`."""
PARETO_CSV = "pareto.csv"
PARETO_MARKS_CSV = "marks.csv"

PARETO_COLUMNS = ["solver", "alpha", "J1", "J2", "cost", "status", "iterations",
                  "solve_time_s", "non_dominated"]  # fmt: skip


def alpha_grid(points: int, alpha_min: float = 0.01, alpha_max: float = 0.99) -> FloatArray:
    """``points`` weights, evenly spaced in logit(alpha), both ends included."""
    if not (isinstance(points, int) and points >= 2):
        raise ConfigError(f"points: need an integer >= 2, got {points!r}")
    if not (0.0 < alpha_min < alpha_max < 1.0):
        raise ConfigError(f"alpha range: need 0 < min < max < 1, got {alpha_min}, {alpha_max}")
    lo, hi = math.log(alpha_min / (1 - alpha_min)), math.log(alpha_max / (1 - alpha_max))
    return np.asarray(1.0 / (1.0 + np.exp(-np.linspace(lo, hi, points))))


def non_dominated(j1: FloatArray, j2: FloatArray) -> np.ndarray:
    """Mask of the points that no other point dominates (<= in both, < in one); NaN
    points are never non-dominated."""
    j1, j2 = np.asarray(j1, float), np.asarray(j2, float)
    finite = np.isfinite(j1) & np.isfinite(j2)
    keep = finite.copy()
    for i in np.flatnonzero(finite):
        others = finite.copy()
        others[i] = False
        dominated = (
            (j1[others] <= j1[i])
            & (j2[others] <= j2[i])
            & ((j1[others] < j1[i]) | (j2[others] < j2[i]))
        )
        keep[i] = not bool(np.any(dominated))
    return keep


def pareto_front(
    problem: Problem, solver: Solver, xi: FloatArray, alphas: FloatArray
) -> pd.DataFrame:
    """One row per alpha (ascending) with the objectives of the solver's solution there.

    A failed solve keeps its row (status, NaN objectives) and does not seed the next one.
    """
    xi = problem.wrap_heading(problem.augment(np.asarray(xi, dtype=float)))
    rows = []
    warm: SolveResult | None = None
    solver.reset()
    for alpha in np.sort(np.asarray(alphas, dtype=float)):
        tic = time.perf_counter()
        try:
            result: SolveResult | None = solver.solve(xi, float(alpha), warm, shift=False)
            status = result.status.value if result is not None else "failed"
        except Exception as exc:  # recorded, like any failed solve
            result, status = None, f"failed: {type(exc).__name__}"
        elapsed = time.perf_counter() - tic
        ok = result is not None and result.status.ok and bool(np.all(np.isfinite(result.x)))
        if ok:
            assert result is not None
            cost, j1, j2 = problem.evaluate(xi, result.x, float(alpha))
            warm = result
        else:
            cost = j1 = j2 = math.nan
        rows.append({
            "solver": solver.name, "alpha": float(alpha), "J1": j1, "J2": j2, "cost": cost,
            "status": status, "iterations": result.nit if result is not None else 0,
            "solve_time_s": elapsed,
        })  # fmt: skip
    table = pd.DataFrame(rows)
    table["non_dominated"] = non_dominated(table["J1"].to_numpy(), table["J2"].to_numpy())
    return table[PARETO_COLUMNS]


def monotonicity_breaks(front: pd.DataFrame, rtol: float = 1e-6) -> int:
    """Count of consecutive pairs where J1 rises or J2 falls with alpha (beyond ``rtol``):
    each is a local minimum somewhere on the sweep."""
    ok = front[np.isfinite(front["J1"]) & np.isfinite(front["J2"])].sort_values("alpha")
    j1, j2 = ok["J1"].to_numpy(), ok["J2"].to_numpy()
    up = np.diff(j1) > rtol * np.maximum(np.abs(j1[:-1]), 1.0)
    down = np.diff(j2) < -rtol * np.maximum(np.abs(j2[:-1]), 1.0)
    return int(np.sum(up | down))


MARKED_CONFIG = "default"
"""The suite config whose fixed and logistic weightings the fronts mark."""


def marked_parameters(config: str = MARKED_CONFIG) -> tuple[list[float], list[float]]:
    """(the fixed alphas, the logistic betas) of the suite config ``config``, ascending."""
    from benchmarks.harness.suite_config import load_suite_config

    cases = load_suite_config(config).cases

    def values(kind: str, option: str) -> list[float]:
        return sorted({v for c in cases if c.policy.kind == kind and (v := c.policy.get(option))})

    return values("fixed", "alpha"), values("logistic", "beta")


def marked_weights(problem: Problem, xi: FloatArray) -> list[tuple[str, float]]:
    """(label, alpha) of the default study's fixed weights and of its logistic choices at
    ``xi``."""
    from benchmarks.policies.policy_spec import PolicySpec

    alphas, betas = marked_parameters()
    xi = problem.wrap_heading(problem.augment(np.asarray(xi, dtype=float)))
    marks = [(f"fixed {a:g}", a) for a in alphas]
    marks += [(f"logistic beta={b:g}", PolicySpec.of_value("logistic", b).build_weight()
               .alpha(problem, xi)) for b in betas]  # fmt: skip
    return marks


def pareto_study(
    problem: Problem, solvers: dict[str, Solver], xi: FloatArray, points: int = 21
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(front of every solver, marked weights solved by every solver).

    The marks are solved cold (one OCP each, as ``solve`` does) so that they do not depend
    on the sweep's path through alpha.
    """
    grid = alpha_grid(points)
    fronts = [pareto_front(problem, s, xi, grid) for s in solvers.values()]
    marks = []
    xi_w = problem.wrap_heading(problem.augment(np.asarray(xi, dtype=float)))
    for name, solver in solvers.items():
        for label, alpha in marked_weights(problem, xi):
            solver.reset()
            result = solver.solve(xi_w, alpha, None)
            _, j1, j2 = problem.evaluate(xi_w, result.x, alpha)
            marks.append({"solver": name, "label": label, "alpha": alpha, "J1": j1, "J2": j2,
                          "status": result.status.value})  # fmt: skip
    return pd.concat(fronts, ignore_index=True), pd.DataFrame(marks)


def _pareto_argv(d: str) -> Argv:
    return tuple(
        ("pareto", "--solvers", "ipopt,pmp,sqp", "--scenario", scenario, "--out",
         f"{d}/{PARETO_DIR}/{scenario}")
        for scenario in ("paper", "paper-ff")
    )  # fmt: skip


STUDIES = (
    Study("pareto", "Pareto fronts", "the fronts at the initial states of paper and paper-ff",
          _pareto_argv, (f"{PARETO_DIR}/",), alone=False, order=60),
)  # fmt: skip
