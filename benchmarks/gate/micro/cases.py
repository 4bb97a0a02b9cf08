"""The micro-benchmarks, defined once: what each times and its untimed setup.

A :class:`MicroCase` is one timed call (``call(*args)``) with an untimed ``setup`` run
before every round that returns the call's arguments. Two drivers time them:
``test_micro.py`` (pytest-benchmark, each case's rounds back to back) and the perf gate
(:class:`benchmarks.gate.timing.MicroUnit`, a share of the rounds a pass, the passes of
all units round robin, so that a burst of load on a shared machine spoils one pass of a
case, not all of its rounds).
Case names are pytest's test ids (``test_warm_solve[pmp]``), so both drivers name the same
figure alike.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from benchmarks.harness.plant import Plant, rk4_step
from benchmarks.policies.policy_spec import logistic
from formulations.errors import ConfigError
from formulations.experiment import Experiment
from formulations.problem import Problem
from formulations.scenario import load_scenario
from formulations.toml_files import read_toml
from solvers.base import SolveResult, StartsAtState
from solvers.registry import REGISTRY, check_solver_name, make_solver

ROUNDS = 50
"""Rounds of a solver-level case (a model evaluation gets ``10 * ROUNDS``)."""
ALPHA = 0.5
"""The primary-objective weight of the warm solves."""


CHOICES = Path(__file__).with_name("micro.toml")
"""The solvers of the cases that do not time every gated solver."""


def closed_loop_solvers() -> list[str]:
    """The solvers of ``test_closed_loop_step`` (:data:`CHOICES`), each checked."""
    names = read_toml(CHOICES, "micro-benchmarks", CHOICES.name).get("closed_loop_step", [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ConfigError(f"{CHOICES.name}: closed_loop_step must be a list of solver names")
    for name in names:
        check_solver_name(name)
    return names


def gated_solvers() -> list[str]:
    """Registered names to benchmark: ``MOMPC_PERF_SOLVERS`` (comma-separated) or all."""
    return [s for s in os.environ.get("MOMPC_PERF_SOLVERS", ",".join(REGISTRY)).split(",") if s]


@dataclass
class MicroCase:
    """One micro-benchmark: ``call(*setup())`` is timed, ``setup()`` is not."""

    name: str
    call: Callable[..., Any]
    setup: Callable[[], tuple[Any, ...]]
    rounds: int = ROUNDS
    info: Callable[[Any], dict[str, Any]] = field(default=lambda result: {})


def _paper() -> Experiment:
    """The paper's experiment: the plant and the start of every micro-benchmark."""
    return load_scenario("paper").experiment


def _warm_pair(problem: Problem, name: str) -> tuple[Any, np.ndarray, SolveResult]:
    """A set-up solver, the state one step after the paper's start, and the warm start."""
    solver = make_solver(name, problem)
    xi0 = np.array(_paper().initial_state)
    first = solver.solve(xi0, ALPHA)
    xi1 = np.asarray(rk4_step(_paper())(xi0, first.first_input, 0.0)).ravel()
    return solver, problem.wrap_heading(xi1), first


def warm_solve(problem: Problem, name: str) -> MicroCase:
    """One warm-started solve of solver ``name`` from the state after the paper's first step
    (the solver reset before each round, so every round solves the same problem, and, where
    it declares :class:`~solvers.base.StartsAtState`, started at the paper's initial state
    untimed, as a run starts it)."""
    solver, xi1, warm = _warm_pair(problem, name)
    xi0 = np.array(_paper().initial_state)

    def setup() -> tuple[Any, ...]:
        solver.reset()
        if isinstance(solver, StartsAtState):
            solver.start_at(xi0)
        return xi1, ALPHA, warm

    def info(result: SolveResult) -> dict[str, Any]:
        return {"iterations": int(result.nit), "status": result.status.value,
                "cost": float(problem.evaluate(xi1, result.x, ALPHA)[0])}  # fmt: skip

    return MicroCase(f"test_warm_solve[{name}]", solver.solve, setup, info=info)


_XI = np.array([0.5, 0.1, 0.2, 0.8, 0.0, 0.1, 0.3])
_W = np.array([100.0, 10.0, 5.0, 0.7])


def model_step(problem: Problem) -> MicroCase:
    """One discrete model step (the scenario's integrator) at a fixed state and input."""
    return MicroCase("test_model_step", problem.step, lambda: (_XI, _W), rounds=10 * ROUNDS)


def model_jacobian(problem: Problem) -> MicroCase:
    """The Jacobian of the model step with respect to state and input, as a CasADi call."""
    xi, w = ca.SX.sym("xi", 7), ca.SX.sym("w", 4)
    jac = ca.Function("jac_step", [xi, w], [ca.jacobian(problem.step(xi, w), ca.vertcat(xi, w))])
    return MicroCase("test_model_jacobian", jac, lambda: (_XI, _W), rounds=10 * ROUNDS)


def closed_loop_step(problem: Problem, name: str) -> MicroCase:
    """One sampling instant of the harness: measure, wrap, weight, solve, plant step."""
    solver, xi1, warm = _warm_pair(problem, name)
    policy = logistic(1.0).build_weight()
    plant = Plant(_paper())

    def instant() -> None:
        xi = problem.wrap_heading(plant.state)
        result = solver.solve(xi, policy.alpha(problem, xi), warm)
        plant.step(result.first_input)

    def setup() -> tuple[Any, ...]:
        plant.state = xi1.copy()
        return ()

    return MicroCase(f"test_closed_loop_step[{name}]", instant, setup)


def micro_cases(problem: Problem, solvers: list[str]) -> list[MicroCase]:
    """Every micro-benchmark, in test_micro.py's order (warm solves of ``solvers`` first)."""
    return [*(warm_solve(problem, s) for s in solvers), model_step(problem),
            model_jacobian(problem),
            *(closed_loop_step(problem, s) for s in closed_loop_solvers())]  # fmt: skip
