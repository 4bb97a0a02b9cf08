"""The vehicle axis: ``vehicles`` in suite configs, the row's ``vehicle``, the leaderboard
per vehicle and the convergence radius that scales with the vehicle's length."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomllib

from benchmarks.cli.main import main
from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.harness.scores import CONVERGENCE_RADIUS_M, scenario_radius_m
from benchmarks.harness.suite import run_suite
from benchmarks.harness.suite_config import CONFIG_DIR, load_suite_config
from benchmarks.policies.policy_spec import logistic
from benchmarks.studies.registry import core_names, study_names
from formulations.errors import ConfigError
from formulations.named_vehicles import NAMED_VEHICLES, SUPPLY_LENGTH
from formulations.scenario import load_scenario
from formulations.vehicle import VehicleParams, as_matrix_vehicle
from formulations.vehicle_identity import (
    CUSTOM,
    convergence_radius_m,
    vehicle_length_m,
    vehicle_name,
)
from reports.common import prepare
from reports.render import render_report
from reports.vehicles import kendall_tau, ranking_change, vehicle_leaderboards
from solvers.registry import REGISTRY


def _config(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "c.toml"
    path.write_text('solvers = ["ipopt"]\npolicies = [{kind = "logistic", beta = 1.0}]\n' + body)
    return path


def test_vehicles_add_each_vehicles_scenario_to_the_scenarios(tmp_path: Path) -> None:
    cases = load_suite_config(_config(tmp_path, 'scenarios = ["paper"]\nvehicles = '
                                      '["supply"]\n')).cases  # fmt: skip
    assert [(c.scenario, c.vehicle) for c in cases] == [("paper", "falcon"),
                                                        ("vehicle-supply", "supply")]  # fmt: skip
    every = load_suite_config(_config(tmp_path, 'vehicles = "all"\n')).cases
    assert [c.vehicle for c in every] == list(NAMED_VEHICLES)
    beyond = load_suite_config(_config(tmp_path, 'vehicles = "all-but-falcon"\n')).cases
    assert [c.vehicle for c in beyond] == [n for n in NAMED_VEHICLES if n != "falcon"]


@pytest.mark.parametrize(("body", "message"), [
    ('vehicles = ["suply"]\n', "config: vehicles: unknown vehicle 'suply' (known: falcon, "
                               "supply"),
    ('vehicles = ["suply"]\n', "did you mean 'supply'?"),
    ('vehicles = "some"\n', "vehicles must be a non-empty list of vehicle names or one of"),
    ('vehicles = []\n', "vehicles must be a non-empty list"),
    ('vehicles = ["supply", "supply"]\n', "repeated vehicle"),
    ('scenarios = ["vehicle-supply"]\nvehicles = ["supply"]\n', "also in scenarios"),
    ('seeds = [0]\n', "scenarios must be a non-empty list"),
])  # fmt: skip
def test_bad_vehicles_are_refused(tmp_path: Path, body: str, message: str) -> None:
    with pytest.raises(ConfigError, match=None) as err:
        load_suite_config(_config(tmp_path, body))
    assert message in str(err.value)


def test_an_unknown_vehicle_is_one_line_and_a_nonzero_exit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = _config(tmp_path, 'vehicles = ["suply"]\n')
    assert main(["suite", "--config", str(config), "--out", str(tmp_path / "out")]) != 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "did you mean 'supply'" in err


def test_a_scenarios_vehicle_is_its_prediction_vehicle(tmp_path: Path) -> None:
    assert vehicle_name(load_scenario("mismatch+20").vehicle) == "falcon"  # plant only
    assert vehicle_name(as_matrix_vehicle(VehicleParams())) == "falcon"
    assert vehicle_name(load_scenario("vehicle-supply").vehicle) == "supply"
    file = tmp_path / "heavy.toml"
    file.write_text('base = "paper"\n[vehicle]\nm = 139.2\n')
    assert CaseConfig("ipopt", policy=logistic(1.0), scenario=str(file)).vehicle == CUSTOM


def test_the_convergence_radius_is_five_percent_of_the_vehicles_length() -> None:
    assert convergence_radius_m(VehicleParams()) == CONVERGENCE_RADIUS_M == 0.05
    supply = NAMED_VEHICLES["supply"].vehicle
    assert convergence_radius_m(supply) == pytest.approx(0.05 * SUPPLY_LENGTH)
    assert scenario_radius_m(load_scenario("vehicle-supply")) == pytest.approx(3.81)
    for named in NAMED_VEHICLES.values():  # every named vehicle has a length
        assert named.length_m > 0 and math.isfinite(named.length_m)
    # a custom vehicle keeps the length of the named vehicle nearest in surge inertia
    assert vehicle_length_m(VehicleParams(m=139.2)) == 1.0
    heavier = dataclasses.replace(
        supply, D_linear=tuple(tuple(2 * v for v in row) for row in supply.D_linear)
    )  # type: ignore[arg-type]
    assert vehicle_name(heavier) == CUSTOM and vehicle_length_m(heavier) == SUPPLY_LENGTH


def test_a_supply_run_converges_within_its_own_radius() -> None:
    """The same run scored against the supply vessel's 3.81 m radius: converged at the
    instant from which its path error stays below 3.81 m (the Falcon's 5 cm would not
    do: its path error is larger than that at the end of 6 steps)."""
    summary, steps, _ = run_case(
        CaseConfig("ipopt", policy=logistic(1.0), scenario="vehicle-supply", steps=6)
    )
    assert summary["vehicle"] == "supply"
    assert summary["convergence_radius_m"] == pytest.approx(3.81)
    error = steps.path_error.to_numpy(float)
    inside = error < 3.81
    first = next(k for k in range(len(error)) if inside[k:].all())
    assert summary["convergence_time_s"] == pytest.approx(steps.t[first])
    assert error[-1] > CONVERGENCE_RADIUS_M


def test_the_vehicles_study_runs_the_registered_solvers_but_sqp_gn_on_the_other_vehicles() -> None:
    doc = tomllib.loads((CONFIG_DIR / "vehicles.toml").read_text())
    assert doc["solvers"] == [s for s in REGISTRY if s != "sqp-gn"]
    assert doc["vehicles"] == "all-but-falcon" and len(doc["policies"]) == 2
    assert "run_timeout_s" not in doc
    assert "vehicles" in study_names() and "vehicles" not in core_names().split(",")


def _points(order: list[str], success: dict[str, float] | None = None) -> list[dict[str, object]]:
    return [{"label": s, "success": (success or {}).get(s, 1.0)} for s in order]


def test_the_ranking_change_is_computed_from_the_two_orders() -> None:
    base = _points(["a", "b", "c", "d"])
    same = ranking_change(base, _points(["a", "b", "c", "d"]), "supply", "falcon")
    assert "the same order as on falcon, a the fastest" in same
    moved = ranking_change(base, _points(["c", "a", "b"], {"b": 0.4}), "supply", "falcon")
    assert "c the fastest here, a on falcon" in moved
    assert "largest moves c 3rd -> 1st, a 1st -> 2nd, b 2nd -> 3rd" in moved
    assert (
        "every run a success on falcon but not here (success rate, lowest first): b (0.40)" in moved
    )
    assert "ranked on falcon, not here: d" in moved
    assert kendall_tau(["a", "b", "c"], ["c", "b", "a"]) == -1.0
    assert kendall_tau(["a", "b", "c"], ["c", "a", "b"]) == pytest.approx(-1 / 3)


def test_a_solver_without_scored_runs_on_a_vehicle_keeps_its_row(tmp_path: Path) -> None:
    rows = []
    for vehicle, scenario in (("falcon", "paper"), ("supply", "vehicle-supply")):
        for label, ms in (("ref", 2.0), ("fast", 0.5)):
            status = "error" if (vehicle, label) == ("supply", "fast") else "ok"
            rows.append(
                {
                    "solver": label,
                    "solver_label": label,
                    "scenario": scenario,
                    "vehicle": vehicle,
                    "policy": "logistic",
                    "alpha": np.nan,
                    "beta": 1.0,
                    "status": status,
                    "message": "RuntimeError: boom",
                    "path_rms_m": 0.01,
                    "path_max_m": 0.02,
                    "effort": 1.0,
                    "speed_rms": 0.1,
                    "failures": 0,
                    "solve_median_ms": ms,
                    "success": status == "ok",
                    "steps": 10,
                    "solver_reference": label == "ref",
                    "solver_peer": label == "ref",
                }
            )
    boards = vehicle_leaderboards(prepare(pd.DataFrame(rows)), tmp_path)
    assert boards is not None and [b["vehicle"] for b in boards] == ["falcon", "supply"]
    supply = {r[0]: r for r in boards[1]["rows"]}
    assert "not ranked: 1 error: RuntimeError: boom" in supply["fast"]
    assert "ranked on falcon, not here: fast" in boards[1]["change"]
    assert vehicle_leaderboards(prepare(pd.DataFrame(rows[:2])), tmp_path) is None


@pytest.mark.slow
def test_a_two_vehicle_report_ranks_per_vehicle(tmp_path: Path) -> None:
    """Two real solvers, the paper and the supply vessel, a few steps each: every row has
    its vehicle, the report one leaderboard per vehicle, the Falcon's first."""
    config = tmp_path / "c.toml"
    config.write_text('solvers = ["ipopt", "pmp"]\nscenarios = ["paper"]\nvehicles = '
                      '["supply"]\nsteps = 4\npolicies = [{kind = "fixed", alpha = 0.5}, '
                      '{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    out = tmp_path / "out"
    table = run_suite(list(load_suite_config(config).cases), out, workers=1)
    assert dict(zip(table.scenario, table.vehicle, strict=True)) == {
        "paper": "falcon", "vehicle-supply": "supply"}  # fmt: skip
    md = render_report(out)[0].read_text()
    board = md[md.index("## Leaderboard") : md.index("## The paper's claims")]
    assert board.index("Vehicle falcon (4 runs") < board.index("Vehicle supply (4 runs")
    assert "From falcon to supply: over the 2 solvers ranked on both" in board
    html = (out / "report.html").read_text()
    assert 'id="leaderboard-supply"' in html and "From falcon to supply" in html
