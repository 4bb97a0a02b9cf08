"""The multi-start at a stored study's first states: which local minima the open-loop
problem at t = 0 has, for every scenario and fixed or logistic weighting the study ran.

At t = 0 every solver of a case solves the same problem from the scenario's initial
state; where the converged solvers return different costs, this tells whether those are
certified local minima and which is the cheapest found. It is the certified set's
multi-start (:mod:`benchmarks.studies.certified_set`): IPOPT at ``tol = 1e-10`` from the
cold start every solver gets, from that start moved inside the bounds and from seeded
random input sequences; every converged answer polished and certified (KKT residual,
active set, reduced Hessian, :mod:`benchmarks.studies.certificates`); distinct certified
points are the minima, the cheapest marked global (among those found).

Left out, and named in the result: scenarios with measurement noise (the measured first
state is the seed's draw, not stored) and with the controller's current estimate (its
model carries the estimate as a parameter). Writes ``DIR/first_state_minima.csv``, one
row per minimum found; the report reads it beside the runs' first costs. A study of
``make bench`` (after the suites) with its own sub-command, ``python -m benchmarks minima``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.harness.io import write_csv
from benchmarks.harness.store import RESULTS_CSV, load_results, stored_scenario
from benchmarks.policies.policy_spec import PolicySpec
from benchmarks.studies.certificates import Certifier
from benchmarks.studies.certified_set import (
    MINIMA_SEED,
    Plan,
    reference_minima,
    starting_points,
)
from benchmarks.studies.contract import Command, Study, positive_int
from formulations.errors import ConfigError
from formulations.problem import build_problem
from formulations.scenario import Scenario
from formulations.weights import WeightPolicy
from solvers.peers.ipopt_casadi import IpoptSolver

FIRST_MINIMA_CSV = "first_state_minima.csv"
"""The multi-start at the study's first states."""

COLUMNS = ["scenario", "weighting", "alpha", "minimum", "cost", "is_global", "reached",
           "starts", "converged", "saddles", "skipped"]  # fmt: skip
SEED = MINIMA_SEED
"""The random starts' seed (with the case's index)."""


def _weighting(row: Any) -> tuple[str, WeightPolicy] | None:
    """(label as the report writes it, policy) of a fixed or logistic run, else None."""
    for kind, option in (("fixed", "alpha"), ("logistic", "beta")):
        value = float(getattr(row, option))
        if row.policy == kind and np.isfinite(value):
            return f"{kind} {value:g}", PolicySpec.of_value(kind, value).build_weight()
    return None


def first_cases(root: Path) -> list[tuple[Scenario, str, WeightPolicy]]:
    """(scenario, weighting label, policy) of every nominal fixed or logistic case stored
    in ``root``, each once, in the table's order."""
    table = load_results(root)
    cases: dict[tuple[str, str], tuple[Scenario, str, WeightPolicy]] = {}
    for _, row in table.iterrows():
        offset = row.get("initial_offset_m")
        if (isinstance(offset, float) and offset > 0) or row.get("initial_heading") == "any":
            continue  # a Monte-Carlo draw: its first state is the seed's
        weighting = _weighting(row)
        if weighting is None or row.get("status") == "error":
            continue
        key = (str(row["scenario"]), weighting[0])
        if key not in cases:
            cases[key] = (stored_scenario(root, row), *weighting)
    return list(cases.values())


def _skip_reason(scenario: Scenario) -> str:
    if any(scenario.plant.noise_std):
        return "measurement noise: the measured first state is not stored"
    if scenario.estimate_current:
        return "the controller's current estimate is a parameter of its model"
    return ""


def first_state_minima(root: Path, random_starts: int = 30,
                       progress: Callable[[str], None] | None = None) -> pd.DataFrame:  # fmt: skip
    """The minima found at the first state of every case of :func:`first_cases`: one row
    per minimum (``minimum`` 0 the cheapest, ``reached`` how many starts reached it, and
    per case the starts, converged starts and saddle points), or one row with ``skipped``
    saying why a case was left out."""
    plan = replace(Plan(), random_starts=random_starts)
    rows: list[dict[str, Any]] = []
    built: dict[str, tuple[Any, Certifier, IpoptSolver]] = {}
    for index, (scenario, label, policy) in enumerate(first_cases(root)):
        base = {"scenario": scenario.name, "weighting": label}
        reason = _skip_reason(scenario)
        if reason:
            rows.append({**base, "skipped": reason})
            continue
        tic = time.perf_counter()
        if scenario.name not in built:
            problem = build_problem(scenario)
            reference = IpoptSolver(tol=plan.reference_tol, max_iter=1000)
            reference.setup(problem)
            built[scenario.name] = (problem, Certifier(problem), reference)
        problem, certifier, reference = built[scenario.name]
        xi = problem.wrap_heading(np.asarray(scenario.initial_state, float))
        alpha = float(policy.alpha(problem, xi))
        rng = np.random.default_rng([SEED, index])
        starts = starting_points(problem, xi, rng, plan)
        minima, converged, saddles = reference_minima(problem, certifier, reference, xi,
                                                      alpha, starts)  # fmt: skip
        for k, m in enumerate(minima):
            rows.append({**base, "alpha": alpha, "minimum": k, "cost": m.certificate.cost,
                         "is_global": m.is_global, "reached": m.starts, "starts": len(starts),
                         "converged": converged, "saddles": saddles, "skipped": ""})  # fmt: skip
        if not minima:
            rows.append({**base, "alpha": alpha, "starts": len(starts), "converged": converged,
                         "saddles": saddles,
                         "skipped": "no start reached a certified minimum"})  # fmt: skip
        if progress is not None:
            progress(f"{scenario.name} / {label}: alpha {alpha:.4f}, {len(minima)} minima, "
                     f"{converged}/{len(starts)} starts converged "
                     f"({time.perf_counter() - tic:.1f} s)")  # fmt: skip
    return pd.DataFrame(rows, columns=COLUMNS)


EXAMPLES = """
examples:
  # the local minima at the first state of every case the suites in reports/out ran
  python -m benchmarks minima --out reports/out
  # fewer random starts per case (the certified set's 30 by default)
  python -m benchmarks minima --starts 8 --out out/quick
"""


def _add_arguments(minima: argparse.ArgumentParser) -> None:
    minima.add_argument("--starts", type=positive_int, default=30,
                        help="seeded random starts per case, beside the two cold starts "
                        "(default 30, the certified set's)")  # fmt: skip
    minima.add_argument("--out", required=True, type=Path,
                        help="a suite's results folder: its cases are read, the minima "
                        "written there for the report")  # fmt: skip


def _main(args: argparse.Namespace) -> int:
    if not (args.out / RESULTS_CSV).is_file():
        raise ConfigError(f"out: {args.out} holds no suite results (no {RESULTS_CSV}): run "
                          "the suite there first")  # fmt: skip
    tic = time.perf_counter()
    found = first_state_minima(args.out, args.starts,
                               lambda line: print(f"  {line}", file=sys.stderr))  # fmt: skip
    write_csv(args.out / FIRST_MINIMA_CSV, found)
    cases = found.groupby(["scenario", "weighting"])
    several = int((cases.minimum.max() > 0).sum())
    print(f"wrote {args.out / FIRST_MINIMA_CSV}: {cases.ngroups} cases ({several} with several "
          f"local minima), {time.perf_counter() - tic:.0f} s", file=sys.stderr)  # fmt: skip
    return 0


STUDIES = (
    Study("minima", "local minima at the first states",
          "the certified multi-start at the first state of every fixed and logistic case of "
          "the suites (which local minimum each converged solver reached, in the report)",
          lambda d: (("minima", "--out", d),), (FIRST_MINIMA_CSV,), alone=False, order=55,
          command=Command("the certified multi-start at a stored study's first states -> "
                          "DIR/first_state_minima.csv", EXAMPLES, _add_arguments, _main)),
)  # fmt: skip
