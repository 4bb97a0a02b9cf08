"""The performance gate catches real regressions and passes an unchanged tree.

Each check runs the real perf-check command in a subprocess, restricted to the pmp solver
(two quick-suite runs and its micro-benchmarks) to keep the test short; mutations are the
real defects of :mod:`benchmarks.mutations`, injected through the environment.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def perf_check(*args: str, mutation: str | None = None) -> subprocess.CompletedProcess[str]:
    env = os.environ.copy()
    env.pop("MOMPC_PERF_MUTATION", None)
    if mutation:
        env["MOMPC_PERF_MUTATION"] = mutation
    return subprocess.run([sys.executable, "-m", "benchmarks", "perf-check", "--solvers", "pmp",
                           *args], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=600)  # fmt: skip


def test_unchanged_tree_passes_twice() -> None:
    for _ in range(2):
        proc = perf_check()
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "| verdict |" in proc.stdout


def test_passes_with_a_slower_calibration() -> None:
    proc = perf_check("--calibration-scale", "1.7", "--no-micro")
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_slowdown_in_the_solve_path_fails_and_names_the_solver() -> None:
    proc = perf_check(mutation="slow:pmp")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    flagged = [line for line in proc.stderr.splitlines() if line.startswith("REGRESSION")]
    assert flagged and all("pmp" in line and "time" in line for line in flagged), proc.stderr


@pytest.mark.parametrize(("mutation", "figure"), [
    ("coldstart:pmp", "iterations_median"),
    ("detune:pmp", "path_rms_m"),
])  # fmt: skip
def test_worse_numbers_fail_the_deterministic_gate(mutation: str, figure: str) -> None:
    proc = perf_check("--no-micro", mutation=mutation)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert any(line.startswith("REGRESSION: pmp/") and figure in line
               for line in proc.stderr.splitlines()), proc.stderr  # fmt: skip


def test_update_needs_a_reason() -> None:
    proc = perf_check("--update-baseline", "--no-micro")
    assert proc.returncode == 2
    assert (
        proc.stderr.strip().splitlines()[-1].startswith("error: --update-baseline needs --reason")
    )
