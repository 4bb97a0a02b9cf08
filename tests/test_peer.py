"""The do-mpc peer states the same problem: same open-loop optimum, same closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.policies.policy_spec import logistic
from formulations.problem import Problem
from solvers.registry import make_solver
from tests.conftest import initial_state, seeded_states
from tests.tolerances import SQP_COST_REL, SQP_FIRST_INPUT_FRAC

pytest.importorskip("do_mpc")


@pytest.fixture(scope="module")
def dompc(paper: Problem):  # type: ignore[no-untyped-def]
    return make_solver("dompc", paper)


def test_peer_reaches_ipopts_optimum(paper: Problem, ipopt, dompc) -> None:  # type: ignore[no-untyped-def]
    width = paper.ub - paper.lb
    states = [initial_state(paper), *seeded_states(6, seed=21)]
    for xi in states:
        xi = paper.wrap_heading(xi)
        ref = ipopt.solve(xi, 0.5)
        dompc.reset()
        ours = dompc.solve(xi, 0.5)
        assert ours.status.ok, ours.message
        c_ref, c_ours = paper.evaluate(xi, ref.x, 0.5)[0], paper.evaluate(xi, ours.x, 0.5)[0]
        assert abs(c_ours - c_ref) <= SQP_COST_REL * c_ref
        assert np.max(np.abs(ours.x[0] - ref.x[0]) / width) <= SQP_FIRST_INPUT_FRAC
        assert np.all(ours.x >= paper.lb) and np.all(ours.x <= paper.ub)


def test_peer_cold_start_forgets_the_previous_solve(paper: Problem, dompc) -> None:  # type: ignore[no-untyped-def]
    xi = initial_state(paper)
    first = dompc.solve(xi, 0.5)
    dompc.solve(seeded_states(1, seed=2)[0], 0.9)  # something else in between
    again = dompc.solve(xi, 0.5)  # warm_start None: cold
    assert again.nit == first.nit
    assert np.allclose(again.x, first.x, atol=1e-9 * 2000)


@pytest.mark.parametrize("scenario", ["paper", "paper-ff"])
def test_peer_closed_loop_scores_equal_ipopts(scenario: str) -> None:
    ours = run_case(CaseConfig(solver="ipopt", policy=logistic(1.0), scenario=scenario, steps=60))[
        0
    ]
    peer = run_case(CaseConfig(solver="dompc", policy=logistic(1.0), scenario=scenario, steps=60))[
        0
    ]
    assert peer["failures"] == 0 and peer["violations"] == 0
    assert peer["convergence_time_s"] == ours["convergence_time_s"]
    assert peer["path_rms_m"] == pytest.approx(ours["path_rms_m"], rel=1e-4)
    assert peer["speed_mean"] == pytest.approx(ours["speed_mean"], abs=1e-5)
