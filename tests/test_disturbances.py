"""Plant-only disturbances and mismatch: current, turning current, seeded noise, actuator
saturation, scaled coefficients; and the seeded Monte-Carlo initial conditions."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from benchmarks.harness.cases import CaseConfig, initial_state, run_case
from benchmarks.harness.plant import Plant
from benchmarks.policies.policy_spec import logistic
from formulations.errors import ConfigError
from formulations.problem import build_problem
from formulations.scenario import (
    HYDRODYNAMIC,
    PlantDisturbance,
    Scenario,
    load_scenario,
    scenario_from_mapping,
)

AT_REST = (0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0)


def _drift(plant: PlantDisturbance, steps: int) -> np.ndarray:
    scenario = Scenario(initial_state=AT_REST, plant=plant)
    p = Plant(scenario.experiment)
    for _ in range(steps):
        p.step(np.zeros(4))
    return p.state


def test_constant_current_carries_a_vehicle_at_rest() -> None:
    state = _drift(PlantDisturbance(current=(0.1, -0.2)), 50)  # 5 s, no thrust
    assert state[:2] == pytest.approx([0.5, -1.0], abs=1e-12)
    assert state[2:] == pytest.approx(AT_REST[2:], abs=1e-12)  # relative velocities stay 0


def test_turning_current_follows_its_arc() -> None:
    omega, T = 0.1, 5.0
    state = _drift(PlantDisturbance(current=(0.0, 0.2), current_turn_rate=omega), 50)
    # V(t) = 0.2 (-sin wt, cos wt): the integral from 0 to T
    expected = [0.2 * (math.cos(omega * T) - 1) / omega, 0.2 * math.sin(omega * T) / omega]
    assert state[:2] == pytest.approx(expected, abs=1e-9)


def test_noise_is_seeded_and_never_touches_the_truth() -> None:
    scenario = load_scenario("noise")
    a, b, c = (
        Plant(scenario.experiment, seed=1),
        Plant(scenario.experiment, seed=1),
        Plant(scenario.experiment, seed=2),
    )
    ma, mb, mc = a.measure(), b.measure(), c.measure()
    assert np.array_equal(ma, mb) and not np.array_equal(ma, mc)
    assert np.array_equal(a.state, np.array(scenario.initial_state))
    draws = np.array([a.measure() - a.state for _ in range(4000)])
    assert draws.std(axis=0) == pytest.approx(scenario.plant.noise_std, rel=0.1, abs=1e-12)
    assert np.all(draws[:, 6] == 0.0)  # s is the controller's own


def test_noisy_runs_reproduce_by_seed() -> None:
    one = run_case(
        CaseConfig(solver="pmp", policy=logistic(1.0), scenario="noise", steps=20, seed=3)
    )[1]
    two = run_case(
        CaseConfig(solver="pmp", policy=logistic(1.0), scenario="noise", steps=20, seed=3)
    )[1]
    other = run_case(
        CaseConfig(solver="pmp", policy=logistic(1.0), scenario="noise", steps=20, seed=4)
    )[1]
    timing = ["solve_time_s"]  # wall time is the only thing allowed to differ
    assert one.drop(columns=timing).equals(two.drop(columns=timing))
    assert not np.allclose(one.x.to_numpy(), other.x.to_numpy())


def test_thrust_saturates_in_the_plant_only() -> None:
    scenario = load_scenario("thrust-500N")
    plant = Plant(scenario.experiment)
    assert plant.actuate(np.array([2000.0, -900.0, 300.0, 1.5])) == pytest.approx(
        [500.0, -500.0, 300.0, 1.5]
    )
    assert build_problem(scenario).ub[:3] == pytest.approx([2000.0, 2000.0, 900.0])


def test_mismatch_scales_the_plant_not_the_model() -> None:
    nominal, heavy = load_scenario("paper-ff"), load_scenario("mismatch+20")
    assert heavy.vehicle == nominal.vehicle
    for name in HYDRODYNAMIC:
        assert getattr(heavy.plant_vehicle, name) == pytest.approx(
            1.2 * getattr(nominal.vehicle, name)
        )
    assert heavy.plant_vehicle.m == nominal.vehicle.m


def test_plant_table_in_a_scenario_file() -> None:
    s = scenario_from_mapping({"plant": {"current": [0.1, 0.0], "thrust_limit": 800.0}})
    assert s.plant.current == (0.1, 0.0) and s.plant.thrust_limit == 800.0
    with pytest.raises(ConfigError, match=r"plant\.wind: unknown key"):
        scenario_from_mapping({"plant": {"wind": 1.0}})
    with pytest.raises(ConfigError, match=r"plant\.noise_std: must be >= 0"):
        scenario_from_mapping({"plant": {"noise_std": [-1, 0, 0, 0, 0, 0, 0]}})
    with pytest.raises(ConfigError, match=r"plant\.thrust_limit: must be a positive number"):
        scenario_from_mapping({"plant": {"thrust_limit": 0}})


def test_monte_carlo_initial_states_are_seeded_draws() -> None:
    scenario = load_scenario("paper-ff")
    cases = [CaseConfig(solver="pmp", policy=logistic(1.0), scenario="paper-ff", seed=k,
                        initial_offset_m=3.0, initial_heading="any")
             for k in range(200)]  # fmt: skip
    states = np.array([initial_state(c, scenario) for c in cases])
    offsets = np.hypot(states[:, 0] - 0.5, states[:, 1])
    assert offsets.max() <= 3.0 and offsets.max() > 2.8  # fills the disc
    assert np.all(np.abs(states[:, 2]) <= math.pi) and states[:, 2].std() > 1.5
    assert len({tuple(s) for s in states}) == 200
    again = dataclasses.replace(cases[5])
    assert initial_state(cases[5], scenario) == initial_state(again, scenario)
    nominal = CaseConfig(solver="pmp", policy=logistic(1.0), scenario="paper-ff", seed=5)
    assert initial_state(nominal, scenario) == scenario.initial_state
    assert cases[0].label().endswith("/seed=0")
    with pytest.raises(ConfigError, match="initial_offset_m"):
        CaseConfig(solver="pmp", policy=logistic(1.0), initial_offset_m=-1.0)
