"""make bench's pieces: the stage runner and its stages.json, the horizon study on a
process pool, labels spelt as in the configs, and stored runs kept across a relabel."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.cli.main import build_parser
from benchmarks.exit_codes import EXIT_INTERNAL
from benchmarks.harness.cases import CaseConfig
from benchmarks.harness.run_task import run_hash
from benchmarks.harness.suite import interleaved, plan_suite
from benchmarks.harness.suite_config import load_suite_config
from benchmarks.policies.policy_spec import fixed, logistic
from benchmarks.studies import bench
from benchmarks.studies.compile_ahead import SolverSetup, compile_ahead, distinct, suite_setups
from benchmarks.studies.horizon import horizon_lines, horizon_study
from benchmarks.studies.registry import ahead_of_time, describe, select_studies, studies
from formulations.errors import ConfigError
from reports.tables import stage_table
from solvers.reference import SolverRef

ROOT = Path(__file__).resolve().parents[1]
PLUGINS = ROOT / "tests" / "plugins" / "misbehaving.py"


def test_every_stage_command_is_a_valid_command_line() -> None:
    parser = build_parser()
    stages = bench.bench_stages(Path("out"))
    assert [s.name for s in stages][-1] == "report"
    for stage in stages:
        for argv in stage.commands:
            parser.parse_args(list(argv))  # exits on a bad command line


def test_studies_run_as_registered_and_by_name() -> None:
    """The registry's order; studies that need not run alone share a stage; --only keeps
    the order and refuses an unknown name."""
    names = [s.name for s in studies()]
    assert names[-1] == "report" and len(set(names)) == len(names)
    stages = bench.bench_stages(Path("out"))
    shared = [s for s in stages if len(s.commands) > 1 and any(a[0] == "pareto"
                                                               for a in s.commands)]  # fmt: skip
    assert len(shared) == 1 and {a[0] for a in shared[0].commands} == {
        "limit",
        "minima",
        "pareto",
        "conformance",
    }
    only = bench.bench_stages(Path("out"), "report,horizon")
    assert [s.commands for s in only] == [(("horizon", "--out", "out"),), (("report", "out"),)]
    with pytest.raises(ConfigError, match="unknown study nope; expected some of default"):
        bench.bench_stages(Path("out"), "horizon,nope")
    listing = describe(list(studies()))
    assert "python -m benchmarks horizon --out DIR" in listing and "DIR/horizon.csv" in listing


def test_bench_checks_the_speed_runs_variants_for_conformance() -> None:
    """make bench's conformance stage judges every registered solver and each QP-backend
    variant the speed runs time, so that every speed verdict has a conformance verdict."""
    from benchmarks.cli.checks import candidates
    from benchmarks.harness.suite_config import load_suite_config
    from benchmarks.studies.conformance import speed_variants

    (command,) = next(s for s in studies() if s.name == "conformance").commands("out")
    spec = command[command.index("--solver") + 1]
    labels = {c.label for c in candidates(spec, "--solver")}
    timed = {c.solver_label() for c in load_suite_config("speed").cases}
    assert timed <= labels and "sqp[qp=riccati]" in speed_variants()


def test_commands_side_by_side_write_a_log_each(tmp_path: Path) -> None:
    """Two commands of one stage: each one's output in its own file under .logs, not
    interleaved on the terminal."""
    runs = tuple(("run", "--solver", "pmp", "--policy", "fixed", "--alpha", "0.5", "--steps",
                  "2", "--out", str(tmp_path / name)) for name in ("one", "two"))  # fmt: skip
    stage = bench.Stage("two runs", "side by side", runs)
    _, _, status = bench.run_stage(stage, logs=tmp_path / ".logs")
    assert status == 0
    for name in ("one", "two"):
        text = (tmp_path / ".logs" / f"run-{name}.log").read_text()
        assert f"-> {tmp_path / name}" in text and text.count("status ok") == 1


def test_bench_records_each_stage_and_goes_on_past_a_failing_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A suite with a crashed run (exit 1: results stored, one run stopped) and a report of
    a folder without results (exit 2) are recorded with their status; the stages after
    them run; the status is the first that is not a negative result's."""
    crash = tmp_path / "crash.toml"
    crash.write_text(f'solvers = ["{PLUGINS}:SegfaultAtFifth"]\nscenarios = ["paper"]\n'
                     'steps = 6\npolicies = [{kind = "fixed", alpha = 0.5}]\n')  # fmt: skip
    suite = ("suite", "--config", str(crash), "--workers", "1", "--out", str(tmp_path / "s"))
    run = ("run", "--solver", "pmp", "--policy", "fixed", "--alpha", "0.5", "--steps", "2",
           "--out", str(tmp_path / "one"))  # fmt: skip
    stages = [bench.Stage("crashing suite", "a suite whose one run segfaults", (suite,)),
              bench.Stage("report", "of a folder without results", (("report", str(tmp_path)),)),
              bench.Stage("one run", "a 2-step run, after the failures", (run,))]  # fmt: skip
    monkeypatch.setattr(bench, "bench_stages", lambda out, only=None: stages)
    config = tmp_path / "ahead.toml"
    config.write_text('solvers = ["pmp"]\nscenarios = ["paper"]\n'
                      'policies = [{kind = "fixed", alpha = 0.5}]\n')  # fmt: skip
    ahead_argv = ("compile-ahead", "--config", str(config))
    monkeypatch.setattr(bench, "ahead_argv", lambda only: ahead_argv)
    # the last stage it sets solvers up for is the second: stopped before that one starts
    monkeypatch.setattr(bench, "ahead_last_stage", lambda only: 1)
    status = bench.run_bench(tmp_path, since=time.time() - 3.0)
    assert status == 2  # the report's "no results" error; the crash alone would give 1
    err = capsys.readouterr().err
    assert "crashing suite (its results stored, some negative" in err
    assert "report (bad input)" in err
    doc = json.loads((tmp_path / "stages.json").read_text())
    names = [s["name"] for s in doc["stages"]]
    assert names == ["install", "crashing suite", "compile ahead", "report", "one run"]
    install, suite_stage, ahead, report, one = doc["stages"]
    assert suite_stage["status"] == 1 and report["status"] == 2 and one["status"] == 0
    assert (tmp_path / "s" / "results.csv").is_file()
    assert (tmp_path / "one" / "summary.json").is_file()
    assert 3.0 <= install["seconds"] < 10.0
    assert doc["calibration_ms"] > 0  # the machine's speed at the start
    assert one["cpu_s"] > 0 and one["commands"][0].startswith("python -m benchmarks run")
    assert all(s["load"] >= 0 for s in (install, one, report))
    # the background process ran beside the stages: recorded, not in the total wall time
    # (at the lowest priority beside the stages it may not have finished: then it is stopped)
    assert ahead["background"] and ahead["commands"] == [
        f"python -m benchmarks compile-ahead --config {config}"]  # fmt: skip
    log = (tmp_path / ".logs" / "compile-ahead.log").read_text()
    assert (ahead["status"] == 0 and "1 set-ups" in log) or "stopped" in ahead["what"], log
    assert doc["total_s"] == pytest.approx(
        sum(s["seconds"] for s in (install, suite_stage, report, one)), abs=0.2
    )
    # the report's stage table says which stages failed and what their status means
    cells = [row[0] for row in stage_table(tmp_path)["rows"]]
    assert "crashing suite (exit 1: its results stored, some negative" in cells[1]
    assert cells[3] == "report (exit 2: bad input)" and cells[4] == "one run"


def test_an_unhandled_error_is_not_the_status_of_a_negative_result(tmp_path: Path) -> None:
    """Status 1 means results with negative findings only: a bug's traceback exits 70."""
    done = subprocess.run([sys.executable, "-c", "import sys; sys.argv = ['b', 'report', "
                           "'--help']; import benchmarks.__main__"], capture_output=True,
                          text=True, cwd=ROOT)  # fmt: skip
    assert done.returncode == 0, done.stderr  # the entry point itself, on a command that works
    code = (
        "import sys, benchmarks.cli.main as m\n"
        "def boom(argv=None): raise ValueError('a bug')\n"
        "m.main = boom\nsys.argv = ['b']\nimport benchmarks.__main__\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == EXIT_INTERNAL == 70
    assert "Traceback" in done.stderr and "ValueError: a bug" in done.stderr


def test_a_finished_background_process_is_recorded_with_its_cpu_time(tmp_path: Path) -> None:
    """Its end is noted without reaping it (so that a stage's CPU time does not take its
    share); its record has its exit status, its CPU time and the time it ended."""
    absent = tmp_path / "absent.toml"
    ahead = bench.start_compile_ahead(("compile-ahead", "--config", str(absent)), tmp_path)
    deadline = time.time() + 120
    while ahead.ended is None and time.time() < deadline:
        time.sleep(0.05)
        ahead.note_if_done()
    assert ahead.ended is not None
    time.sleep(0.5)  # the record keeps the time it ended, not the time it was read
    record = bench.finish_compile_ahead(ahead, tmp_path)
    assert record["status"] == 2 and record["cpu_s"] > 0 and "stopped" not in record["what"]
    assert record["seconds"] == pytest.approx(ahead.ended - ahead.started, abs=0.1)
    log = (tmp_path / ".logs" / "compile-ahead.log").read_text()
    assert "error: --config: file not found" in log


def test_compile_ahead_stops_before_the_last_stage_that_sets_up_solvers() -> None:
    stages = [s.name for s in bench.bench_stages(Path("out"))]
    assert stages[bench.ahead_last_stage(None)] == "horizon"
    assert bench.ahead_last_stage("default") == -1


def test_compile_ahead_sets_up_each_later_solver_once() -> None:
    """A Monte-Carlo sweep's draws share their solver set-ups; the first stage's studies
    are not compiled ahead (they start at once), the later ones with set-ups are."""
    setups = suite_setups("robustness")
    assert len(setups) == 165
    once = distinct(setups)
    assert len(once) == 33  # 3 solvers x 11 scenarios
    assert len({s.scenario.initial_state for s in setups}) >= 5  # the seeded draws
    names = [s.name for s in ahead_of_time(list(studies()))]
    assert names == ["vehicles", "realtime", "robustness", "horizon"]
    assert [s.name for s in ahead_of_time(select_studies("default,realtime"))] == ["realtime"]
    assert ahead_of_time(select_studies("default")) == []
    failures: list[str] = []
    bad = SolverSetup(SolverRef("nope"), once[0].scenario)
    assert compile_ahead([bad], failures.append) == 1 and "1 failed" in failures[-1]
    assert failures[0].startswith("compile-ahead: nope on paper-ff: ConfigError: ")


def test_horizon_study_on_two_workers(tmp_path: Path) -> None:
    solvers = ((SolverRef("ipopt"), 20), (SolverRef("pmp"), 10))
    table = horizon_study(tmp_path, steps=3, horizons=(10, 20), workers=2, solvers=solvers)
    assert list(zip(table.solver, table.N, strict=True)) == [("ipopt", 10), ("ipopt", 20),
                                                            ("pmp", 10)]  # fmt: skip
    stored = pd.read_csv(tmp_path / "horizon.csv")
    assert set(stored.solver_family) == {"interior-point", "barrier-pmp"}
    assert stored.solver_reference.tolist() == [True, True, False]
    # timed under the protocol: CPU-time medians over the passes (two, a third while two
    # disagree: how many depends on the machine's steadiness), the same decisions in each
    assert stored.passes.between(2, 3).all() and stored.replay_equal.all()
    assert (stored.median_lo_ms <= stored.median_ms).all()
    assert (stored.median_ms <= stored.median_hi_ms).all()
    assert (stored.wall_median_ms > 0).all()


def test_every_trimmed_horizon_line_says_why() -> None:
    lines = horizon_lines()
    trimmed = {ref.label for ref, largest in lines.solvers
               if largest is not None and largest < max(lines.horizons)}  # fmt: skip
    assert trimmed == set(lines.trimmed) and all(lines.trimmed.values())


def test_labels_are_spelt_as_in_the_configs() -> None:
    config = load_suite_config("default")
    labels = {case.solver_label() for case in config.cases}
    doc = Path(config.source).read_text()
    assert all(f'"{label}"' in doc for label in labels)


def test_a_run_stored_under_an_old_label_is_not_reused(tmp_path: Path) -> None:
    """A stored row keyed by the long option name (``sqp[qp_solver=daqp]/...``), its hash
    the case's, is no row of the case (``sqp[qp=daqp]/...``): the case runs."""
    case = CaseConfig("sqp", policy=logistic(1.0), solver_options={"qp_solver": "daqp"})
    assert case.label() == "sqp[qp=daqp]/logistic(beta=1)/paper"
    old = "sqp[qp_solver=daqp]/logistic(beta=1)/paper"
    h = run_hash(case, {})
    plan = plan_suite([case], tmp_path, {old: {"key": old, "hash": h, "status": "ok"}}, False)
    assert [task.case for task in plan.todo] == [case] and plan.reused == 0
    stored = {case.label(): {"key": case.label(), "hash": h, "status": "ok"}}
    assert plan_suite([case], tmp_path, stored, False).todo == []


def test_the_suite_starts_each_worker_on_another_solver() -> None:
    cases = [CaseConfig(s, policy=fixed(a)) for s in ("pmp", "ipopt") for a in (0.5, 0.9)]
    order = [(c.solver, c.policy.get("alpha")) for c in interleaved(cases)]
    assert order == [("pmp", 0.5), ("ipopt", 0.5), ("pmp", 0.9), ("ipopt", 0.9)]


def test_the_check_commands_keep_the_solvers_order_on_several_workers() -> None:
    from benchmarks.cli.checks import in_order

    assert list(in_order(divmod, [7, 9, 11], 2, 4)) == [(1, 3), (2, 1), (2, 3)]
    assert list(in_order(divmod, [7, 9], 1, 4)) == [(1, 3), (2, 1)]


def test_the_install_stage_from_the_makefiles_record(tmp_path: Path) -> None:
    record = tmp_path / ".install"
    record.write_text("1000.5\n2.25\n0m0.01s 0m0.00s\n1m2.50s 0m3.25s\n")
    stage = bench.install_record(record, start=1060.5)
    assert stage["seconds"] == 60.0 and stage["cpu_s"] == 65.8 and stage["load"] == 2.25


def test_gcc_runs_are_logged_for_the_stage_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import casadi as ca

    from solvers import compile_cache, compiled, gcc_compile

    monkeypatch.setattr(compile_cache, "CACHE", tmp_path / "cache")
    log = tmp_path / "compiles.log"
    monkeypatch.setenv(gcc_compile.COMPILE_LOG_ENV, str(log))
    x = ca.SX.sym("x")
    f = ca.Function("bench_log_probe", [x], [ca.sin(x) * x])
    first = compiled.compile_located("bench_log_probe", [f])
    assert first.library is not None
    compiled._LOADED.clear()
    compiled.compile_located("bench_log_probe", [f])  # cached: no second gcc run
    totals = bench.compile_totals(log)
    assert totals["compiles"] == 1 and totals["compile_s"] >= 0.0
    assert totals["longest_compiles"][0].startswith("bench_log_probe ")
    assert bench.compile_totals(tmp_path / "absent.log")["compiles"] == 0


def test_make_bench_runs_the_core_studies_and_bench_full_every_one(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """``bench`` lists (and runs) the default study, the timing protocol and the report;
    ``--full`` every study; ``--only`` with ``--full`` is refused; the report names what a
    core run left out."""
    from benchmarks.cli.main import main
    from benchmarks.studies.registry import core_names, not_run
    from reports.tables import stage_table

    assert core_names() == "default,timing,report"
    assert main(["bench", "--list"]) == 0
    core = [line for line in capsys.readouterr().out.splitlines() if not line.startswith(" ")]
    assert [line.split(":")[0] for line in core] == ["default", "timing", "report"]
    assert main(["bench", "--full", "--list"]) == 0
    full = [line for line in capsys.readouterr().out.splitlines() if not line.startswith(" ")]
    assert len(full) == len(studies()) > 3
    assert main(["bench", "--full", "--only", "horizon", "--list"]) == 2
    assert "--only and --full exclude each other" in capsys.readouterr().err
    left = [s.title for s in not_run(core_names().split(","))]
    assert "real time" in left and "horizon" in left and "report" not in left
    (tmp_path / "stages.json").write_text(
        json.dumps(
            {
                "started": "-",
                "not_run": left,
                "calibration_ms": 31.25,
                "stages": [{"name": "default study", "seconds": 1}],
            }
        )
    )
    table = stage_table(tmp_path)
    assert table is not None and table["not_run"].startswith("vehicles, real time, robustness")
    assert table["calibration_ms"] == 31.25
    assert "ran the fixed calibration workload in 31.2 ms" in table["title"]
