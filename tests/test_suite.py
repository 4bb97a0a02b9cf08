"""The suite: config parsing, isolation of failing runs, resumption, and a run hash that
covers every input (scenario values, policy options, solver settings, plugin code)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from benchmarks.harness.cases import CaseConfig
from benchmarks.harness.run_task import run_hash
from benchmarks.harness.suite import Plan, run_suite
from benchmarks.harness.suite_config import load_suite_config
from benchmarks.policies.policy_spec import fixed, logistic
from formulations.errors import ConfigError
from formulations.scenario import load_scenario, scenario_to_toml
from solvers.provenance import solver_source_stamp
from solvers.reference import SolverRef
from solvers.registry import REGISTRY, SolverSpec, register

ROOT = Path(__file__).resolve().parents[1]

SCORES = ["convergence_time_s", "path_rms_m", "path_max_m", "speed_rms", "speed_mean",
          "constraint_margin", "violations", "effort", "iterations_median", "failures"]  # fmt: skip


def _config(tmp_path: Path, solvers: str, steps: int = 15, name: str = "c.toml") -> Path:
    f = tmp_path / name
    f.write_text(f'solvers = [{solvers}]\nscenarios = ["paper"]\nsteps = {steps}\n'
                 'policies = [{kind = "logistic", beta = 1.0}, '
                 '{kind = "fixed", alpha = 0.5}]\n')  # fmt: skip
    return f


def test_solver_references() -> None:
    assert SolverRef.parse("sqp[qp=daqp]") == SolverRef("sqp", {"qp_solver": "daqp"})
    assert SolverRef.parse("pmp[max_iter=3,realtime=true]") == SolverRef(
        "pmp", {"max_iter": 3, "realtime": True}
    )
    assert SolverRef.parse("sqp-rti[reinit_defect=2]").options == {"reinit_defect": 2.0}
    assert SolverRef.parse("sqp[qp_max_iter=none]").options == {"qp_max_iter": None}
    assert (
        SolverRef.parse(" sqp[qp_solver=daqp,kkt_tol=1e-6] ").label == "sqp[kkt_tol=1e-06,qp=daqp]"
    )
    assert SolverRef("sqp", {"qp_solver": "daqp"}) != SolverRef("sqp")
    assert len({SolverRef("pmp"), SolverRef("pmp", {})}) == 1
    with pytest.raises(ConfigError, match="unknown option 'colour' for solver 'pmp'"):
        SolverRef.parse("pmp[colour=red]")
    with pytest.raises(ConfigError, match="unknown solver 'pmq'"):
        SolverRef.parse("pmq")
    with pytest.raises(ConfigError, match="qp_solver: unknown or not installed 'daqpp'"):
        SolverRef.parse("sqp[qp=daqpp]")
    with pytest.raises(ConfigError, match="expected one of gauss-newton, exact, got 'newton'"):
        SolverRef.parse("sqp[hessian=newton]")
    with pytest.raises(ConfigError, match=r"^--solver: malformed solver entry"):
        SolverRef.parse("sqp[qp=daqp", "--solver")
    with pytest.raises(ConfigError, match="malformed option 'qp'"):
        SolverRef.parse("sqp[qp]")


def test_shipped_configs_expand() -> None:
    default = load_suite_config("default")
    # 16 variants of the suite's own solvers and 6 peers x 5 paper weightings, plus
    # 3 policies x 3 solvers; x 2 scenarios
    assert len(default.cases) == (22 * 5 + 3 * 3) * 2
    solving = {c.solver_label() for c in default.cases if c.policy.solving}
    assert solving == {"ipopt", "pmp", "sqp"}
    assert len(load_suite_config("quick").cases) == 20  # 10 solvers x 2 scenarios
    for name in ("scenarios", "robustness", "speed", "parity"):
        assert load_suite_config(name).cases
    realtime = load_suite_config("realtime").cases
    assert len(realtime) == 6 * 14 and {c.deadline_ms for c in realtime} == {100.0}
    robustness = load_suite_config("robustness").cases
    assert len(robustness) == 3 * 11 * 5 and all(c.randomized for c in robustness)
    assert {c.deadline_ms for c in robustness} == {100.0}


def test_failing_run_is_isolated_and_rerun_skips(tmp_path: Path) -> None:
    # a plugin (a solver registered in this process would not reach the run's worker)
    config = _config(tmp_path, '"pmp", "tests.doubles:BrokenSetupSolver"')
    cases = list(load_suite_config(config).cases)
    out = tmp_path / "out"
    table = run_suite(cases, out, workers=1)
    assert len(table) == 4
    bad = table[table.solver != "pmp"]
    assert (bad.status == "error").all() and (~bad.success.astype(bool)).all()
    assert bad.message.str.contains("RuntimeError: injected set-up failure").all()
    good = table[table.solver == "pmp"]
    assert (good.status == "ok").all()
    assert (table.runs_side_by_side == 1).all()
    assert all((out / "runs" / f"{h}.parquet").is_file() for h in good.hash)
    before = (out / "results.csv").read_text()
    calls: list[int] = []
    plans: list[Plan] = []
    again = run_suite(cases[:2], out, workers=1, progress=calls.append, on_plan=plans.append)
    assert calls == [2]  # both pmp runs were skipped, nothing ran
    assert plans[0].reused == 2 and not plans[0].todo
    assert (out / "results.csv").read_text() == before
    assert len(again) == 4


def _suite_cli(config: Path, out: Path) -> str:
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "suite", "--config", str(config),
                           "--workers", "1", "--out", str(out)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return proc.stderr.strip().splitlines()[-1]


def test_a_relative_scenario_file_is_found_next_to_its_config(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A config and its scenario files travel together: a relative file name is looked for
    next to the config first, then in the working directory."""
    study = tmp_path / "study"
    study.mkdir()
    (study / "heavy.toml").write_text('base = "paper"\n[vehicle]\nm = 400\n')
    (study / "c.toml").write_text('solvers = ["pmp"]\nscenarios = ["heavy.toml", "paper"]\n'
                                  'policies = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "light.toml").write_text('base = "paper"\n[vehicle]\nm = 50\n')
    monkeypatch.chdir(elsewhere)
    cases = load_suite_config(study / "c.toml").cases
    assert [c.resolved_scenario["vehicle"]["m"] for c in cases] == [400, 116]
    (study / "c.toml").write_text('solvers = ["pmp"]\nscenarios = ["light.toml"]\n'
                                  'policies = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    (light,) = load_suite_config(study / "c.toml").cases  # not next to it: the working dir
    assert light.resolved_scenario["vehicle"]["m"] == 50


def test_editing_a_scenario_file_recomputes_its_runs(tmp_path: Path) -> None:
    """The hash covers the scenario's values, not its file's path: changing the vehicle's
    mass in the file makes the next suite call compute the run again (and say so)."""
    scenario = tmp_path / "heavy.toml"
    scenario.write_text('base = "paper"\n[vehicle]\nm = 116\n')
    config = tmp_path / "c.toml"
    config.write_text(f'solvers = ["pmp"]\nscenarios = ["{scenario}"]\nsteps = 10\n'
                      'policies = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    out = tmp_path / "out"
    assert ": 0 reused (same hash), 1 computed;" in _suite_cli(config, out)
    light = pd.read_csv(out / "results.csv").iloc[0]
    assert ": 1 reused (same hash), 0 computed;" in _suite_cli(config, out)
    scenario.write_text('base = "paper"\n[vehicle]\nm = 400\n')
    assert ": 0 reused (same hash), 1 computed;" in _suite_cli(config, out)
    heavy = pd.read_csv(out / "results.csv").iloc[0]
    assert heavy.key == light.key == "pmp/logistic(beta=1)/heavy"  # labelled by its name
    assert heavy.hash != light.hash and heavy.effort != light.effort
    assert load_scenario(str(out / heavy.scenario_file)).vehicle.m == 400
    assert load_scenario(str(out / light.scenario_file)).vehicle.m == 116


def test_the_hash_covers_values_not_paths(tmp_path: Path) -> None:
    """The same scenario in two files (or the named one spelt out) hashes alike; any
    value of the scenario, the policy or the solver's settings changes the hash."""
    (tmp_path / "a").mkdir()
    first, second = tmp_path / "a" / "mine.toml", tmp_path / "mine.toml"
    for f in (first, second):
        f.write_text('base = "paper-ff"\nhorizon = 12\n')
    spelt = tmp_path / "paper.toml"
    spelt.write_text(scenario_to_toml(load_scenario("paper")))

    def h(**kw: Any) -> str:
        return run_hash(CaseConfig(**{"solver": "pmp", "policy": logistic(1.0), **kw}))

    assert h(scenario=str(first)) == h(scenario=str(second))
    assert h(scenario=str(spelt)) == h(scenario="paper")
    variants = [h(), h(policy=logistic(2.0)), h(policy=fixed(0.5)), h(seed=1), h(steps=5),
                h(solver_options={"max_iter": 50}), h(solver="pmp-rt"),
                h(scenario="paper-ff"), h(scenario=str(first))]  # fmt: skip
    assert len(set(variants)) == len(variants)


def test_a_plugin_solver_s_source_is_in_the_hash(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A solver module outside the repository is stamped by its source file's hash: an
    edit to it changes the run hash (the repository's own code is stamped by git)."""
    plugin = tmp_path / "my_plugin_solver.py"
    source = ("from dataclasses import dataclass\nfrom solvers.pmp.newton import "
              "PmpNewtonSolver\n\n\n@dataclass\nclass Mine(PmpNewtonSolver):\n"
              '    name: str = "mine"\n')  # fmt: skip
    plugin.write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    spec = SolverSpec("mine", "my_plugin_solver", "Mine", ("casadi",), "a plugin")
    register(spec)
    try:
        stamp = solver_source_stamp(spec)
        assert stamp.startswith("sha256:")
        before = run_hash(CaseConfig(solver="mine", policy=logistic(1.0)))
        plugin.write_text(source + "# tuned\n")
        assert solver_source_stamp(spec) != stamp
        assert run_hash(CaseConfig(solver="mine", policy=logistic(1.0))) != before
    finally:
        REGISTRY.pop("mine", None)
    assert solver_source_stamp(REGISTRY["pmp"]) == "repository"


def test_a_baseline_gates_the_runs_it_names_as_labels_spell_them() -> None:
    """Labels spell ``qp``; a figure recorded under the long option name
    (``sqp[qp_solver=...]``) names no run and gates nothing, one under the label does; the
    stored baseline names its runs as labels spell them."""
    import json

    from benchmarks.gate.perf_check import BASELINE, compare_deterministic, compare_stored

    assert SolverRef("sqp", {"qp_solver": "daqp"}).label == "sqp[qp=daqp]"
    key = "sqp-rti[qp=hpipm]/logistic(beta=1)/paper"
    current = {"deterministic": {key: {"failures": 3.0}},
               "timing": {"suite:sqp-rti[qp=hpipm]": 2.0}}  # fmt: skip
    old = {"deterministic": {"sqp-rti[qp_solver=hpipm]/logistic(beta=1)/paper": {"failures": 0.0}},
           "timing": {"suite:sqp-rti[qp_solver=hpipm]": 1.0}}  # fmt: skip
    assert compare_deterministic(current, old) + compare_stored(current, old) == []
    today = {"deterministic": {key: {"failures": 0.0}},
             "timing": {"suite:sqp-rti[qp=hpipm]": 1.0}}  # fmt: skip
    gates = compare_deterministic(current, today) + compare_stored(current, today)
    failed = [g.name for g in gates if not g.ok]
    assert failed == [f"{key} failures", "suite:sqp-rti[qp=hpipm] time / calibration"]
    baseline = json.loads(BASELINE.read_text())
    names = [*baseline["deterministic"], *baseline["timing"], *baseline["tolerances"]]
    for name in names:
        label = name.removeprefix("suite:").partition("/")[0]
        if not name.startswith("micro:"):
            assert SolverRef.parse(label).label == label, name


def test_progress_goes_to_a_log_as_plain_lines(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Where stderr is not a terminal, progress is a plain line at most every
    PROGRESS_EVERY_S (here: at every update but the last), no bar."""
    import benchmarks.harness.suite as suite

    monkeypatch.setattr(suite, "PROGRESS_EVERY_S", 0.0)
    update, close = suite.progress_bar(3)
    for _ in range(3):
        update(1)
    close()
    lines = capsys.readouterr().err.splitlines()
    assert [line.split(" (")[0] for line in lines] == ["suite: 1 of 3 runs done",
                                                        "suite: 2 of 3 runs done"]  # fmt: skip
