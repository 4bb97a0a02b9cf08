"""Offset-free path following under current: the observer's estimate from the measured
states, the prediction model that carries it, and the closed loop with and without it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.harness.ocean_current_observer import CurrentObserver
from benchmarks.harness.plant import Plant
from benchmarks.policies.policy_spec import logistic
from formulations.errors import ConfigError
from formulations.problem import build_problem
from formulations.scenario import PlantDisturbance, load_scenario, scenario_from_mapping

TURNING = PlantDisturbance(current=(0.0, 0.2), current_turn_rate=0.1)


def _estimates(plant: PlantDisturbance, steps: int) -> tuple[np.ndarray, float]:
    """The observer's estimates over ``steps`` periods of a vehicle under a constant, turning
    thrust (surge, sway and yaw all moving), and the current at the end (earth frame)."""
    scenario = dataclasses.replace(load_scenario("paper-ff"), plant=plant)
    truth = Plant(scenario.experiment)
    observer = CurrentObserver(scenario.dt)
    out = []
    for _ in range(steps):
        out.append(observer.update(truth.measure()))
        truth.step(np.array([300.0, 50.0, 20.0, 1.0]))
    return np.array(out), steps * scenario.dt


def test_the_observer_recovers_a_steady_current_from_a_manoeuvring_vehicle() -> None:
    est, _ = _estimates(PlantDisturbance(current=(0.1, -0.2)), 60)
    assert np.all(est[0] == 0.0)  # one measurement says nothing yet
    assert est[-1] == pytest.approx([0.1, -0.2], abs=2e-3)


def test_the_observer_follows_a_turning_current_with_its_lag() -> None:
    est, T = _estimates(TURNING, 100)
    # the estimate at t lags the current by about the filter's time constant
    lagged = 0.2 * np.array([-math.sin(0.1 * (T - 0.1 - 0.5)), math.cos(0.1 * (T - 0.1 - 0.5))])
    assert est[-1] == pytest.approx(lagged, abs=5e-3)


def test_the_prediction_model_carries_the_current_only_when_asked() -> None:
    plain = build_problem(load_scenario("current"))
    ofs = build_problem(load_scenario("current-ofs"))
    assert plain.nx == 7 and not plain.estimates_current
    assert ofs.nx == 9 and ofs.estimates_current
    xi7 = np.array([1.0, 2.0, 0.3, 0.8, 0.1, 0.05, 1.0])
    w = np.array([100.0, 0.0, 0.0, 1.0])
    assert np.array_equal(plain.augment(xi7, np.array([0.1, 0.2])), xi7)
    xi9 = ofs.augment(xi7, np.array([0.1, 0.2]))
    d7, d9 = np.asarray(plain.ode(xi7, w)).ravel(), np.asarray(ofs.ode(xi9, w)).ravel()
    assert d9[:2] == pytest.approx(d7[:2] + np.array([0.1, 0.2]), abs=1e-15)  # moved by the current
    assert np.array_equal(d9[2:7], d7[2:]) and np.all(d9[7:] == 0.0)
    # the costs weigh the vehicle only: the estimate changes them through the motion alone
    U = np.tile(w, (ofs.N, 1))
    assert ofs.evaluate(ofs.augment(xi7), U, 0.7) == pytest.approx(plain.evaluate(xi7, U, 0.7))


def test_estimate_current_is_validated() -> None:
    with pytest.raises(ConfigError, match="estimate_current: expected true or false, got 1"):
        scenario_from_mapping({"estimate_current": 1})
    assert scenario_from_mapping({"base": "current", "estimate_current": True}).estimate_current


@pytest.mark.slow
def test_with_the_estimate_the_vehicle_converges_under_current() -> None:
    """Without the estimate the 0.2 m/s current leaves a steady offset above 5 cm; with it
    pmp converges as fast as on the undisturbed paper-ff, to a path RMS within twice it."""
    runs = {s: run_case(CaseConfig(solver="pmp", policy=logistic(1.0), scenario=s, steps=100))[0]
            for s in ("paper-ff", "current", "current-ofs", "turning-current-ofs")}  # fmt: skip
    assert runs["current"]["convergence_time_s"] is None
    nominal = runs["paper-ff"]
    for name in ("current-ofs", "turning-current-ofs"):
        assert runs[name]["convergence_time_s"] <= nominal["convergence_time_s"] + 0.5
        assert runs[name]["path_rms_m"] <= 2.0 * nominal["path_rms_m"]
        assert runs[name]["failures"] == 0
