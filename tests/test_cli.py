"""The command line: the files it writes, what they say (one vocabulary for a run's outcome,
every field documented), help texts with examples, the scenario command and the report of
a run's folder."""

from __future__ import annotations

import fnmatch
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomllib

from benchmarks.cli.common import as_typed
from benchmarks.cli.main import COMMANDS, build_parser, command_parser, main
from benchmarks.harness.score_catalogue import DETERMINISTIC, SCORES
from benchmarks.harness.store import load_results, load_trace, stored_scenario
from benchmarks.harness.trace import STEP_COLUMNS, TRACE_COLUMNS
from formulations.scenario import (
    NAMED_SCENARIOS,
    load_scenario,
    scenario_from_mapping,
    scenario_to_mapping,
)

ROOT = Path(__file__).resolve().parents[1]
SUMMARY_KEYS = {
    "solver", "policy", "alpha", "beta", "scenario", "steps", "convergence_time_s",
    "path_rms_m", "path_max_m", "speed_rms", "speed_mean", "constraint_margin", "violations",
    "effort", "solve_median_ms", "solve_p95_ms", "solve_max_ms", "solve_first_ms",
    "iterations_median", "failures", "status", "success", "message", "scenario_resolved",
}  # fmt: skip
OUTCOME_FIELDS = ("status", "success", "failures", "message")


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


@pytest.mark.parametrize("scenario", ["paper", "paper-ff"])
def test_run_writes_summary_and_steps(tmp_path: Path, scenario: str) -> None:
    out = tmp_path / scenario
    proc = cli("run", "--solver", "ipopt", "--policy", "logistic", "--beta", "1",
               "--scenario", scenario, "--steps", "30", "--out", str(out))  # fmt: skip
    assert proc.stderr.splitlines()[0] == f"running ipopt/logistic(beta=1)/{scenario} ..."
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
    assert cli("run", "--solver", "pmp", "--policy", "stabilizing", "--beta", "10",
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


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """One case two ways: ``run`` into a folder, and the same case through the suite."""
    root = tmp_path_factory.mktemp("outputs")
    proc = cli("run", "--solver", "pmp", "--policy", "logistic", "--beta", "1", "--steps",
               "30", "--out", str(root / "run"))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    config = root / "c.toml"
    config.write_text('solvers = ["pmp"]\nscenarios = ["paper"]\nsteps = 30\n'
                      'policies = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    proc = cli("suite", "--config", str(config), "--workers", "1", "--out", str(root / "suite"))
    assert proc.returncode == 0, proc.stderr
    return root / "run", root / "suite"


def test_summary_and_results_speak_one_vocabulary(outputs: tuple[Path, Path]) -> None:
    """status, success, failures and message mean the same in summary.json and
    results.csv; only the policy's own options are set; the margins are labelled; the
    resolved scenario is kept."""
    run_dir, suite_dir = outputs
    summary = json.loads((run_dir / "summary.json").read_text())
    row = pd.read_csv(suite_dir / "results.csv").iloc[0]
    for field in OUTCOME_FIELDS:
        assert summary[field] == row[field], field
    assert summary["status"] == "ok" and summary["success"] is True
    assert summary["message"] == "success: converged at 0.7 s; all 30 solves succeeded"
    assert summary["alpha"] is None and summary["eps"] is None and summary["beta"] == 1.0
    assert "alpha" not in summary["case"] and summary["case"]["beta"] == 1.0
    assert set(summary["margin_per_input"]) == {"Fu", "Fv", "Fr", "vs"}
    assert summary["margin_per_input"]["Fu"] == pytest.approx(row["margin_Fu"], rel=1e-9)
    assert summary["scenario_resolved"] == scenario_to_mapping(load_scenario("paper"))
    stored = load_scenario(str(suite_dir / row["scenario_file"]))
    assert stored == load_scenario("paper") and row["scenario"] == "paper"


def test_every_output_field_is_documented(outputs: tuple[Path, Path]) -> None:
    """docs/outputs.md names every field of summary.json, results.csv and steps.csv."""
    documented = set(re.findall(r"`([A-Za-z0-9_*]+)`", (ROOT / "docs" / "outputs.md").read_text()))
    patterns = [d for d in documented if "*" in d]

    def known(name: str) -> bool:
        return name in documented or any(fnmatch.fnmatch(name, p) for p in patterns)

    run_dir, suite_dir = outputs
    summary = json.loads((run_dir / "summary.json").read_text())
    fields = [*summary, *summary["case"], *pd.read_csv(suite_dir / "results.csv").columns,
              *pd.read_csv(run_dir / "steps.csv").columns]  # fmt: skip
    missing = sorted({f for f in fields if not known(f)})
    assert not missing, f"not in docs/outputs.md: {missing}"


def test_run_stores_the_row_and_trace_a_suite_stores(outputs: tuple[Path, Path]) -> None:
    """``run`` and a suite of the same case store one record: the same hash, every
    column equal but those the machine's clock decides, the same trace but its solve
    times; summary.json and steps.csv are that record's."""
    run_dir, suite_dir = outputs
    mine, theirs = load_results(run_dir), load_results(suite_dir)
    assert len(mine) == len(theirs) == 1 and set(mine.columns) == set(theirs.columns)
    a, b = mine.iloc[0], theirs.iloc[0]
    assert a["hash"] == b["hash"] and a["key"] == "pmp/logistic(beta=1)/paper"
    for name in DETERMINISTIC:
        assert a[name] == b[name] or (pd.isna(a[name]) and pd.isna(b[name])), name
    clock = {s.name for s in SCORES if s.kind == "timing"} | {"setup_s", "wall_s"}
    differ = {c for c in mine.columns if not (a[c] == b[c] or (pd.isna(a[c]) and pd.isna(b[c])))}
    assert {c for c in differ if not c.endswith("_median_ms")} <= clock, differ
    trace = load_trace(run_dir, str(a["hash"]))
    assert trace is not None and list(trace.columns) == TRACE_COLUMNS
    other = load_trace(suite_dir, str(b["hash"]))
    assert other is not None
    pd.testing.assert_frame_equal(trace.drop(columns="solve_time_s"),
                                  other.drop(columns="solve_time_s"))  # fmt: skip
    assert (trace.solve_time_s.iloc[:-1] > 0).all()
    steps = pd.read_csv(run_dir / "steps.csv")
    numbers = [c for c in STEP_COLUMNS if c != "status"]
    np.testing.assert_allclose(steps[numbers].to_numpy(float), trace[numbers].to_numpy(float),
                               rtol=1e-9, atol=0)  # fmt: skip
    summary = json.loads((run_dir / "summary.json").read_text())
    for s in SCORES:
        value = summary.get(s.name)
        assert value == a[s.name] or (value is None and pd.isna(a[s.name])) \
            or value == pytest.approx(a[s.name], rel=1e-9), s.name  # fmt: skip
    assert stored_scenario(run_dir, a) == load_scenario("paper")


def test_a_run_folder_holds_one_run(tmp_path: Path) -> None:
    """A second ``run`` into a run's folder replaces its record; ``run`` refuses a suite's
    folder; a run folder from before the store (summary.json and steps.csv only) gets a
    one-line error saying to re-run it."""
    out = tmp_path / "run"
    for alpha in ("0.5", "0.7"):
        proc = cli("run", "--solver", "pmp", "--policy", "fixed", "--alpha", alpha,
                   "--steps", "3", "--out", str(out))  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    table = load_results(out)
    assert table.key.tolist() == ["pmp/fixed(alpha=0.7)/paper"]
    assert [p.stem for p in (out / "runs").glob("*.parquet")] == [table.hash.iloc[0]]
    assert len(list((out / "scenarios").glob("*.toml"))) == 1
    suite = tmp_path / "suite"
    suite.mkdir()
    (suite / "results.csv").write_bytes((out / "results.csv").read_bytes())
    proc = cli("run", "--solver", "pmp", "--policy", "fixed", "--alpha", "0.5", "--steps", "3",
               "--out", str(suite))  # fmt: skip
    assert proc.returncode == 2 and proc.stderr.startswith(f"error: --out: {suite} holds a suite's")
    old = tmp_path / "old"
    old.mkdir()
    for name in ("summary.json", "steps.csv"):
        (old / name).write_bytes((out / name).read_bytes())
    proc = cli("report", str(old))
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1
    assert proc.stderr.startswith(f"error: {old}: a run's folder from before") \
        and "re-run it" in proc.stderr  # fmt: skip
    assert not (old / "report.md").exists()
    config = tmp_path / "one.toml"
    config.write_text('solvers = ["pmp"]\nscenarios = ["paper"]\nsteps = 3\n'
                      'policies = [{ kind = "fixed", alpha = 0.5 }]\n')  # fmt: skip
    proc = cli("suite", "--config", str(config), "--workers", "1", "--out", str(out))
    assert proc.returncode == 2
    assert proc.stderr.startswith(f"error: --out: {out} holds a single run")
    assert load_results(out).key.tolist() == ["pmp/fixed(alpha=0.7)/paper"]  # untouched


WELL = Path(__file__).resolve().parent / "plugins" / "misbehaving.py"


def test_a_run_whose_solver_raises_is_work_not_done(tmp_path: Path) -> None:
    """A solver whose set-up raises: one line naming the error and where the plugin raised
    it, exit 3 (the work could not be done), nothing written."""
    plugin = tmp_path / "raising.py"
    plugin.write_text(WELL.read_text() + "\n\nclass Raising(WellBehaved):\n"
                      "    def setup(self, problem):\n"
                      "        raise RuntimeError('no licence')\n")  # fmt: skip
    out = tmp_path / "run"
    proc = cli("run", "--solver", f"{plugin}:Raising", "--policy", "fixed", "--alpha", "0.5",
               "--steps", "3", "--out", str(out))  # fmt: skip
    assert proc.returncode == 3, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == (
        f"error: the run raised RuntimeError: no licence (in the plugin's setup(), raised at "
        f"{plugin} line {len(WELL.read_text().splitlines()) + 5}); --traceback prints its "
        "traceback"
    )
    assert not (out / "summary.json").exists() and not (out / "results.csv").exists()


def test_report_of_a_run_folder(outputs: tuple[Path, Path]) -> None:
    """``report RUN_DIR`` draws the run's Fig. 1-4 and path error into a small report: its
    outcome and every score of the catalogue from the stored row, the resolved scenario,
    the solver's settings, the figures."""
    run_dir, _ = outputs
    proc = cli("report", str(run_dir))
    assert proc.returncode == 0, proc.stderr
    md = (run_dir / "report.md").read_text()
    assert md.startswith("# One closed-loop run: pmp, logistic beta = 1, paper\n")
    headings = [line for line in md.splitlines() if line.startswith("## ")]
    assert headings == ["## Outcome and scores", "## Scenario, resolved", "## Solver settings",
                        "## Figures"]  # fmt: skip
    row = load_results(run_dir).iloc[0]
    scores = md[md.index("| score | value |") : md.index("## Scenario, resolved")]
    assert len(scores.strip().splitlines()) == 2 + len(SCORES)
    assert "| status | ok |\n| success | yes |\n| failed solves | 0 |" in scores
    assert f"| path RMS after convergence (m) | {row['path_rms_m']:.4f} |" in scores
    assert f"| median solve (ms) | {row['solve_median_ms']:.3f} |" in scores
    assert "| horizon | 10 |  |" in md
    html = (run_dir / "report.html").read_text()
    assert all(f'<table id="{t}" class="text">' in html for t in ("scores", "scenario", "settings"))
    for title in ("Fig. 1: trajectory", "Fig. 2: surge", "Fig. 3: inputs", "Fig. 4: weight alpha",
                  "Path error"):  # fmt: skip
        assert title in md
    assert "| message | success: converged at 0.7 s; all 30 solves succeeded |" in md
    pictures = sorted(p.name for p in (run_dir / "figures").glob("*.png"))
    assert pictures == ["fig1_trajectory.png", "fig2_surge.png", "fig3_inputs.png",
                        "fig4_alpha.png", "path_error.png"]  # fmt: skip
    assert all((run_dir / "figures" / p).stat().st_size > 5000 for p in pictures)
    assert (run_dir / "report.html").read_text().count('<img src="data:image/png;base64,') == 5


def test_the_scenario_command_prints_the_resolved_scenario(tmp_path: Path) -> None:
    mine = tmp_path / "mine.toml"
    mine.write_text('base = "current"\nhorizon = 15\n[vehicle]\nm = 400\n')
    proc = cli("scenario", str(mine))
    assert proc.returncode == 0, proc.stderr
    printed = tomllib.loads(proc.stdout)
    assert scenario_from_mapping(printed) == load_scenario(str(mine))
    assert printed["plant"]["current"] == [0.0, 0.2] and printed["plant_vehicle"]["m"] == 400


def test_help_lists_every_named_scenario() -> None:
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "run", "--help"], cwd=ROOT,
                          env={**os.environ, "COLUMNS": "2000"}, capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    text = " ".join(proc.stdout.split())
    for name in NAMED_SCENARIOS:
        assert name in text
    assert (
        "fixed: --alpha; logistic: --beta; stabilizing: --beta, --slack; lexicographic: --eps"
        in text
    )


def test_a_scenario_that_starts_on_its_path_is_warned_about(tmp_path: Path) -> None:
    """A custom scenario whose vehicle starts on the path has nothing to converge: the run
    says so (one warning line), runs, and a named scenario (0.35 m off) gets no warning."""
    on_path = tmp_path / "on-path.toml"
    on_path.write_text("initial_state = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n")
    proc = cli("run", "--solver", "pmp", "--policy", "logistic", "--beta", "1", "--steps", "2",
               "--scenario", str(on_path), "--out", str(tmp_path / "a"))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    warnings = [ln for ln in proc.stderr.splitlines() if ln.startswith("warning:")]
    assert (
        warnings == [warnings[0]] and "scenario on-path starts 0.000 m from its path" in warnings[0]
    )
    proc = cli("run", "--solver", "pmp", "--policy", "logistic", "--beta", "1", "--steps", "2",
               "--out", str(tmp_path / "b"))  # fmt: skip
    assert proc.returncode == 0 and "warning:" not in proc.stderr, proc.stderr


def test_run_says_what_it_compiled_and_another_vehicle_compiles_nothing(tmp_path: Path) -> None:
    """On an empty compile cache ``run --solver pmp`` compiles and says so; the same on
    the paper with another vehicle (a runtime parameter) compiles nothing and says so."""
    env = {**os.environ, "MOMPC_CACHE": str(tmp_path / "cache")}
    env.pop("MOMPC_NO_COMPILE", None)
    heavy = tmp_path / "heavy.toml"
    heavy.write_text('base = "paper"\n[vehicle]\nm = 150.0\nD_u = 300.0\n')

    def run(scenario: str, out: str) -> str:
        proc = subprocess.run([sys.executable, "-m", "benchmarks", "run", "--solver", "pmp",
                               "--policy", "logistic", "--beta", "1", "--steps", "2",
                               "--scenario", scenario, "--out", str(tmp_path / out)],
                              cwd=ROOT, env=env, capture_output=True, text=True)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        return proc.stderr.strip().splitlines()[-1]

    assert "gcc compiled" in run("paper", "a")
    assert "nothing compiled (cached or interpreted)" in run(str(heavy), "b")


def test_an_error_names_the_option_that_gave_the_value() -> None:
    """The field of a message is the option the user typed for it, by its first name (an
    abbreviation or an alias typed); a field no typed option has keeps its name."""
    run = command_parser(build_parser(), "run")
    typed = ["--solver", "pmp", "--pol", "fixed", "--alph", "2", "--qp-solver=x"]
    assert as_typed("alpha: must be in (0, 1), got 2.0", run, typed) == \
        "--alpha: must be in (0, 1), got 2.0"  # fmt: skip
    assert as_typed("qp_solver: unknown 'x'", run, typed) == "--qp-solver: unknown 'x'"
    assert as_typed("policy: not plain", run, typed) == "--policy: not plain"
    assert as_typed("--solver: 'pmp[a=1]': unknown", run, typed) == "--solver: 'pmp[a=1]': unknown"
    for untouched in ("beta: must be > 0", "vehicle.m: expected a number", "no field"):
        assert as_typed(untouched, run, typed) == untouched
