"""The horizon study and the C export on each named vehicle but the Falcon (``make
bench-full``, :mod:`benchmarks.studies.vehicle_studies`): the studies' commands, a vehicle's
horizon run and its report tables, and the exported C closed loop of each vehicle equal to
the Python-called one."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.policies.policy_spec import logistic
from benchmarks.studies.horizon import horizon_study
from benchmarks.studies.registry import core_names, studies
from benchmarks.studies.vehicle_studies import PER_VEHICLE_DIR, vehicles
from formulations.named_vehicles import NAMED_VEHICLES
from reports.sections.per_vehicle import per_vehicle_tables
from solvers.reference import SolverRef
from tests.tolerances import EXPORT_TRAJECTORY_ABS

ROOT = Path(__file__).resolve().parents[1]
STATES = ["x", "y", "psi", "u", "v", "r", "s"]
EXPORT_STEPS = 40
"""Closed-loop steps of the vehicles' export test: the approach to the path."""


def cli(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)  # fmt: skip


def test_the_vehicle_studies_run_in_bench_full_on_every_vehicle_but_the_falcon() -> None:
    found = {s.name: s for s in studies()}
    assert vehicles() == [n for n in NAMED_VEHICLES if n != "falcon"] and vehicles()
    for name, command in (("horizon-vehicles", "horizon"), ("export-vehicles", "export")):
        study = found[name]
        assert name not in core_names().split(","), name  # make bench-full only
        argv = study.commands("OUT")
        assert [a[0] for a in argv] == [command] * len(vehicles())
        assert [a[a.index("--scenario") + 1] for a in argv] == [f"vehicle-{v}" for v in vehicles()]
        assert all(f"OUT/{PER_VEHICLE_DIR}/" in a[-1] for a in argv)
        assert len(study.files) == len(vehicles())
        assert study.setups is None  # compile-ahead stops before the paper horizon study
    assert found["horizon-vehicles"].order > found["horizon"].order
    assert found["export-vehicles"].order > found["export"].order


def test_a_vehicle_horizon_run_and_its_report_tables(tmp_path: Path) -> None:
    """``horizon`` on vehicle-otter (its two inputs) records the scenario; the per-vehicle
    section titles the table with the vehicle and the scenario."""
    folder = tmp_path / PER_VEHICLE_DIR / "otter"
    table = horizon_study(folder, steps=3, horizons=(10, 20), workers=1, passes=1,
                          solvers=((SolverRef("pmp"), None),),
                          scenario="vehicle-otter")  # fmt: skip
    assert list(table.N) == [10, 20] and set(table.scenario) == {"vehicle-otter"}
    assert (table.failures == 0).all() and (table.median_ms > 0).all()
    stored = pd.read_csv(folder / "horizon.csv")
    assert set(stored.scenario) == {"vehicle-otter"}
    tables = per_vehicle_tables(tmp_path)
    assert [t["id"] for t in tables] == ["horizon-otter"]
    assert tables[0]["title"].startswith("Vehicle otter: Median solve time per step")
    assert "Scenario vehicle-otter from its start" in tables[0]["title"]
    assert [row[0] for row in tables[0]["rows"]] == ["pmp"]
    assert per_vehicle_tables(tmp_path / "nothing") == []


def test_horizon_refuses_an_unknown_scenario(tmp_path: Path) -> None:
    done = cli("horizon", "--scenario", "vehicle-nope", "--out", str(tmp_path / "h"))
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --scenario: unknown name 'vehicle-nope'")
    assert not (tmp_path / "h").exists()


@pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None,
                    reason="needs gcc and make")  # fmt: skip
@pytest.mark.slow
# the underactuated vehicle: its number of inputs differs from the Falcon's, whose export
# tests/test_export.py covers (the supply ship has the Falcon's three inputs); one vehicle
# keeps make test within CI's time
@pytest.mark.parametrize("vehicle", ["otter"])
def test_the_export_builds_and_runs_each_vehicle(tmp_path: Path, vehicle: str) -> None:
    """export pmp-rt on vehicle-NAME (its own number of inputs), ``make``, ``closed_loop``:
    the trajectory of ``run --solver pmp-rt --scenario vehicle-NAME``."""
    scenario = f"vehicle-{vehicle}"
    out = tmp_path / vehicle
    done = cli("export", "--solver", "pmp-rt", "--scenario", scenario, "--steps",
               str(EXPORT_STEPS), "--out", str(out))  # fmt: skip
    assert done.returncode == 0, done.stderr
    build = subprocess.run(["make", "-C", str(out), "-j2"], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    run = subprocess.run([str(out / "closed_loop")], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    c = pd.read_csv(out / "steps.csv")
    _, py, _ = run_case(CaseConfig(solver="pmp-rt", policy=logistic(1.0), scenario=scenario,
                                   steps=EXPORT_STEPS))  # fmt: skip
    assert len(c) == len(py) == EXPORT_STEPS + 1
    np.testing.assert_allclose(c[STATES].to_numpy(), py[STATES].to_numpy(), rtol=0,
                               atol=EXPORT_TRAJECTORY_ABS)  # fmt: skip
    assert list(c.status.fillna("")) == list(py.status.fillna(""))
