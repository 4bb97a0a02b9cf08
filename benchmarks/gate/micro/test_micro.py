"""Micro-benchmarks: one warm-started solve per solver, model and derivative evaluations,
one closed-loop step. Rounds are pedantic with untimed setup; ``extra_info`` carries the
iterations and the cost so that the gate can check them too."""

from __future__ import annotations

import os
from typing import Any

import casadi as ca
import numpy as np
import pytest

from benchmarks.harness.plant import rk4_step
from formulations.problem import Problem
from solvers.base import SolveResult
from solvers.registry import REGISTRY, make_solver

ROUNDS = 50
SOLVERS = [s for s in os.environ.get("MOMPC_PERF_SOLVERS", ",".join(REGISTRY)).split(",") if s]


def _warm_pair(problem: Problem, name: str) -> tuple[Any, np.ndarray, SolveResult]:
    """A set-up solver, the state one step after the paper's start, and the warm start."""
    solver = make_solver(name, problem)
    xi0 = np.array(problem.scenario.initial_state)
    first = solver.solve(xi0, 0.5)
    xi1 = np.asarray(rk4_step(problem.scenario)(xi0, first.first_input, 0.0)).ravel()
    return solver, problem.wrap_heading(xi1), first


@pytest.mark.parametrize("name", SOLVERS)
def test_warm_solve(benchmark: Any, paper: Problem, name: str) -> None:
    solver, xi1, warm = _warm_pair(paper, name)

    def setup() -> tuple[tuple[Any, ...], dict[str, Any]]:
        solver.reset()
        return (xi1, 0.5, warm), {}

    result = benchmark.pedantic(solver.solve, setup=setup, rounds=ROUNDS, iterations=1)
    benchmark.extra_info["iterations"] = int(result.nit)
    benchmark.extra_info["cost"] = paper.evaluate(xi1, result.x, 0.5)[0]
    benchmark.extra_info["status"] = result.status.value


def test_model_step(benchmark: Any, paper: Problem) -> None:
    xi = np.array([0.5, 0.1, 0.2, 0.8, 0.0, 0.1, 0.3])
    w = np.array([100.0, 10.0, 5.0, 0.7])
    benchmark.pedantic(paper.step, args=(xi, w), rounds=ROUNDS * 10, iterations=1)


def test_model_jacobian(benchmark: Any, paper: Problem) -> None:
    xi, w = ca.SX.sym("xi", 7), ca.SX.sym("w", 4)
    jac = ca.Function("jac_step", [xi, w], [ca.jacobian(paper.step(xi, w), ca.vertcat(xi, w))])
    args = (np.array([0.5, 0.1, 0.2, 0.8, 0.0, 0.1, 0.3]), np.array([100.0, 10.0, 5.0, 0.7]))
    benchmark.pedantic(jac, args=args, rounds=ROUNDS * 10, iterations=1)


@pytest.mark.parametrize("name", ["pmp"])
def test_closed_loop_step(benchmark: Any, paper: Problem, name: str) -> None:
    """Measure, wrap, weight, solve, plant step: one sampling instant of the harness."""
    from benchmarks.harness.plant import Plant
    from formulations.weights import LogisticWeight

    solver, xi1, warm = _warm_pair(paper, name)
    policy = LogisticWeight(1.0)
    plant = Plant(paper.scenario)

    def instant() -> None:
        xi = paper.wrap_heading(plant.state)
        result = solver.solve(xi, policy.alpha(paper, xi), warm)
        plant.step(result.first_input)

    def setup() -> tuple[tuple[Any, ...], dict[str, Any]]:
        plant.state = xi1.copy()
        return (), {}

    benchmark.pedantic(instant, setup=setup, rounds=ROUNDS, iterations=1)
