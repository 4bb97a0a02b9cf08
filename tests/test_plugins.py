"""Solver plugins: a file path and a module spec through run and a suite; one-line errors."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.harness.cases import CaseConfig
from benchmarks.harness.run_task import run_hash
from benchmarks.harness.suite import run_suite
from benchmarks.harness.suite_config import load_suite_config
from benchmarks.policies.policy_spec import logistic
from formulations.errors import ConfigError
from formulations.problem import Problem
from solvers.reference import SolverRef, split_refs
from solvers.registry import check_solver_name, make_solver

ROOT = Path(__file__).resolve().parents[1]
FILE_SPEC = "examples/single_shooting.py:SingleShootingSolver"
MODULE_SPEC = "examples.single_shooting:SingleShootingSolver"


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)  # fmt: skip


@pytest.mark.parametrize("spec", [FILE_SPEC, f"{MODULE_SPEC}[tol=1e-10]"])
def test_plugin_runs_through_run(tmp_path: Path, spec: str) -> None:
    out = tmp_path / "run"
    proc = cli("run", "--solver", spec, "--policy", "logistic", "--beta", "1", "--steps", "12",
               "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["steps"] == 12
    assert summary["solver_settings"]["method"] == "single shooting, scipy L-BFGS-B"
    assert summary["solver_settings"]["tol"] == (1e-10 if "[" in spec else 1e-12)


def test_file_and_module_plugins_run_in_a_suite(tmp_path: Path) -> None:
    config = tmp_path / "plugins.toml"
    config.write_text(f'solvers = ["{FILE_SPEC}", "{MODULE_SPEC}[tol=1e-10]", "ipopt"]\n'
                      'scenarios = ["paper-ff"]\nsteps = 12\n'
                      'policies = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    cases = list(load_suite_config(config).cases)
    table = run_suite(cases, tmp_path / "out", workers=2)
    # both the example, by the name it declares
    assert set(table.solver_label) == {"single-shooting", "single-shooting[tol=1e-10]", "ipopt"}
    assert (table.status == "ok").all(), table[["key", "status", "message"]]
    ipopt = table[table.solver == "ipopt"].path_rms_m.iloc[0]
    for spec in (FILE_SPEC, MODULE_SPEC):
        mine = table[table.solver == spec].path_rms_m.iloc[0]
        assert abs(mine - ipopt) <= 0.05 * ipopt  # the same optimum, to the closed loop


def test_editing_a_plugin_changes_its_runs_identity(tmp_path: Path) -> None:
    """A stored run of a plugin is redone when the plugin's file changes."""
    copy = tmp_path / "mine.py"
    shutil.copy(ROOT / "examples" / "single_shooting.py", copy)
    case = CaseConfig(solver=f"{copy}:SingleShootingSolver", policy=logistic(1.0), steps=5)
    before = run_hash(case)
    copy.write_text(copy.read_text() + "\n# edited\n")
    assert run_hash(case) != before
    assert check_solver_name(case.solver).plugin_source


def test_make_solver_takes_plugins_and_checks_their_options(paper: Problem) -> None:
    solver = make_solver(FILE_SPEC, paper, tol=1e-9)
    assert solver.name == "single-shooting" and solver.settings()["tol"] == 1e-9
    with pytest.raises(ConfigError, match="takes no option 'colour'"):
        make_solver(MODULE_SPEC, paper, colour="red")
    assert SolverRef.parse(f"{FILE_SPEC}[tol=1e-6,restarts=2]") == SolverRef(
        FILE_SPEC, {"tol": 1e-6, "restarts": 2},
    )  # fmt: skip
    assert split_refs(f"ipopt, sqp[qp=daqp,kkt_tol=1e-6],{MODULE_SPEC}") == [
        "ipopt", "sqp[qp=daqp,kkt_tol=1e-6]", MODULE_SPEC,
    ]  # fmt: skip


def test_a_plugin_declares_its_contract_and_knob() -> None:
    spec = check_solver_name(MODULE_SPEC)
    assert spec.plugin and spec.contract == "converged" and spec.accuracy_option == "tol"
    assert spec.accuracy_points()[0] == {"tol": 1e-4}
    assert not check_solver_name("ipopt").plugin


BROKEN = "import numpy\nraise RuntimeError('boom at import')\n"


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("no_such_package.mod:Solver",
         "error: --solver: 'no_such_package.mod:Solver' does not import: ModuleNotFoundError: "
         "No module named 'no_such_package'"),
        ("missing/solver.py:Solver", "error: --solver: 'missing/solver.py:Solver': file not found"),
        ("BROKEN:Solver", "does not import: RuntimeError: boom at import"),
        ("examples/single_shooting.py:Nope",
         "error: --solver: 'examples/single_shooting.py:Nope': examples/single_shooting.py has no "
         "class 'Nope'"),
        ("examples/single_shooting.py:SingleShootingSolve",
         "has no class 'SingleShootingSolve'; did you mean 'SingleShootingSolver'?"),
        ("tests.plugins.wrong_solvers:NotASolver",
         "error: --solver: 'tests.plugins.wrong_solvers:NotASolver' does not implement the Solver "
         "protocol (solvers.base): missing reset, settings"),
        (f"{FILE_SPEC}[colour=red]",
         f"error: --solver: '{FILE_SPEC}' takes no option 'colour' (known: "),
        ("examples/single_shooting.py:", "error: --solver: malformed solver entry "
         "'examples/single_shooting.py:' (expected name[key=value], package.module:Class[...] "
         "or path/file.py:Class[...])"),
        ("no-dots.txt:Solver", "error: --solver: 'no-dots.txt:Solver': 'no-dots.txt' is neither "
         "a module name nor a .py file"),
    ],
)  # fmt: skip
def test_bad_plugin_specs_give_one_line(tmp_path: Path, spec: str, message: str) -> None:
    broken = tmp_path / "broken.py"
    broken.write_text(BROKEN)
    spec = spec.replace("BROKEN", str(broken))
    for args in (("run", "--solver", spec, "--policy", "fixed", "--out", str(tmp_path / "o")),
                 ("conformance", "--solver", spec)):  # fmt: skip
        proc = cli(*args)
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
        assert message in lines[0], lines[0]
