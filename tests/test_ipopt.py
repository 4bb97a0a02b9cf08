"""CasADi/IPOPT: first-order optimality certificate and a perturbation test."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from formulations.problem import Problem
from solvers.base import Solver, Status
from tests.conftest import seeded_states
from tests.tolerances import (
    ACTIVE_BOUND_FRAC,
    PERTURBATION_COST_REL,
    PERTURBATION_FRAC,
    STATIONARITY_REL,
)

STATES = [np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), *seeded_states(5)]


def _reduced_gradient(problem: Problem, xi0: np.ndarray, U: np.ndarray, alpha: float) -> np.ndarray:
    Us = ca.SX.sym("U", problem.nu, problem.N)
    J1, J2 = problem.objectives(xi0, Us)
    grad = ca.Function("grad", [Us], [ca.gradient(alpha * J1 + (1 - alpha) * J2, Us)])
    return np.asarray(grad(U.T)).T


@pytest.mark.parametrize("alpha", [0.5, 0.9])
@pytest.mark.parametrize("index", range(len(STATES)))
def test_first_order_certificate(paper: Problem, ipopt: Solver, index: int, alpha: float) -> None:
    """Reduced gradient ~0 on free inputs; it points into the box at active bounds."""
    xi0 = STATES[index]
    result = ipopt.solve(xi0, alpha)
    assert result.status is Status.SUCCESS
    U = result.x
    width = paper.ub - paper.lb
    assert np.all(paper.lb <= U) and np.all(paper.ub >= U)
    g = _reduced_gradient(paper, xi0, U, alpha)
    cost = paper.evaluate(xi0, U, alpha)[0]
    at_lo = paper.lb + ACTIVE_BOUND_FRAC * width >= U
    at_hi = paper.ub - ACTIVE_BOUND_FRAC * width <= U
    free = ~(at_lo | at_hi)
    scaled = np.abs(g) * width[None, :] / cost
    assert np.max(scaled[free]) < STATIONARITY_REL
    assert np.all(g[at_lo] * width[np.nonzero(at_lo)[1]] / cost > -STATIONARITY_REL)
    assert np.all(g[at_hi] * width[np.nonzero(at_hi)[1]] / cost < STATIONARITY_REL)


@pytest.mark.parametrize("index", range(len(STATES)))
def test_feasible_perturbations_do_not_lower_cost(
    paper: Problem, ipopt: Solver, index: int
) -> None:
    xi0, alpha = STATES[index], 0.5
    result = ipopt.solve(xi0, alpha)
    best = paper.evaluate(xi0, result.x, alpha)[0]
    rng = np.random.default_rng(index)
    width = paper.ub - paper.lb
    for _ in range(50):
        delta = rng.normal(size=result.x.shape) * PERTURBATION_FRAC * width
        trial = np.clip(result.x + delta, paper.lb, paper.ub)
        assert paper.evaluate(xi0, trial, alpha)[0] >= best * (1 - PERTURBATION_COST_REL)


def test_warm_start_is_used_and_agrees_with_cold(paper: Problem, ipopt: Solver) -> None:
    """A shifted warm start takes fewer iterations and reaches the same optimum."""
    xi0 = STATES[0]
    first = ipopt.solve(xi0, 0.5)
    xi1 = np.asarray(paper.step(xi0, first.first_input)).ravel()
    warm = ipopt.solve(xi1, 0.5, first)
    cold = ipopt.solve(xi1, 0.5)
    assert warm.status is Status.SUCCESS and cold.status is Status.SUCCESS
    assert warm.nit < cold.nit
    assert np.allclose(warm.x, cold.x, atol=1e-5 * np.max(paper.ub - paper.lb))
