"""What the performance gate times: its calibration workload and its timing units.

A *unit* is one gated timing figure with a ``one_pass()`` that times it once more and
returns this pass's value (s):

- ``suite:LABEL`` (:class:`SuiteUnit`): every quick-suite case of the solver label, its
  closed loop run once (the harness's own
  :func:`benchmarks.harness.closed_loop.run_closed_loop`, so the timed region is the
  harness's), the solver reset first; the pass's value is the median over the cases of
  the median step time. The solves are deterministic, so every pass repeats the same
  sequence of states and warm starts.
- ``micro:NAME`` (:class:`MicroUnit`): a ``1 / MICRO_SHARE`` share of the rounds of the
  micro-benchmark NAME of :mod:`benchmarks.gate.micro.cases`; the pass's value is its
  fastest round.

The paired gate (:mod:`benchmarks.gate.perf_paired`) runs the units of two trees in two
worker processes (:mod:`benchmarks.gate.perf_worker`), pass for pass in turn, and compares
back-to-back passes; the stored-ratio fallback keeps a unit's fastest pass
(:func:`fastest_passes`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Protocol

import numpy as np

MICRO_SHARE = 10
"""A micro unit's pass runs this fraction of the benchmark's rounds (at least one)."""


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


class Unit(Protocol):
    """One timing figure of the gate."""

    name: str

    def one_pass(self) -> float:
        """Time the figure once more; this pass's value (s)."""
        ...


@dataclasses.dataclass
class _SuiteCase:
    problem: Any
    experiment: Any
    solver: Any
    case: Any


def _set_up(case: Any) -> _SuiteCase:
    from benchmarks.harness.cases import case_scenario
    from formulations.problem import build_problem
    from solvers.registry import make_solver

    scenario = case_scenario(case)
    problem = build_problem(scenario.spec)
    solver = make_solver(case.solver, problem, **case.solver_options)
    return _SuiteCase(problem, scenario.experiment, solver, case)


@dataclasses.dataclass
class SuiteUnit:
    """``suite:LABEL``: the closed loops of the label's quick-suite cases."""

    name: str
    cases: list[_SuiteCase]

    def one_pass(self) -> float:
        from benchmarks.harness.closed_loop import run_closed_loop

        medians = []
        for c in self.cases:
            c.solver.reset()
            log = run_closed_loop(c.problem, c.experiment, c.solver, c.case.policy.build(),
                                  steps=c.case.steps, seed=c.case.seed)  # fmt: skip
            medians.append(float(np.median(np.asarray(log.solve_time_s, dtype=float))))
        return float(np.median(medians))


@dataclasses.dataclass
class MicroUnit:
    """``micro:NAME``: a share of the rounds of one micro-benchmark."""

    name: str
    case: Any

    def one_pass(self) -> float:
        fastest = math.inf
        for _ in range(max(1, self.case.rounds // MICRO_SHARE)):
            args = self.case.setup()
            tic = time.perf_counter()
            self.case.call(*args)
            fastest = min(fastest, time.perf_counter() - tic)
        return fastest


def suite_units(solvers: list[str] | None) -> list[SuiteUnit]:
    """One unit per solver label of the quick suite (restricted to ``solvers``)."""
    by_label: dict[str, list[_SuiteCase]] = {}
    for case in gated_cases(solvers):
        by_label.setdefault(case.solver_label(), []).append(_set_up(case))
    return [SuiteUnit(f"suite:{label}", cases) for label, cases in by_label.items()]


def micro_units(solvers: list[str] | None) -> list[MicroUnit]:
    """One unit per micro-benchmark (the warm solves of ``solvers``, default all)."""
    from benchmarks.gate.micro.cases import gated_solvers, micro_cases
    from formulations.problem import build_problem
    from formulations.scenario import load_scenario

    problem = build_problem(load_scenario("paper"))
    chosen = solvers if solvers is not None else gated_solvers()
    return [MicroUnit(f"micro:{c.name}", c) for c in micro_cases(problem, chosen)]


def fastest_passes(units: list[Unit], passes: int) -> dict[str, float]:
    """Round robin over ``units``, ``passes`` times: each unit's fastest pass (s)."""
    best = {u.name: math.inf for u in units}
    for _ in range(passes):
        for u in units:
            best[u.name] = min(best[u.name], u.one_pass())
    return best
