"""The command line: the files of docs/outputs.md, help texts with examples, one-line
errors on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.cases import STEP_COLUMNS
from benchmarks.cli import COMMANDS, main

ROOT = Path(__file__).resolve().parents[1]
SUMMARY_KEYS = {
    "solver", "weights", "alpha", "beta", "scenario", "steps", "convergence_time_s",
    "path_rms_m", "path_max_m", "speed_rms", "speed_mean", "constraint_margin", "violations",
    "effort", "solve_median_ms", "solve_p95_ms", "solve_max_ms", "solve_first_ms",
    "iterations_median", "failures", "status",
}  # fmt: skip


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


@pytest.mark.parametrize("scenario", ["paper", "paper-ff"])
def test_run_writes_summary_and_steps(tmp_path: Path, scenario: str) -> None:
    out = tmp_path / scenario
    proc = cli("run", "--solver", "ipopt", "--weights", "logistic", "--beta", "1",
               "--scenario", scenario, "--steps", "30", "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= SUMMARY_KEYS
    assert summary["steps"] == 30 and summary["scenario"] == scenario
    steps = pd.read_csv(out / "steps.csv")
    assert list(steps.columns) == STEP_COLUMNS
    assert len(steps) == 31
    assert steps.t.iloc[-1] == pytest.approx(3.0)


def test_solve_writes_one_solution_per_state(tmp_path: Path) -> None:
    states = tmp_path / "in.json"
    states.write_text(json.dumps({"states": [[0.5, 0, 0, 0, 0, 0, 0], [1, 1, 0.5, 0.8, 0, 0, 1]]}))
    out = tmp_path / "out.json"
    proc = cli("solve", "--solver", "ipopt", "--alpha", "0.5", "--states", str(states),
               "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    sols = json.loads(out.read_text())["solutions"]
    assert len(sols) == 2
    for sol in sols:
        assert len(sol["w"]) == 10 and all(len(w) == 4 for w in sol["w"])
        assert sol["status"] == "success"
        assert sol["cost"] == pytest.approx(0.5 * sol["J1"] + 0.5 * sol["J2"])


def test_pareto_from_a_run_step(tmp_path: Path) -> None:
    """``run`` then ``pareto --run DIR --step K``: the front at that measured state."""
    run_dir = tmp_path / "run"
    assert cli("run", "--solver", "pmp", "--weights", "stabilizing", "--beta", "10",
               "--steps", "6", "--out", str(run_dir)).returncode == 0  # fmt: skip
    out = tmp_path / "front"
    done = cli("pareto", "--solvers", "pmp,ipopt", "--run", str(run_dir), "--step", "5",
               "--points", "4", "--out", str(out))  # fmt: skip
    assert done.returncode == 0, done.stderr
    front = pd.read_csv(out / "pareto.csv")
    assert len(front) == 8 and set(front.solver) == {"pmp", "ipopt"}
    state = json.loads((out / "pareto.json").read_text())["state"]
    steps = pd.read_csv(run_dir / "steps.csv")
    assert state == pytest.approx(steps.loc[5, ["x", "y", "psi", "u", "v", "r", "s"]].tolist())
    marks = pd.read_csv(out / "marks.csv")
    assert {"fixed 0.5", "logistic beta=10"} <= set(marks.label)
    assert (out / "pareto.png").stat().st_size > 1000


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_help_shows_an_example(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """``python -m benchmarks COMMAND --help`` ends with examples of that very command, and
    points to the repository's docs, never to a document outside it."""
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert "examples:" in text
    assert f"python -m benchmarks {command} " in text
    assert "docs/cli.md" in text
    assert "DESIGN" not in text


def test_top_level_help_names_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert all(command in text for command in COMMANDS)
    assert "docs/cli.md" in text and "DESIGN" not in text
