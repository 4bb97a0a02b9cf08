"""A suite that survives its solvers: real misbehaving plugins (tests/plugins/misbehaving.py:
a segmentation fault, an ``os._exit(3)``, an endless loop, a memory blow-up) in a suite on
supervised local workers. Each costs exactly its own run, stored with its reason; every
other row equals the same row of a suite without the bad plugins; a second call reuses the
stopped rows, ``--rerun-failed`` computes them again."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.cli.main import main
from benchmarks.harness.isolation import resident_mb
from benchmarks.harness.store import load_results, load_trace
from benchmarks.harness.suite import RunLimits, run_suite
from benchmarks.harness.suite_config import load_suite_config
from formulations.errors import ConfigError
from reports.render import render_report

ROOT = Path(__file__).resolve().parents[1]
PLUGINS = ROOT / "tests" / "plugins" / "misbehaving.py"
STEPS = 8

# the deterministic part of a row and of its trace (timings and what depends on them left out)
ROW_FIELDS = ["hash", "status", "failures", "convergence_time_s", "path_rms_m", "path_max_m",
              "speed_mean", "effort", "violations", "iterations_median", "steps"]  # fmt: skip
TRACE_FIELDS = ["x", "y", "psi", "u", "v", "r", "s", "Fu", "Fv", "Fr", "vs", "alpha", "status",
                "iterations"]  # fmt: skip


def plugin(name: str) -> str:
    return f"{PLUGINS}:{name}"


def _config(tmp_path: Path, solvers: list[str], extra: str = "", name: str = "c.toml") -> Path:
    f = tmp_path / name
    listed = ", ".join(f'"{s}"' for s in solvers)
    f.write_text(f'solvers = [{listed}]\nscenarios = ["paper"]\nsteps = {STEPS}\n'
                 f'policies = [{{kind = "logistic", beta = 1.0}}]\n{extra}')  # fmt: skip
    return f


def _by_solver(table: pd.DataFrame) -> dict[str, pd.Series]:
    return {str(r.solver).rsplit(":", 1)[-1]: r for _, r in table.iterrows()}


def _same_rows(out: Path, reference: Path, solvers: list[str]) -> None:
    """The rows (and traces) of ``solvers`` in ``out`` equal those in ``reference``."""
    mine, theirs = _by_solver(load_results(out)), _by_solver(load_results(reference))
    for name in solvers:
        a, b = mine[name], theirs[name]
        assert a.status in ("ok", "failures"), a.message
        for column in ROW_FIELDS:
            assert a[column] == b[column] or (pd.isna(a[column]) and pd.isna(b[column])), column
        ta, tb = load_trace(out, str(a.hash)), load_trace(reference, str(b.hash))
        assert ta is not None and tb is not None
        pd.testing.assert_frame_equal(ta[TRACE_FIELDS], tb[TRACE_FIELDS])


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The suite without the bad plugins."""
    tmp = tmp_path_factory.mktemp("reference")
    config = _config(tmp, ["pmp", plugin("WellBehaved")])
    run_suite(list(load_suite_config(config).cases), tmp / "out", workers=2)
    return tmp / "out"


def test_a_segfault_costs_its_run_alone(tmp_path: Path, reference: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    config = _config(tmp_path, ["pmp", plugin("SegfaultAtFifth"), plugin("WellBehaved")])
    out = tmp_path / "out"
    assert main(["suite", "--config", str(config), "--workers", "2", "--out", str(out)]) == 1
    summary = capsys.readouterr().err
    assert "1 crashed, 0 timed out, 0 out of memory" in summary
    table = load_results(out)
    assert sorted(table.status) == ["crashed", "ok", "ok"]
    crashed = _by_solver(table)["SegfaultAtFifth"]
    assert crashed.exit_signal == 11 and crashed.last_step == 5 and pd.isna(crashed.exit_code)
    assert f"killed by signal 11 (SIGSEGV) at step 5 of {STEPS}" in crashed.message
    assert not (out / "runs" / f"{crashed.hash}.parquet").exists()
    _same_rows(out, reference, ["pmp", "WellBehaved"])

    # the report: a section of its own with the reason, the solver marked in its tables
    md = render_report(out)[0].read_text()
    assert "## Runs that did not finish" in md
    assert "| crashed | 5 | the run's process was killed by signal 11 (SIGSEGV) at step 5" in md
    assert md.count("segfault (1 crashed) |") >= 2  # its declared name; rankings, every score
    assert "1 run did not finish (1 crashed)" in md

    # a second call: the crash is a result, reused; --rerun-failed computes it again
    assert main(["suite", "--config", str(config), "--workers", "1", "--out", str(out)]) == 1
    assert "3 reused (same hash), 0 computed" in capsys.readouterr().err
    assert main(["suite", "--config", str(config), "--workers", "1", "--rerun-failed",
                 "--out", str(out)]) == 1  # fmt: skip
    err = capsys.readouterr().err
    assert "2 reused (same hash), 1 computed" in err and "1 crashed" in err
    again = _by_solver(load_results(out))
    assert again["SegfaultAtFifth"].last_step == 5  # on one worker (isolated too)
    assert again["pmp"].hash == _by_solver(table)["pmp"].hash


def test_exit_hang_and_memory_blow_up_cost_their_runs_alone(tmp_path: Path,
                                                            reference: Path) -> None:  # fmt: skip
    assert resident_mb(os.getpid()) is not None  # /proc readable: the memory limit is enforced here
    timeout_s, memory_mb = 12.0, 1536.0  # a worker with pmp set up holds ~200 MB
    bad = [plugin("ExitAtFifth"), plugin("EndlessLoop"), plugin("MemoryHog")]
    config = _config(tmp_path, ["pmp", *bad, plugin("WellBehaved")],
                     extra=f"run_timeout_s = {timeout_s}\n")  # fmt: skip
    suite = load_suite_config(config)
    assert suite.run_timeout_s == timeout_s
    out = tmp_path / "out"
    table = run_suite(list(suite.cases), out, workers=2,
                      limits=RunLimits(suite.run_timeout_s, memory_mb))  # fmt: skip
    rows = _by_solver(table)
    exited, loop, hog = rows["ExitAtFifth"], rows["EndlessLoop"], rows["MemoryHog"]
    assert exited.status == "crashed" and exited.exit_code == 3 and exited.last_step == 5
    assert f"exited with code 3 at step 5 of {STEPS}" in exited.message
    assert loop.status == "timeout" and loop.last_step == 5
    assert timeout_s <= loop.wall_s < timeout_s + 2.0
    assert f"wall-time limit of {timeout_s:g} s" in loop.message
    assert hog.status == "out-of-memory" and hog.last_step == 5
    assert f"memory limit of {memory_mb:g} MB" in hog.message
    assert hog.wall_s < timeout_s  # stopped for its memory, not its time
    _same_rows(out, reference, ["pmp", "WellBehaved"])


def test_limits_are_checked(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ConfigError, match="config: run_timeout_s must be a number > 0"):
        load_suite_config(_config(tmp_path, ["pmp"], extra="run_timeout_s = 0\n"))
    with pytest.raises(ConfigError, match="config: memory_limit_mb must be a number > 0"):
        load_suite_config(_config(tmp_path, ["pmp"], extra='memory_limit_mb = "big"\n'))
    config = _config(tmp_path, ["pmp"])
    for option, value in (("--run-timeout", "-1"), ("--memory-limit", "nan")):
        with pytest.raises(SystemExit) as exc:
            main(["suite", "--config", str(config), option, value, "--out", str(tmp_path / "o")])
        assert exc.value.code != 0
        assert capsys.readouterr().err.startswith(f"error: {option}: ")


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait(condition: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.1)
    return False


def _suite_in_flight(tmp_path: Path) -> tuple[subprocess.Popen[str], Path, list[int]]:
    """``suite`` (its own session) with two good runs and an endless one, once the good
    ones are stored and the endless one runs; returns the process, its out folder and the
    pids of its workers."""
    config = _config(tmp_path, ["pmp", plugin("WellBehaved"), plugin("EndlessLoop")])
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks", "suite", "--config",
                             str(config), "--workers", "2", "--out", str(out)], cwd=ROOT,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    assert _wait(lambda: len(load_results(out)) == 2, 120.0), "the good runs were not stored"
    workers = [p for p in _children(proc.pid) if _alive(p)]
    assert workers
    return proc, out, workers


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_to_the_session_stops_the_suite_and_its_workers(tmp_path: Path,
                                                                 sig: int) -> None:  # fmt: skip
    """Ctrl-C (SIGINT to the whole process group) or SIGTERM: the suite stops, says how
    many runs are stored, and stores no run as crashed (its workers ignore the signal and
    are stopped by the suite)."""
    proc, out, workers = _suite_in_flight(tmp_path)
    os.killpg(proc.pid, sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "error: interrupted; 2 runs are stored" in err
    assert sorted(load_results(out).status) == ["ok", "ok"]
    assert _wait(lambda: not any(_alive(p) for p in workers), 10.0)


def test_the_workers_die_with_the_suite(tmp_path: Path) -> None:
    """The suite killed outright (SIGKILL, no clean-up): its workers, the endless run's
    too, die with it."""
    proc, out, workers = _suite_in_flight(tmp_path)
    proc.kill()
    proc.communicate(timeout=30)
    assert _wait(lambda: not any(_alive(p) for p in workers), 10.0)
    assert sorted(load_results(out).status) == ["ok", "ok"]


def test_a_crash_in_conformance_is_a_non_conformance_with_its_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``conformance`` judges each solver in a supervised worker: the segfaulting plugin
    does not conform, for that reason; pmp, judged beside it, conforms as alone."""
    out = tmp_path / "out"
    code = main(["conformance", "--solver", f"pmp,{plugin('SegfaultAtFifth')}",
                 "--per-class", "1", "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 1, err
    assert "verdict: pmp conforms" in err
    assert (
        "verdict: segfault does not conform (contract converged): the "
        "check did not finish: its process was killed by signal 11 (SIGSEGV)"
    ) in err
    verdicts = pd.read_csv(out / "conformance_verdicts.csv").set_index("solver")
    crashed = verdicts.loc["segfault"]  # the name the plugin declares
    assert not crashed.conforms and crashed.instances == 0
    assert "killed by signal 11 (SIGSEGV)" in crashed.reason
    assert bool(verdicts.loc["pmp"].conforms)


def test_workers_that_end_together_with_fewer_jobs_left_than_idle_workers() -> None:
    """Both workers end their jobs while the consumer is busy, one job is left: the
    supervisor gives it to one idle worker and yields every job exactly once."""
    from benchmarks.harness.isolation import JobLimits, supervise
    from tests.doubles import nap

    jobs = [0.05, 0.05, 0.01]
    seen = []
    for job, result in supervise(jobs, nap, 2, JobLimits(lambda _: 60.0, None)):
        assert result == job
        seen.append(result)
        time.sleep(0.5)  # both running jobs end before the supervisor looks again
    assert sorted(seen) == sorted(jobs)


def test_a_suite_whose_every_run_stopped_stays_readable(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every run crashed: the table still has every required column (empty scores), so the
    same command reuses the stopped row, ``--rerun-failed`` computes it again, and the
    report says in one line that there is nothing to report and why."""
    config = _config(tmp_path, [plugin("SegfaultAtFifth")])
    out = tmp_path / "out"
    assert main(["suite", "--config", str(config), "--workers", "1", "--out", str(out)]) == 1
    (row,) = load_results(out).itertuples()
    assert row.status == "crashed" and pd.isna(row.path_rms_m)
    assert main(["suite", "--config", str(config), "--workers", "1", "--out", str(out)]) == 1
    assert "1 reused (same hash), 0 computed" in capsys.readouterr().err
    assert main(["suite", "--config", str(config), "--workers", "1", "--rerun-failed",
                 "--out", str(out)]) == 1  # fmt: skip
    assert "0 reused (same hash), 1 computed" in capsys.readouterr().err
    assert main(["report", str(out)]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("error: ") and "every run stopped before its end" in line
    assert "crashed" in line and "--rerun-failed" in line
