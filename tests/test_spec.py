"""The split of a scenario into its problem spec and its experiment: a solver's Problem
holds the spec only, so a plant that differs from the model gives it the same problem."""

from __future__ import annotations

import dataclasses

import pytest

from benchmarks.harness.closed_loop import run_closed_loop
from formulations.experiment import Experiment, PlantDisturbance
from formulations.problem import Problem, build_problem
from formulations.scenario import (
    EXPERIMENT_FIELDS,
    SPEC_FIELDS,
    ProblemSpec,
    Scenario,
    load_scenario,
    scaled_vehicle,
)
from formulations.vehicle import VehicleParams
from formulations.weights import LogisticWeight
from solvers.base import Solver

PLANT_NAMES = {f.name for f in dataclasses.fields(Experiment)} - {"dt"}
"""What only the plant and the harness read: no Problem or spec has an attribute of these
names (``dt`` is both's)."""


def _disturbed(nominal: Scenario) -> Scenario:
    """``nominal`` with every experiment field changed: another plant vehicle, a turning
    current, noise, saturation, substeps, start, duration and deadline."""
    return dataclasses.replace(
        nominal, plant_vehicle=scaled_vehicle(VehicleParams(), 1.2),
        plant=PlantDisturbance(current=(0.0, 0.2), current_turn_rate=0.1,
                               noise_std=(0.02,) * 6 + (0.0,), thrust_limit=500.0),
        plant_substeps=4, duration_s=7.0, deadline_ms=50.0,
    )  # fmt: skip


def test_a_plant_unlike_the_model_gives_the_solver_the_same_problem() -> None:
    nominal = load_scenario("paper-ff")
    disturbed = _disturbed(nominal)
    assert disturbed.experiment != nominal.experiment
    a, b = build_problem(nominal), build_problem(disturbed)
    assert a.spec == b.spec == nominal.spec
    assert a.graph_key == b.graph_key and a.objectives is b.objectives
    for problem in (a, b):
        assert not hasattr(problem, "scenario") and not hasattr(problem, "experiment")
        assert not any(hasattr(problem, name) or hasattr(problem.spec, name)
                       for name in PLANT_NAMES)  # fmt: skip


@pytest.mark.parametrize("name", ["current", "turning-current", "mismatch+20", "mismatch-20",
                                  "noise", "thrust-500N"])  # fmt: skip
def test_the_disturbed_named_scenarios_have_paper_ff_spec(name: str) -> None:
    """The scenarios that differ from paper-ff in the plant only give a solver paper-ff's
    problem (the name apart)."""
    scenario = load_scenario(name)
    assert dataclasses.replace(scenario.spec, name="paper-ff") == load_scenario("paper-ff").spec
    assert scenario.experiment != load_scenario("paper-ff").experiment


def test_the_spec_and_the_experiment_hold_every_field_of_the_scenario() -> None:
    """Every scenario field belongs to one of the two (``dt`` to both), and the two give the
    scenario back."""
    fields = [f.name for f in dataclasses.fields(Scenario)]
    assert sorted({*SPEC_FIELDS, *EXPERIMENT_FIELDS}) == sorted(fields)
    assert set(SPEC_FIELDS) & set(EXPERIMENT_FIELDS) == {"dt"}
    for scenario in (_disturbed(load_scenario("paper-ff")), load_scenario("vehicle-otter")):
        spec, experiment = scenario.spec, scenario.experiment
        values = {**{k: getattr(spec, k) for k in SPEC_FIELDS},
                  **{k: getattr(experiment, k) for k in EXPERIMENT_FIELDS}}  # fmt: skip
        assert Scenario(**values) == scenario
        assert experiment.initial_state == scenario.initial_state
    assert build_problem(spec).spec is spec


def test_a_spec_validates_its_own_fields() -> None:
    from formulations.errors import ConfigError

    with pytest.raises(ConfigError, match="horizon: must be an integer >= 1"):
        ProblemSpec(horizon=0)
    with pytest.raises(ConfigError, match="duration_s: shorter than one sampling period"):
        Experiment(duration_s=0.01)


def test_the_closed_loop_refuses_an_experiment_of_another_sampling_period(
    paper: Problem, ipopt: Solver
) -> None:
    with pytest.raises(ValueError, match="dt"):
        run_closed_loop(paper, Experiment(dt=0.05), ipopt, LogisticWeight(1.0), steps=1)


@pytest.mark.parametrize("name", ["paper", "circle-centre", "figure-eight", "spline"])
def test_the_state_on_the_path_is_there_along_it_at_the_desired_surge(name: str) -> None:
    """The set-up state of a spec: on the path's first point, heading along the tangent
    (the heading error there is zero), at ``surge_ref``, without sway or yaw rate."""
    import numpy as np

    from formulations.spec import state_on_path

    spec = load_scenario(name).spec
    x, y, psi, u, v, r, s = state_on_path(spec)
    p, dp, _ = spec.path.geometry(spec.path.s_min)
    assert (x, y, s) == (float(p[0]), float(p[1]), spec.path.s_min)
    tangent = np.array(dp).ravel() / np.linalg.norm(np.array(dp))
    assert np.allclose([np.cos(psi), np.sin(psi)], tangent, atol=1e-12)
    assert (u, v, r) == (spec.surge_ref, 0.0, 0.0)
