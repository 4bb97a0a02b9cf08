"""The README's quick start, as a newcomer types it: its own-vehicle scenario (the
``printf`` line) loads, starts off its path (so the run has a convergence to measure) and
runs a few steps through ``run``."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from benchmarks.harness.scores import scenario_radius_m, starting_error_m
from formulations.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
PRINTF = re.compile(r"^printf '(?P<text>[^']*)' > (?P<file>\S+\.toml)$", re.MULTILINE)


def readme_scenario(tmp_path: Path) -> Path:
    """The README's ``printf '...' > FILE.toml`` written as the shell writes it."""
    found = PRINTF.search((ROOT / "README.md").read_text(encoding="utf-8"))
    assert found is not None, "the README's quick start writes no scenario file"
    path = tmp_path / found["file"]
    path.write_text(found["text"].replace("\\n", "\n"), encoding="utf-8")
    return path


def test_the_readme_scenario_starts_off_its_path(tmp_path: Path) -> None:
    scenario = load_scenario(str(readme_scenario(tmp_path)))
    assert starting_error_m(scenario) > 10 * scenario_radius_m(scenario)


def test_the_readme_scenario_runs_without_a_warning(tmp_path: Path) -> None:
    path = readme_scenario(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks", "run", "--solver", "ipopt", "--policy", "logistic",
         "--beta", "1", "--scenario", str(path), "--steps", "20", "--out", str(tmp_path / "o")],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr, proc.stderr
    converged = re.search(r"convergence (\d+\.\d) s", proc.stderr)
    assert converged is not None and float(converged[1]) > 0, proc.stderr
