"""The parity check of a refactoring: this tree against a commit's, to the last bit."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.gate.parity import compare_stores
from benchmarks.harness.store import load_results, trace_path
from benchmarks.harness.suite import run_suite
from benchmarks.harness.suite_config import load_suite_config

ROOT = Path(__file__).resolve().parents[1]


def _config(tmp_path: Path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text('solvers = ["pmp", "sqp-rti"]\nscenarios = ["paper"]\nseeds = [0]\n'
                    'steps = 6\npolicies = [{ kind = "logistic", beta = 1.0 }]\n')  # fmt: skip
    return path


def test_a_difference_of_one_ulp_in_one_trace_is_found(tmp_path: Path) -> None:
    """Two copies of one store are equal; one plant state moved by one ulp, or a score
    changed, is reported with its run and column."""
    mine = tmp_path / "mine"
    run_suite(list(load_suite_config(_config(tmp_path)).cases), mine, workers=1)
    theirs = tmp_path / "theirs"
    shutil.copytree(mine, theirs)
    assert compare_stores(mine, theirs) == []
    row = load_results(theirs).iloc[0]
    path = trace_path(theirs, str(row.hash))
    trace = pd.read_parquet(path)
    trace.loc[3, "x"] = np.nextafter(trace.loc[3, "x"], np.inf)
    trace.to_parquet(path)
    (found,) = compare_stores(mine, theirs)
    assert found.key == row.key and found.what == "trace x" and 0 < found.largest < 1e-15
    table = pd.read_csv(theirs / "results.csv")
    table.loc[table.key == row.key, "effort"] *= 1.0 + 1e-12
    table.to_csv(theirs / "results.csv", index=False)
    assert {d.what for d in compare_stores(mine, theirs)} == {"trace x", "effort"}


def test_the_working_tree_against_head(tmp_path: Path) -> None:
    """Through the command line, as a refactoring would be checked: HEAD's tree extracted
    from git and both trees' runs compared (the runs' code is the same here)."""
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks", "parity", "--base", "HEAD", "--config",
         str(_config(tmp_path)), "--workers", "1", "--out", str(tmp_path / "p")],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "all 2 runs equal to HEAD's to the last bit" in done.stderr
    assert (tmp_path / "p" / "base" / "results.csv").is_file()


def test_an_unknown_commit_is_one_line(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks", "parity", "--base", "no-such-commit", "--config",
         str(_config(tmp_path))], cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1].startswith("error: --base: commit no-such-comm")
