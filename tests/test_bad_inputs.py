"""Bad input anywhere (arguments, scenario files, suite configs, states) ends in exactly one
line naming the field and the value, exit status 2, and no traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUN = ("run", "--solver", "pmp", "--weights", "logistic", "--out", "OUT")

FILES = {
    "horizon0.toml": "horizon = 0\n",
    "bounds.toml": "[bounds]\nlower = [0, -1, -1, 0]\nupper = [0, 1, 1, 2]\n",
    "q1.toml": "[weights]\nQ1 = [1, 2]\n",
    "key.toml": "colour = 1\n",
    "broken.toml": "horizon = = 3\n",
    "negative_r.toml": "[weights]\nR1 = [1, 1, 1, -1]\n",
    "nan_state.toml": "initial_state = [nan, 0, 0, 0, 0, 0, 0]\n",
    "mass.toml": 'base = "paper"\n[vehicle]\nm = "heavy"\n',
    "dt.toml": "dt = 0\n",
    "deadline.toml": "deadline_ms = -1\n",
    "suite_deadline.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\nweights = [{kind = "fixed"}]\ndeadline_ms = "soon"\n',
    "suite_missing_solvers.toml": 'scenarios = ["paper"]\nweights = [{kind = "fixed"}]\n',
    "suite_key.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\nweights = [{kind = "fixed"}]\nfoo = 1\n',
    "suite_option.toml": 'solvers = ["pmp[speed=fast]"]\nscenarios = ["paper"]\nweights = [{kind = "fixed"}]\n',
    "suite_weight.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\nweights = [{kind = "pareto"}]\n',
    "suite_alpha.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\nweights = [{kind = "fixed", alpha = 2.0}]\n',
    "suite_only.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\nweights = [{kind = "lexicographic", solvers = ["sqp"]}]\n',
    "suite_slack.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\nweights = [{kind = "stabilizing", slack = -0.1}]\n',
    "spline_bad.toml": '[path]\nkind = "spline"\nwaypoints = [[0, 0], [1, 1]]\n',
    "plant_bad.toml": '[plant]\ncurrent = [0.1, 0.2, 0.3]\n',
    "states_short.json": '{"states": [[0, 0, 0, 0, 0, 0]]}',
    "states_nan.json": '{"states": [[NaN, 0, 0, 0, 0, 0, 0]]}',
    "states_text.json": "states: 1",
}  # fmt: skip

CASES = [
    ((*RUN[:2], "pmq", *RUN[3:]), "error: solver: unknown solver 'pmq' (known: ipopt, pmp, "),
    ((*RUN, "--alpha", "1.5", "--weights", "fixed"), "error: alpha: must be in (0, 1), got 1.5"),
    ((*RUN, "--weights", "fixed", "--alpha", "0"), "error: alpha: must be in (0, 1), got 0.0"),
    ((*RUN, "--beta", "-1"), "error: beta: must be a positive finite number, got -1.0"),
    ((*RUN, "--beta", "inf"), "error: argument --beta: expected a finite number, got 'inf'"),
    ((*RUN, "--steps", "0"), "error: argument --steps: expected an integer >= 1, got '0'"),
    ((*RUN, "--steps", "ten"), "error: argument --steps: expected an integer, got 'ten'"),
    ((*RUN, "--deadline", "-5"), "error: deadline: must be a positive number of ms, got -5"),
    ((*RUN, "--deadline", "0"), "error: deadline: must be a positive number of ms, got 0"),
    ((*RUN, "--deadline", "soon"), "error: argument --deadline: expected a number, got 'soon'"),
    ((*RUN, "--scenario", "deadline.toml"), "error: deadline_ms: must be a positive number of ms, got -1"),
    (("suite", "--config", "suite_deadline.toml", "--out", "OUT"),
     "error: deadline_ms: expected a number of ms, got 'soon'"),
    ((*RUN, "--scenario", "papr"), "error: scenario: unknown name 'papr' (known: paper, paper-ff, "),
    (("run", "--solver", "pmp", "--qp-solver", "osqp", "--weights", "fixed", "--out", "OUT"),
     "error: qp-solver: solver 'pmp' solves no QP subproblem"),
    (("run", "--solver", "sqp", "--qp-solver", "nope", "--weights", "fixed", "--out", "OUT"),
     "error: qp_solver: unknown or not installed 'nope' (available: osqp, daqp-condensed, "),
    ((*RUN, "--scenario", "circle"), "error: scenario: unknown name 'circle' (known: paper, "
     "paper-ff, line, circle-centre, figure-eight, spline, current, turning-current, "
     "current-ofs, turning-current-ofs, mismatch+20, mismatch-20, noise, thrust-500N, or a .toml file); did you mean "
     "'circle-centre'?"),
    ((*RUN, "--scenario", "spline_bad.toml"), "error: path.waypoints: need at least 3 [x, y] pairs"),
    ((*RUN, "--scenario", "plant_bad.toml"), "error: plant.current: expected 2 entries, got 3"),
    ((*RUN, "--scenario", "nowhere.toml"), "error: scenario: file not found: nowhere.toml"),
    ((*RUN, "--scenario", "horizon0.toml"), "error: horizon: must be an integer >= 1, got 0"),
    ((*RUN, "--scenario", "bounds.toml"), "error: bounds: lower[0] = 0.0 must be below upper[0] = 0.0"),
    ((*RUN, "--scenario", "q1.toml"), "error: weights.Q1: expected 7 entries, got 2"),
    ((*RUN, "--scenario", "key.toml"), "error: colour: unknown key in key.toml"),
    ((*RUN, "--scenario", "broken.toml"), "error: scenario: broken.toml is not valid TOML: "),
    ((*RUN, "--scenario", "negative_r.toml"), "error: weights.R1[3]: must be >= 0, got -1.0"),
    ((*RUN, "--scenario", "nan_state.toml"), "error: initial_state[0]: must be finite, got nan"),
    ((*RUN, "--scenario", "mass.toml"), "error: vehicle.m: expected a number, got 'heavy'"),
    ((*RUN, "--scenario", "dt.toml"), "error: dt: must be a positive finite number, got 0"),
    (("run", "--solver", "pmp", "--weights", "often", "--out", "OUT"),
     "error: argument --weights: invalid choice: 'often'"),
    (("solve", "--solver", "pmp", "--alpha", "0.5", "--states", "states_short.json", "--out", "o.json"),
     "error: states[0]: expected a list of 7 numbers, got [0, 0, 0, 0, 0, 0]"),
    (("solve", "--solver", "pmp", "--alpha", "0.5", "--states", "states_nan.json", "--out", "o.json"),
     "error: states[0]: must be finite, got [nan, 0, 0, 0, 0, 0, 0]"),
    (("solve", "--solver", "pmp", "--alpha", "0.5", "--states", "states_text.json", "--out", "o.json"),
     "error: states: states_text.json is not valid JSON: "),
    (("solve", "--solver", "pmp", "--alpha", "-0.5", "--states", "states_text.json", "--out", "o.json"),
     "error: alpha: must be in (0, 1), got -0.5"),
    (("suite", "--config", "absent.toml", "--out", "OUT"), "error: config: file not found: absent.toml"),
    (("suite", "--config", "suite_missing_solvers.toml", "--out", "OUT"),
     "error: config: solvers must be a non-empty list"),
    (("suite", "--config", "suite_key.toml", "--out", "OUT"), "error: config: unknown key 'foo'"),
    (("suite", "--config", "suite_option.toml", "--out", "OUT"),
     "error: solvers: 'pmp[speed=fast]': unknown option 'speed=fast'"),
    (("suite", "--config", "suite_weight.toml", "--out", "OUT"),
     "error: config: weights[0] needs kind = one of fixed, logistic, stabilizing, lexicographic"),
    (("suite", "--config", "suite_only.toml", "--out", "OUT"),
     "error: config: weights[0].solvers: 'sqp' is not in solvers"),
    (("suite", "--config", "suite_slack.toml", "--out", "OUT"),
     "error: slack: must be in [0, 1), got -0.1"),
    (("pareto", "--state", "1,2,3", "--out", "OUT"),
     "error: state: expected 7 finite numbers, got '1,2,3'"),
    (("pareto", "--state", "a,b", "--out", "OUT"),
     "error: state: expected 7 comma-separated numbers, got 'a,b'"),
    (("pareto", "--run", "nowhere", "--out", "OUT"),
     "error: run: nowhere/steps.csv not found (a folder written by `run`)"),
    (("pareto", "--solvers", "ipopt,nope", "--out", "OUT"), "error: solver: unknown solver 'nope'"),
    (("pareto", "--points", "1", "--out", "OUT"), "error: points: need at least 2, got 1"),
    ((*RUN, "--weights", "lexicographic", "--eps", "-1"),
     "error: eps: must be a finite number > 0, got -1.0"),
    (("suite", "--config", "suite_alpha.toml", "--out", "OUT"),
     "error: alpha: must be in (0, 1), got 2.0"),
    (("suite", "--config", "quick", "--workers", "0", "--out", "OUT"),
     "error: argument --workers: expected an integer >= 1, got '0'"),
    (("report", "empty_dir"), "error: empty_dir: no results to report (run the suite first)"),
    (("perf-check", "--solvers", "pmp,nope"), "error: solver: unknown solver 'nope'"),
    (("perf-check", "--calibration-scale", "-1"), "error: calibration-scale: must be positive, got -1.0"),
    (("frobnicate",), "error: argument command: invalid choice: 'frobnicate'"),
]  # fmt: skip


@pytest.mark.parametrize(("args", "message"), CASES, ids=[" ".join(a)[:60] for a, _ in CASES])
def test_bad_input(tmp_path: Path, args: tuple[str, ...], message: str) -> None:
    for name, text in FILES.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "empty_dir").mkdir()
    args = tuple(str(tmp_path / "out") if a == "OUT" else a for a in args)
    proc = subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=tmp_path,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(message), lines[0]
    assert "Traceback" not in proc.stderr
