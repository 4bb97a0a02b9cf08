"""The deadline mode: solvers' own stopping rules under a time budget, the harness's miss
handling (the shifted previous plan applied, the late plan warm-starting the next solve),
and the step-time scores."""

from __future__ import annotations

import time

import numpy as np
import pytest

from benchmarks.harness.closed_loop import run_closed_loop
from benchmarks.harness.scores import solve_time_scores
from formulations.problem import Problem
from formulations.weights import LogisticWeight
from solvers.base import Status, TimeBudgeted
from solvers.registry import make_solver
from solvers.warmstart import shift
from tests.conftest import experiment_of
from tests.doubles import LateSolver

XI0 = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


@pytest.fixture
def late(monkeypatch: pytest.MonkeyPatch, paper: Problem) -> LateSolver:
    """A pmp whose call 4 takes 0.2 s longer on the harness's clock."""
    solver = LateSolver(late_on=(4,))
    solver._real = time.perf_counter
    monkeypatch.setattr(time, "perf_counter", solver.clock)
    solver.setup(paper)
    return solver


def test_a_late_decision_is_a_miss_and_the_shifted_previous_plan_applies(
    paper: Problem, late: LateSolver
) -> None:
    log = run_closed_loop(
        paper, experiment_of(paper), late, LogisticWeight(1.0), steps=8, deadline_s=0.1
    )
    assert log.deadline_miss.tolist() == [False] * 4 + [True] + [False] * 3
    assert log.fallback.tolist() == log.deadline_miss.tolist()
    assert log.status[4] == "success" and log.failures == 0
    xi4 = paper.wrap_heading(log.states[4])
    _, expected = shift(paper, late.plans[3], xi4)
    assert np.allclose(log.inputs[4], np.clip(expected[0], paper.lb, paper.ub))
    # the late plan, computed from the state of step 4, is applied nowhere but warm-starts 5
    assert not np.allclose(log.inputs[4], late.plans[4].x[0])


def test_without_a_deadline_a_late_solve_is_applied(paper: Problem, late: LateSolver) -> None:
    log = run_closed_loop(paper, experiment_of(paper), late, LogisticWeight(1.0), steps=8)
    assert not log.deadline_miss.any() and not log.fallback.any()
    assert np.allclose(log.inputs[4], late.plans[4].x[0])


@pytest.mark.parametrize("name", ["pmp", "sqp", "sqp-rti", "ipopt", "pmp-rt"])
def test_a_time_budget_stops_the_solve_inside_the_bounds(paper: Problem, name: str) -> None:
    """Out of time, a budgeted solver returns its last accepted iterate (inside the
    bounds) with status deadline; the budget off, the same solve is the usual one."""
    solver = make_solver(name, paper)
    assert isinstance(solver, TimeBudgeted)
    free = solver.solve(XI0, 0.9)
    solver.set_time_budget(1e-6)
    solver.reset()  # the QP backends keep their last multipliers
    stopped = solver.solve(XI0, 0.9)
    solver.set_time_budget(None)
    solver.reset()
    again = solver.solve(XI0, 0.9)
    if name == "pmp-rt":  # its one step is the method: a budget cannot shorten it
        assert stopped.status is Status.SUCCESS and stopped.nit == 1
    else:
        assert stopped.status is Status.DEADLINE
        assert stopped.nit < free.nit
    assert np.all(stopped.x >= paper.lb) and np.all(stopped.x <= paper.ub)
    assert again.status is free.status and np.array_equal(again.x, free.x)


def test_bad_time_budgets_are_refused(paper: Problem) -> None:
    solver = make_solver("pmp", paper)
    assert isinstance(solver, TimeBudgeted)
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="time budget"):
            solver.set_time_budget(bad)


def test_step_time_scores() -> None:
    """p99 and the median over the warm steps, the worst case over every step (the cold
    first included), the misses against the deadline or, without one, against dt."""
    times = np.r_[0.25, np.full(99, 0.01), 0.15]  # s: a slow first solve, one slow step
    s = solve_time_scores(times, 0.1, None)
    assert s["solve_first_ms"] == pytest.approx(250.0)
    assert s["solve_max_ms"] == pytest.approx(250.0)
    assert s["solve_median_ms"] == pytest.approx(10.0)
    assert s["solve_p99_ms"] == pytest.approx(np.percentile(times[1:] * 1e3, 99))
    assert s["deadline_misses"] == 2 and s["deadline_ms"] is None
    assert solve_time_scores(times, 0.1, 200.0)["deadline_misses"] == 1
