"""Scenario files: defaults, overrides and one-line errors naming the field."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import tomllib

from formulations.errors import ConfigError
from formulations.scenario import (
    MAX_HORIZON,
    NAMED_SCENARIOS,
    load_scenario,
    scenario_from_mapping,
    scenario_to_mapping,
    scenario_to_toml,
)


def test_named_scenarios() -> None:
    assert load_scenario("paper").input_penalty == "absolute"
    assert load_scenario("paper-ff").input_penalty == "deviation"
    assert load_scenario("paper").steps == 200


def test_file_overrides_base(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text('base = "paper-ff"\nhorizon = 20\n[vehicle]\nm = 120.0\n[path]\namplitude = 2.0\n')
    sc = load_scenario(str(f))
    assert sc.name == "mine" and sc.input_penalty == "deviation" and sc.horizon == 20
    assert sc.vehicle.m == 120.0 and sc.plant_vehicle.m == 120.0
    assert sc.path.amplitude == 2.0  # type: ignore[attr-defined]


@pytest.mark.parametrize(("text", "message"), [
    ("horizon = 0\n", "horizon: must be an integer >= 1, got 0"),
    ("dt = -0.1\n", "dt: must be a positive finite number, got -0.1"),
    ("colour = 1\n", "colour: unknown key"),
    ("[cost_weights]\nQ1 = [1, 2]\n", "cost_weights.Q1: expected 7 entries, got 2"),
    ("[cost_weights]\nR1 = [1, 1, 1, -1]\n", "cost_weights.R1[3]: must be >= 0, got -1.0"),
    ("[bounds]\nlower = [0, -1, -1, 0]\nupper = [0, 1, 1, 2]\n",
     "bounds: lower[0] = 0.0 must be below upper[0] = 0.0"),
    ("[vehicle]\nmass = 3\n", "vehicle.mass: unknown key"),
    ("[path]\nkind = \"spiral\"\n", "path.kind: unknown path 'spiral'"),
    ("input_penalty = \"relative\"\n", "input_penalty: expected one of absolute, deviation"),
    ("initial_state = [0, 0, 0]\n", "initial_state: expected 7 entries, got 3"),
    ("horizon = = 3\n", "scenario: "),
])  # fmt: skip
def test_bad_files_name_the_field(tmp_path: Path, text: str, message: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_scenario(str(f))
    assert message in str(err.value)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("name", list(NAMED_SCENARIOS))
def test_the_resolved_scenario_round_trips(name: str, tmp_path: Path) -> None:
    """Every value written out (plain data and TOML) gives the same scenario back, so the
    run hash, summary.json and the store can hold the scenario itself."""
    scenario = load_scenario(name)
    assert scenario_from_mapping(scenario_to_mapping(scenario)) == scenario
    text = scenario_to_toml(scenario)
    assert scenario_from_mapping(tomllib.loads(text)) == scenario
    f = tmp_path / "resolved.toml"
    f.write_text(text)
    assert load_scenario(str(f)) == scenario


def test_a_file_resolves_base_and_overrides(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text('base = "thrust-500N"\nhorizon = 20\n[vehicle]\nm = 400\n')
    resolved = scenario_to_mapping(load_scenario(str(f)))
    assert resolved["name"] == "mine" and resolved["horizon"] == 20
    assert resolved["input_penalty"] == "deviation"  # from the base
    assert resolved["plant"]["thrust_limit"] == 500.0
    assert resolved["vehicle"]["m"] == resolved["plant_vehicle"]["m"] == 400
    assert "base" not in resolved


@pytest.mark.parametrize(("text", "hint"), [
    ("horizn = 20\n", "bad.toml (known: base, bounds, cost_weights, deadline_ms, dt, duration_s, "),
    ("horizn = 20\n", "did you mean 'horizon'?"),
    ("[vehicle]\nI_Z = 13\n", "did you mean 'I_z'?"),
    ("[cost_weights]\nq1 = [1, 1, 1, 1, 1, 1, 1]\n", "did you mean 'Q1'?"),
    ("[weights]\nQ1 = [1, 1, 1, 1, 1, 1, 1]\n", "weights: unknown key in "),
    ("[weights]\nQ1 = [1, 1, 1, 1, 1, 1, 1]\n", "vehicle); renamed cost_weights"),
    ("[bounds]\nlowr = [0, 0, 0, 0]\n", "did you mean 'lower'?"),
    ("[plant]\ncurent = [0, 0.2]\n", "did you mean 'current'?"),
    ("[path]\namplitud = 2\n", "path.amplitud: unknown key for path kind 'sinusoid' (known: "
     "amplitude, kind, wavenumber); did you mean 'amplitude'?"),
    ('[path]\nkind = "circel"\n', "did you mean 'circle'?"),
    ('base = "paper_ff"\n', "did you mean 'paper-ff'?"),
])  # fmt: skip
def test_unknown_keys_suggest_the_closest(tmp_path: Path, text: str, hint: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_scenario(str(f))
    assert hint in str(err.value)


def test_absurd_horizons_are_bounded() -> None:
    base = load_scenario("paper")
    assert dataclasses.replace(base, horizon=MAX_HORIZON).horizon == MAX_HORIZON
    with pytest.raises(ConfigError, match=f"horizon: at most {MAX_HORIZON} stages, got 2000"):
        dataclasses.replace(base, horizon=2000)
