"""The time-optimal reaching time: verified by the plant, and a lower bound on every
controller's convergence time."""

from __future__ import annotations

import dataclasses

import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.policies.policy_spec import logistic
from benchmarks.studies.physical_limit import minimum_time
from formulations.scenario import PlantDisturbance, load_scenario


@pytest.fixture(scope="module")
def paper_limit():  # type: ignore[no-untyped-def]
    return minimum_time(load_scenario("paper"))


def test_limit_is_reached_by_the_plant(paper_limit) -> None:  # type: ignore[no-untyped-def]
    assert paper_limit.successes >= 1
    assert 0.1 < paper_limit.time_s < 1.0
    # the optimal thrusts, re-simulated with the plant's RK4, end on the 5 cm tube
    assert paper_limit.verified_error_m == pytest.approx(0.05, abs=1e-4)


def test_no_controller_beats_the_limit(paper_limit) -> None:  # type: ignore[no-untyped-def]
    for solver in ("ipopt", "pmp"):
        summary = run_case(CaseConfig(solver=solver, policy=logistic(1.0), steps=30))[0]
        assert summary["convergence_time_s"] >= paper_limit.time_s


def test_weaker_actuators_take_longer(paper_limit) -> None:  # type: ignore[no-untyped-def]
    weak = minimum_time(dataclasses.replace(
        load_scenario("paper"), plant=PlantDisturbance(thrust_limit=500.0)))  # fmt: skip
    assert weak.time_s > 1.5 * paper_limit.time_s


def test_a_start_on_the_path_needs_no_time() -> None:
    start = (1.0, 0.84147, 0.0, 0.0, 0.0, 0.0, 1.0)
    on_path = dataclasses.replace(load_scenario("paper"), initial_state=start)
    assert minimum_time(on_path).time_s == 0.0
