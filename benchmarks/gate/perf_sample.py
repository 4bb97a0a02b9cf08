"""One timing sample of the performance gate, measured by the code of the tree it runs in.

``python -m benchmarks.gate.perf_sample --out FILE [--solvers A,B] [--passes P]`` runs every
quick-suite case of the gated solvers and writes, per solver label, its step time (s)
and the fastest calibration of the sample (JSON: ``{"figures": {LABEL: {"step_s": s,
"calibration_s": s}}}``).

A case's step time: the closed loop of the case (the harness's own
:func:`benchmarks.harness.closed_loop.run_closed_loop`, so the timed region is the harness's) is
run ``passes`` times with the same solver object, reset in between; the solves are
deterministic, so pass k repeats pass 1's sequence of states and warm starts. Each step
keeps its fastest pass (noise on a shared machine only ever adds time), and the case's
figure is the median over steps of those minima. A solver's figure is the median over its
cases. The perf gate (:mod:`benchmarks.gate.perf_check`) runs this module alternately in the
working tree and in the reference commit's tree, so both are measured on the same machine
under the same load; this module's command line is that contract, kept stable.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

PASSES = 3
"""Closed-loop passes per case; the per-step minimum over them is kept."""


def calibrate(repeats: int = 7) -> float:
    """Fastest of ``repeats`` timings (s) of a fixed workload: 4000 calls of a CasADi
    function and 400 Cholesky solves of a 40 x 40 matrix, in Python loops like the
    solvers'. The minimum, like every timing of the gate: noise only ever adds time."""
    import casadi as ca
    import scipy.linalg.lapack as lapack

    x = ca.SX.sym("x", 7)
    expr = x
    for _ in range(20):
        expr = ca.sin(expr) * 1.01 + ca.cos(expr[::-1]) * 0.5
    f = ca.Function("calibration", [x], [expr])
    rng = np.random.default_rng(0)
    M = rng.normal(size=(40, 40))
    A = M @ M.T + 40 * np.eye(40)
    b = rng.normal(size=40)
    xv = np.linspace(0, 1, 7)
    times = []
    for _ in range(repeats):
        tic = time.perf_counter()
        for _ in range(4000):
            f(xv)
        for _ in range(400):
            c, _ = lapack.dpotrf(A)
            lapack.dpotrs(c, b)
        times.append(time.perf_counter() - tic)
    return min(times)


def gated_cases(solvers: list[str] | None) -> list[Any]:
    """The quick suite's cases, restricted to ``solvers`` (registered names) if given."""
    from benchmarks.harness.suite_config import load_suite_config

    return [c for c in load_suite_config("quick").cases if solvers is None or c.solver in solvers]


@dataclasses.dataclass
class _Case:
    """A gated case set up once: its problem, solver and policy, and its fastest steps."""

    label: str
    problem: Any
    solver: Any
    case: Any
    fastest: np.ndarray | None = None


def _set_up(case: Any) -> _Case:
    from benchmarks.harness.cases import initial_state
    from formulations.problem import build_problem
    from formulations.scenario import scenario_from_mapping
    from solvers.registry import make_solver

    scenario = scenario_from_mapping(case.resolved_scenario)
    scenario = dataclasses.replace(scenario, initial_state=initial_state(case, scenario))
    problem = build_problem(scenario)
    solver = make_solver(case.solver, problem, **case.solver_options)
    return _Case(case.solver_label(), problem, solver, case)


def _one_pass(c: _Case) -> None:
    """Run the case's closed loop once more and keep each step's fastest solve (s)."""
    from benchmarks.harness.closed_loop import run_closed_loop

    c.solver.reset()
    log = run_closed_loop(c.problem, c.solver, c.case.policy(), steps=c.case.steps,
                          seed=c.case.seed)  # fmt: skip
    times = np.asarray(log.solve_time_s, dtype=float)
    c.fastest = times if c.fastest is None else np.minimum(c.fastest[: times.size], times)


def sample(solvers: list[str] | None, passes: int = PASSES) -> dict[str, dict[str, float]]:
    """Per gated solver label: ``step_s`` (median over its cases of the median over steps
    of each step's fastest solve over ``passes`` round-robin passes) and ``calibration_s``
    (the fastest calibration of the sample); passes go round robin over the cases, so a
    burst of load spoils one pass of a case, not all of them."""
    cases = [_set_up(case) for case in gated_cases(solvers)]
    calibration = calibrate(repeats=3)
    for _ in range(passes):
        for c in cases:
            _one_pass(c)
        calibration = min(calibration, calibrate(repeats=2))
    steps: dict[str, list[float]] = {}
    for c in cases:
        assert c.fastest is not None
        steps.setdefault(c.label, []).append(float(np.median(c.fastest)))
    return {label: {"step_s": float(np.median(v)), "calibration_s": calibration}
            for label, v in steps.items()}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.gate.perf_sample",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    parser.add_argument("--solvers", default="", help="comma-separated registered names")
    parser.add_argument("--passes", type=int, default=PASSES, help="closed loops per case")
    args = parser.parse_args(argv)
    from benchmarks.gate.mutations import apply_mutations

    apply_mutations()
    solvers = [s for s in args.solvers.split(",") if s] or None
    figures = sample(solvers, max(1, args.passes))
    args.out.write_text(json.dumps({"figures": figures}, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
