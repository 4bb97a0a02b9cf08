"""Shared fixtures: built problems and set-up solvers (session scope: build once)."""

from __future__ import annotations

import numpy as np
import pytest

from formulations.experiment import Experiment
from formulations.problem import Problem, build_problem
from formulations.scenario import load_scenario
from solvers.base import Solver
from solvers.registry import make_solver


@pytest.fixture(scope="session")
def paper() -> Problem:
    return build_problem(load_scenario("paper"))


@pytest.fixture(scope="session")
def paper_ff() -> Problem:
    return build_problem(load_scenario("paper-ff"))


@pytest.fixture(scope="session")
def ipopt(paper: Problem) -> Solver:
    return make_solver("ipopt", paper)


def paper_with_horizon(N: int) -> Problem:
    """The paper scenario with horizon ``N`` (the long-horizon cold-start tests)."""
    import dataclasses

    return build_problem(dataclasses.replace(load_scenario("paper"), horizon=N))


def seeded_states(n: int, seed: int = 20261213) -> list[np.ndarray]:
    """``n`` reproducible augmented states near the sinusoid (offsets ~0.3 m, 0.3 rad)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        s = rng.uniform(0.0, 6.0)
        out.append(np.array([
            s + rng.normal(0, 0.3), np.sin(s) + rng.normal(0, 0.3),
            np.arctan2(np.cos(s), 1.0) + rng.normal(0, 0.3),
            rng.uniform(0.2, 1.0), rng.normal(0, 0.1), rng.normal(0, 0.1), s,
        ]))  # fmt: skip
    return out


def experiment_of(problem: Problem) -> Experiment:
    """The experiment of the named scenario whose spec ``problem`` holds (by its name): the
    plant a test runs a closed loop of ``problem`` on."""
    return load_scenario(problem.spec.name).experiment


def initial_state(problem: Problem) -> np.ndarray:
    """The initial state of :func:`experiment_of` ``problem`` (7,)."""
    return np.array(experiment_of(problem).initial_state)
