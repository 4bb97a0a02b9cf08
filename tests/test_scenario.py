"""Scenario files: defaults, overrides and one-line errors naming the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from formulations.errors import ConfigError
from formulations.scenario import load_scenario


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
    ("[weights]\nQ1 = [1, 2]\n", "weights.Q1: expected 7 entries, got 2"),
    ("[weights]\nR1 = [1, 1, 1, -1]\n", "weights.R1[3]: must be >= 0, got -1.0"),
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
