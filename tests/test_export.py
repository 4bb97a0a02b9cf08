"""The controller as standalone C (``python -m benchmarks export``, docs/solvers.md): the
exported library with its C closed loop runs the paper scenario as the Python-called
solver does, and only solvers that declare it can be exported."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.harness.io import write_json
from benchmarks.harness.scores import path_distance
from benchmarks.harness.trace import STEP_COLUMNS
from benchmarks.policies.policy_spec import logistic
from formulations.problem import build_problem
from formulations.scenario import load_scenario
from formulations.weights import LogisticWeight
from reports.render import export_timing_table
from solvers.registry import REGISTRY, solver_instance
from tests.tolerances import EXPORT_TRAJECTORY_ABS

ROOT = Path(__file__).resolve().parents[1]
STATES = ["x", "y", "psi", "u", "v", "r", "s"]

needs_gcc = pytest.mark.skipif(
    shutil.which("gcc") is None or shutil.which("make") is None, reason="needs gcc and make"
)


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


@needs_gcc
@pytest.mark.slow
@pytest.mark.parametrize("solver", ["pmp-rt", "pmp"])
def test_exported_closed_loop_equals_the_python_one(tmp_path: Path, solver: str) -> None:
    """export, ``make -C DIR``, ``DIR/closed_loop``: its steps.csv has the columns of
    ``run`` and the trajectory of ``run --solver SOLVER`` (paper, beta = 1); its weight
    and path error are the Python functions' to the last bit."""
    out = tmp_path / solver
    done = cli("export", "--solver", solver, "--out", str(out))
    assert done.returncode == 0, done.stderr
    build = subprocess.run(["make", "-C", str(out), "-j2"], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    # run from elsewhere: the file lands next to the executable
    run = subprocess.run([str(out / "closed_loop")], cwd=tmp_path, capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    assert "median" in run.stdout and "max" in run.stdout
    c = pd.read_csv(out / "steps.csv")
    assert list(c.columns) == STEP_COLUMNS
    _, py, _ = run_case(CaseConfig(solver=solver, policy=logistic(1.0)))
    assert len(c) == len(py) == 201
    np.testing.assert_allclose(c[STATES].to_numpy(), py[STATES].to_numpy(), rtol=0,
                               atol=EXPORT_TRAJECTORY_ABS)  # fmt: skip
    assert list(c.status.fillna("")) == list(py.status.fillna(""))
    assert list(c.iterations.dropna()) == list(py.iterations.dropna())
    # the generated weight and path distance on the C run's own states: the Python
    # functions' bits (the same CasADi instructions, libm, no fused multiply-add)
    problem = build_problem(load_scenario("paper"))
    states = c[STATES].to_numpy()
    alpha = [LogisticWeight(1.0).alpha(problem, problem.wrap_heading(x)) for x in states[:-1]]
    np.testing.assert_array_equal(c.alpha.to_numpy()[:-1], alpha)
    error, _ = path_distance(load_scenario("paper").path, states[:, :2])
    np.testing.assert_array_equal(c.path_error.to_numpy(), error)
    times = c.solve_time_s.to_numpy()[:-1]
    assert np.all(np.isfinite(times)) and np.all(times > 0)


@needs_gcc
@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["figure-eight", "circle-centre", "line"])
def test_generated_weight_and_distance_on_other_paths(tmp_path: Path, scenario: str) -> None:
    """On the figure-eight (the grid search), the circle (its closed form) and the line,
    the exported weight and path error equal the Python functions' on the C run's states
    to the last bit."""
    out = tmp_path / scenario
    done = cli("export", "--solver", "pmp-rt", "--scenario", scenario, "--steps", "5",
               "--out", str(out))  # fmt: skip
    assert done.returncode == 0, done.stderr
    build = subprocess.run(["make", "-C", str(out), "-j2"], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    subprocess.run([str(out / "closed_loop")], capture_output=True, timeout=60)
    c = pd.read_csv(out / "steps.csv")
    definition = load_scenario(scenario)
    problem = build_problem(definition)
    states = c[STATES].to_numpy()
    alpha = [LogisticWeight(1.0).alpha(problem, problem.wrap_heading(x)) for x in states[:-1]]
    np.testing.assert_array_equal(c.alpha.to_numpy()[:-1], alpha)
    error, _ = path_distance(definition.path, states[:, :2])
    np.testing.assert_array_equal(c.path_error.to_numpy(), error)


def test_the_library_is_self_contained(tmp_path: Path) -> None:
    """The library includes only the C standard library's math, float and string headers
    (no Python, no CasADi), allocates nothing, and its header declares the API."""
    out = tmp_path / "rt"
    assert cli("export", "--solver", "pmp-rt", "--steps", "3", "--out", str(out)).returncode == 0
    library = {p.name: p.read_text() for p in out.glob("mompc_*") if p.suffix in (".c", ".h")}
    assert {"mompc_controller.c", "mompc_controller.h", "mompc_fn_iteration.c"} <= set(library)
    for name, text in library.items():
        system = set(re.findall(r"#include <([^>]+)>", text))
        assert system <= {"math.h", "float.h", "string.h"}, (name, system)
        assert "malloc" not in text, name
    header = library["mompc_controller.h"]
    for api in ("mompc_init", "mompc_reset", "mompc_step", "mompc_set_warm_start"):
        assert f"{api}(" in header
    assert "#define SIM_STEPS 3" in (out / "closed_loop_config.h").read_text()
    assert (out / "Makefile").is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--solver", "ipopt"), "error: --solver: 'ipopt' cannot be exported as C (exportable: "),
        (("--solver", "pmq"), "error: --solver: unknown solver 'pmq'"),
        (("--solver", "pmp-rt", "--beta", "0"), "error: --beta: must be a positive finite number"),
        (("--solver", "pmp-rt", "--scenario", "noise"),
         "error: --scenario: 'noise' has measurement noise"),
        (("--solver", "pmp-rt", "--steps", "0"), "error: --steps: expected an integer"),
    ],
)  # fmt: skip
def test_bad_export_input(tmp_path: Path, args: tuple[str, ...], message: str) -> None:
    """One line ``error: ...``, exit status 2, nothing written."""
    out = tmp_path / "out"
    done = cli("export", *args, "--out", str(out))
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), done.stderr
    assert not out.exists()


def test_report_table_of_the_export_timing(tmp_path: Path) -> None:
    """The report's table reads DIR/export/export_timing.json when it is there."""
    assert export_timing_table(tmp_path) is None
    write_json(tmp_path / "export" / "export_timing.json", {
        "solver": "pmp-rt", "scenario": "paper", "beta": 1.0, "steps": 200,
        "c_median_ms": 0.01, "c_max_ms": 0.05, "c_first_ms": 0.3, "c_failed_steps": 0,
        "python_median_ms": 0.06, "python_max_ms": 0.2, "python_first_ms": 1.0,
        "python_failed_steps": 0, "max_position_difference_m": 0.0, "compiler": "gcc 12 -O2",
    })  # fmt: skip
    table = export_timing_table(tmp_path)
    assert table is not None
    assert table["rows"][0][:3] == ["C library (mompc_step)", "0.0100", "0.17"]
    assert table["rows"][1][:3] == ["Python-called (solve)", "0.0600", "1.00"]
    assert "pmp-rt on paper" in table["title"] and "0.0e+00 m" in table["title"]
    # beside the real-time peers' own core time on the same case (the others are left out)
    runs = pd.DataFrame({"solver_label": ["rt-peer", "rt-peer", "exact-peer", "ours"],
                         "scenario": ["paper", "paper", "paper", "paper"],
                         "policy": ["logistic"] * 4, "beta": [1.0, 1.0, 1.0, 1.0],
                         "solver_peer": [True, True, True, False],
                         "solver_realtime": [True, True, False, True],
                         "core_time_median_ms": [0.04, 0.06, 0.1, 0.01]})  # fmt: skip
    rows = export_timing_table(tmp_path, runs)["rows"]  # type: ignore[index]
    assert len(rows) == 3 and rows[2][:3] == ["rt-peer: its own core time (peer, real-time)",
                                              "0.0500", "C library / this: 0.20"]  # fmt: skip


def test_exportable_solvers_implement_the_contract() -> None:
    """Every registry entry that declares ``exportable`` has a native controller (the CLI
    reads the declaration only)."""
    exportable = [name for name, spec in REGISTRY.items() if spec.exportable]
    assert {"pmp", "pmp-rt"} <= set(exportable)
    for name in exportable:
        assert callable(getattr(solver_instance(name), "native_controller", None)), name


def test_measure_times_both_controllers_under_the_protocol(tmp_path: Path) -> None:
    """``export --measure``: both controllers timed in passes on one pinned CPU after a
    discarded run of each; the C step's ratio to the Python-called one per pass, the
    same trajectory; this process's CPUs restored."""
    from benchmarks.studies.export_c import export_controller, measure_export

    before = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    export_controller("pmp-rt", tmp_path, steps=20)
    timing = measure_export(tmp_path, "pmp-rt", steps=20, passes=2)
    assert timing["passes"] == 2 and timing["c_steps"] == 20
    lo, hi = timing["c_median_range_ms"]
    assert 0 < lo <= timing["c_median_ms"] <= hi
    assert timing["c_over_python"] > 0 and timing["max_position_difference_m"] < 1e-6
    if before is not None:
        assert os.sched_getaffinity(0) == before
