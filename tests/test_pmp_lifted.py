"""The barrier PMP's lifted iteration and its closed-loop rollouts, and pmp-rt's shift search."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.harness.closed_loop import run_closed_loop
from formulations.problem import Problem
from formulations.weights import LogisticWeight
from solvers.pmp.newton import PmpNewtonSolver
from solvers.registry import make_solver
from solvers.warmstart import shifted_inputs
from tests.conftest import experiment_of, initial_state, paper_with_horizon
from tests.oracles.pmp_newton import PythonPmpNewton, python_twin
from tests.tolerances import LIFTED_VS_PLAIN_POSITION_ABS, WARM_START_SHIFT_FRAC


def _solver(problem: Problem, name: str = "pmp", **options: object) -> PmpNewtonSolver:
    solver = make_solver(name, problem, **options)
    assert isinstance(solver, PmpNewtonSolver)
    return solver


def _twin(problem: Problem, name: str = "pmp") -> PythonPmpNewton:
    """The Python loop with the settings of ``name`` (its evaluations exposed)."""
    return python_twin(_solver(problem, name), problem)


@pytest.mark.slow
def test_lifted_and_plain_iterations_give_the_same_closed_loop() -> None:
    """The lifted iteration changes the path to each solution, not the solution: at N = 40
    its closed loop is the plain iteration's, in fewer Newton iterations."""
    problem = paper_with_horizon(40)
    logs = {lifted: run_closed_loop(problem, experiment_of(problem),
                                    _solver(problem, lifted=lifted),
                                    LogisticWeight(1.0), steps=15)
            for lifted in (True, False)}  # fmt: skip
    assert logs[True].failures == logs[False].failures == 0
    gap = np.hypot(*(logs[True].states[:, :2] - logs[False].states[:, :2]).T)
    assert np.max(gap) < LIFTED_VS_PLAIN_POSITION_ABS
    assert np.median(logs[True].iterations[1:]) < np.median(logs[False].iterations[1:])


def test_closed_loop_trial_is_tangent_to_the_newton_direction(paper: Problem) -> None:
    """The closed-loop trial point of step length t is U + t d to first order in t."""
    solver = _twin(paper)
    xi0 = initial_state(paper)
    u = solver.solve(xi0, 0.5).x.ravel() * 0.9 + 0.1 * np.tile([0, 0, 0, 1.0], paper.N)
    it = solver.newton_step(xi0, u, 0.5)
    assert it.d is not None and it.X is not None and it.K is not None and it.dX is not None
    assert solver._trial is not None
    width = np.tile(paper.ub - paper.lb, paper.N)
    errors = []
    for t in (1e-3, 1e-4):
        U_t, _, _ = solver._trial(xi0, u, it.X, it.K, it.d, it.dX, t, 0.5, solver.gamma,
                                  paper.theta)  # fmt: skip
        U_t = U_t.copy()
        errors.append(np.max(np.abs((U_t - u) / t - it.d) / width))
    assert errors[1] < 0.2 * errors[0] + 1e-12  # the gap shrinks with t (second order)
    assert errors[1] < 1e-3 * max(1.0, np.max(np.abs(it.d) / width))


def test_feedback_warm_start_is_the_shift_where_the_prediction_holds(paper: Problem) -> None:
    """Started from the state that the previous solution predicted, the feedback warm start
    has no deviation to correct: it is the previous inputs advanced by one stage."""
    solver = _twin(paper)
    xi0 = initial_state(paper)
    previous = solver.solve(xi0, 0.5)
    U0 = solver.starting_inputs(previous.states[1], previous)
    width = np.tile(paper.ub - paper.lb, paper.N)
    assert np.max(np.abs(U0 - shifted_inputs(previous).ravel()) / width) < WARM_START_SHIFT_FRAC


def test_shift_search_from_any_exponent_finds_the_same_shift(paper: Problem) -> None:
    """pmp-rt's search for the smallest shift 1e-2 8^j starts at the previous instant's j:
    from any start it finds the shift (and direction) of the search from j = 0."""
    solver = _twin(paper, "pmp-rt")
    xi0 = initial_state(paper)
    u = solver.starting_inputs(xi0, None)
    reference = solver.newton_step(xi0, u, 0.5)
    assert reference.mu > 0 and reference.d is not None  # the exact matrix is indefinite here
    d = reference.d.copy()
    for grid in (1, reference.grid, reference.grid + 3, 12):
        it = solver.newton_step(xi0, u, 0.5, grid=grid)
        assert it.mu == reference.mu and it.grid == reference.grid
        assert it.d is not None and np.array_equal(it.d, d)
