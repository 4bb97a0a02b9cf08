"""The closed loop with IPOPT on the paper's scenarios (the paper's behaviour, pinned down)."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.policies.policy_spec import logistic
from formulations.problem import Problem
from solvers.base import SolveResult
from tests.tolerances import (
    ABSOLUTE_SURGE_MAX,
    ALPHA_FINAL_MAX,
    CONVERGENCE_DEADLINE_S,
    FF_SURGE_TOL,
)


@pytest.fixture(scope="module")
def paper_run() -> tuple[dict, object, object]:
    return run_case(CaseConfig(solver="ipopt", policy=logistic(1.0), scenario="paper"))


@pytest.fixture(scope="module")
def ff_run() -> tuple[dict, object, object]:
    return run_case(CaseConfig(solver="ipopt", policy=logistic(1.0), scenario="paper-ff"))


def test_paper_converges_and_stays(paper_run: tuple) -> None:
    summary, steps, _ = paper_run
    assert summary["steps"] == 200
    assert summary["convergence_time_s"] is not None
    assert summary["convergence_time_s"] <= CONVERGENCE_DEADLINE_S
    late = steps[steps.t >= CONVERGENCE_DEADLINE_S - 1e-9]
    assert np.all(late.path_error < 0.05)
    assert summary["violations"] == 0
    assert summary["failures"] == 0
    assert summary["status"] == "ok"
    assert summary["alpha_final"] < ALPHA_FINAL_MAX


def test_paper_reproduces_the_surge_bias(paper_run: tuple) -> None:
    """The printed cost (w_ref = 0) outbids 1 m/s: the surge settles well below it."""
    assert paper_run[0]["speed_mean"] < ABSOLUTE_SURGE_MAX


def test_paper_ff_tracks_the_desired_surge(ff_run: tuple) -> None:
    summary = ff_run[0]
    assert abs(summary["speed_mean"] - 1.0) < FF_SURGE_TOL
    assert summary["convergence_time_s"] <= CONVERGENCE_DEADLINE_S
    assert summary["failures"] == 0


def test_scores_come_from_the_plant(paper_run: tuple) -> None:
    """The logged path error is recomputed from plant (x, y), independent of the controller's s."""
    _, steps, log = paper_run
    from benchmarks.harness.scores import path_distance
    from formulations.paths import Sinusoid

    dist, s_near = path_distance(Sinusoid(), log.states[:, :2])
    assert np.allclose(steps.path_error, dist)
    # the controller's virtual target s is not the nearest point (it lags or leads it)
    assert np.max(np.abs(s_near - log.states[:, 6])) > 1e-3


def test_inputs_applied_are_solver_first_inputs(paper_run: tuple) -> None:
    _, steps, log = paper_run
    assert not np.any(log.fallback)
    assert steps.Fu.iloc[:-1].notna().all() and np.isnan(steps.Fu.iloc[-1])


def test_a_fallback_plan_that_overflows_gives_way_to_the_cold_start() -> None:
    """The shifted plan of a failed solve extrapolates its last state one Euler step: a
    plan whose last state overflows there is replaced by the cold start, so that no
    non-finite state reaches the next fallback (whose shift would then raise)."""
    from benchmarks.harness.closed_loop import _fallback
    from formulations.problem import build_problem
    from formulations.scenario import load_scenario
    from solvers.base import SolveResult, Status
    from solvers.warmstart import cold_start

    scenario = load_scenario("paper")
    problem = build_problem(scenario)
    xi = np.array(scenario.initial_state, dtype=float)
    states, inputs = cold_start(problem, xi)
    sane = SolveResult(x=inputs, states=states, fun=0.0, status=Status.SUCCESS, nit=1, warm=None)
    shifted = _fallback(problem, sane, xi)
    assert np.array_equal(shifted.states[:-1][1:], states[2:])  # the shift, not a cold start
    blown = states.copy()
    blown[-1, 3:6] = 1e300  # surge, sway, yaw rate: the quadratic damping overflows
    wild = SolveResult(x=inputs, states=blown, fun=0.0, status=Status.SUCCESS, nit=1, warm=None)
    with np.errstate(over="ignore", invalid="ignore"):
        assert not np.all(np.isfinite(problem.euler_step(blown[-1], inputs[-1])))
        fb = _fallback(problem, wild, xi)
    cold_states, cold_inputs = cold_start(problem, xi)
    assert np.array_equal(fb.states, cold_states) and np.array_equal(fb.x, cold_inputs)


def test_the_closed_loop_starts_a_solver_at_its_first_state_outside_the_timed_solve(
    paper: Problem,
) -> None:
    """A solver with ``start_at`` hears the run's first measured state once, before its
    first solve, which then gets that same state; the SQP on OSQP (whose set-up reads the
    first QP) has then nothing left to set up inside the timed solve."""
    from benchmarks.harness.closed_loop import run_closed_loop
    from formulations.weights import LogisticWeight
    from solvers.sqp.solver import SqpSolver
    from tests.conftest import experiment_of

    heard: list[tuple[str, np.ndarray]] = []

    class Recording(SqpSolver):
        def start_at(self, xi0: np.ndarray) -> None:
            heard.append(("start", np.array(xi0)))
            super().start_at(xi0)
            assert not self._set_up_at_first_solve

        def solve(self, xi0: np.ndarray, *args: object, **kwargs: object) -> SolveResult:
            heard.append(("solve", np.array(xi0)))
            return super().solve(xi0, *args, **kwargs)  # type: ignore[arg-type]

    solver = Recording(rti=True, hessian="gauss-newton")
    solver.setup(paper)
    assert solver._set_up_at_first_solve  # osqp's set-up reads the first QP's values
    log = run_closed_loop(paper, experiment_of(paper), solver, LogisticWeight(1.0), steps=3)
    assert log.run_status == "ok"
    assert [kind for kind, _ in heard] == ["start", "solve", "solve", "solve"]
    assert np.array_equal(heard[0][1], heard[1][1])
    # a second run from another start equals a fresh solver's: reset sets it up again
    import dataclasses

    other = dataclasses.replace(experiment_of(paper), initial_state=(1.0, -0.5, 0.3, 0.2, 0.0,
                                                                     0.0, 0.0))  # fmt: skip
    again = run_closed_loop(paper, other, solver, LogisticWeight(1.0), steps=3)
    fresh = SqpSolver(rti=True, hessian="gauss-newton")
    fresh.setup(paper)
    first = run_closed_loop(paper, other, fresh, LogisticWeight(1.0), steps=3)
    assert np.array_equal(again.states, first.states)
