"""One conformance suite over every registered solver (expected deviations declared)."""

from __future__ import annotations

import numpy as np
import pytest

from formulations.problem import Problem
from solvers.base import Solver, Status
from solvers.registry import REGISTRY, make_solver
from tests.conftest import initial_state

NOT_OPTIMAL_IN_ONE_CALL = "real-time contract: a fixed budget per call, not a converged optimum"
SOLVERS = [
    pytest.param(name, marks=pytest.mark.xfail(reason=NOT_OPTIMAL_IN_ONE_CALL, strict=True))
    if spec.contract == "real-time" else name
    for name, spec in REGISTRY.items()
]  # fmt: skip
ALL = list(REGISTRY)


@pytest.fixture(scope="module")
def solvers(paper: Problem) -> dict[str, Solver]:
    return {name: make_solver(name, paper) for name in ALL}


@pytest.mark.parametrize("name", ALL)
def test_contract(paper: Problem, solvers: dict[str, Solver], name: str) -> None:
    """Shapes, bounds, finiteness, status, warm start and determinism."""
    solver = solvers[name]
    xi0 = initial_state(paper)
    first = solver.solve(xi0, 0.5)
    assert first.status is Status.SUCCESS
    assert first.x.shape == (paper.N, paper.nu)
    assert first.states.shape == (paper.N + 1, paper.nx)
    assert np.all(np.isfinite(first.x)) and np.all(np.isfinite(first.states))
    assert np.all(first.x >= paper.lb) and np.all(first.x <= paper.ub)
    assert np.allclose(first.states[0], xi0)
    spec = REGISTRY[name]
    if not (spec.realtime and spec.family == "sqp"):  # one multiple-shooting QP step leaves
        # the dynamics' defects (sqp-rti, acados-rti)
        assert np.allclose(first.states, paper.rollout(xi0, first.x), atol=1e-6, rtol=1e-6)
    xi1 = np.asarray(paper.step(xi0, first.first_input)).ravel()
    solver.reset()
    second = solver.solve(xi1, 0.5, first)
    assert second.status is Status.SUCCESS
    solver.reset()  # a backend may keep its own warm start (OSQP); after reset: identical
    again = solver.solve(xi1, 0.5, first)
    assert np.array_equal(second.x, again.x)
    assert isinstance(solver.settings(), dict)


@pytest.mark.parametrize("name", SOLVERS)
def test_cold_solve_reaches_ipopt_optimum(
    paper: Problem, solvers: dict[str, Solver], name: str
) -> None:
    """From the paper's initial state every converged solver finds IPOPT's cost (1e-6 rel.,
    with room for the barrier's ~gamma per active bound)."""
    xi0 = initial_state(paper)
    ref = paper.evaluate(xi0, solvers["ipopt"].solve(xi0, 0.5).x, 0.5)[0]
    ours = solvers[name].solve(xi0, 0.5)
    cost = paper.evaluate(xi0, ours.x, 0.5)[0]
    assert abs(cost - ref) <= 1e-6 * ref + 1e-3
