"""The measured-state functions (formulations/measured.py) and the nearest-point search
(formulations/nearest.py), the one definition that the Python closed loop and scorer
evaluate and the export generates as C, equal their numpy oracles (tests/oracles/
measured_state.py) bit for bit on sample points."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.harness.scores import path_distance
from formulations.nearest import NEAREST_NEWTON_STEPS, distance_function
from formulations.paths import PATH_KINDS
from formulations.problem import build_problem
from formulations.scenario import load_scenario
from formulations.weights import LogisticWeight
from tests.oracles import measured_state as oracle


def sample_states(nx: int, n: int, seed: int) -> np.ndarray:
    """``n`` states (n, nx): psi over several turns, s over the first laps of the path."""
    rng = np.random.default_rng(seed)
    xi = rng.normal(0.0, 3.0, size=(n, nx))
    xi[:, 2] = rng.uniform(-40.0, 40.0, n)
    xi[:, 6] = rng.uniform(-1.0, 20.0, n)
    return xi


@pytest.mark.parametrize("scenario", ["paper", "paper-ff", "circle-centre", "figure-eight"])
def test_heading_wrap_and_logistic_weight_equal_the_oracle(scenario: str) -> None:
    problem = build_problem(load_scenario(scenario))
    for i, xi in enumerate(sample_states(problem.nx, 2000, seed=1)):
        wrapped = problem.wrap_heading(xi)
        assert np.array_equal(wrapped, oracle.wrap_heading(problem, xi)), xi
        assert -np.pi < wrapped[2] - (xi[2] - problem.pose_error(xi)[2]) <= np.pi
        beta = (0.1, 1.0, 3.7, 10.0)[i % 4]
        A = (1.0, 1.0, 1.0) if i % 2 else (0.5, 2.0, 3.0)
        assert LogisticWeight(beta, A).alpha(problem, xi) == oracle.logistic_alpha(
            problem, xi, beta, A
        ), xi


@pytest.mark.parametrize("kind", sorted(PATH_KINDS))
def test_nearest_point_search_equals_the_oracle(kind: str) -> None:
    """The grid bracket and Newton refinement of every path kind (the circle and the line
    forced onto the search), point by point, distance and s."""
    path = PATH_KINDS[kind]()
    xy = np.random.default_rng(2).uniform(-5.0, 25.0, size=(1000, 2))
    distance, s = path_distance(path, xy, grid=path.search_grid)
    ref_distance, ref_s = oracle.nearest(path, xy, path.search_grid, NEAREST_NEWTON_STEPS)
    assert np.array_equal(distance, ref_distance)
    assert np.array_equal(s, ref_s)


@pytest.mark.parametrize("kind", ["sinusoid", "line", "lemniscate", "circle"])
def test_the_exported_distance_is_the_scorers(kind: str) -> None:
    """``distance_function``, which the export generates as C, gives the scorer's distance
    point by point; the spline has none (its search interval depends on the batch)."""
    path = PATH_KINDS[kind]()
    f = distance_function(path)
    assert f is not None
    xy = np.random.default_rng(3).uniform(-5.0, 12.0, size=(300, 2))
    got = np.array([float(f(x, y)) for x, y in xy])
    assert np.array_equal(got, path_distance(path, xy)[0])
    assert distance_function(PATH_KINDS["spline"]()) is None
