"""The distributed path as docs/cli.md gives it: ``dask scheduler`` and ``dask worker`` started
as separate processes (from the repository root, PYTHONPATH set, loopback only), the suite
run through them from the command line, the numbers equal to the local pool's; and the
cluster set up wrong (a scheduler that cannot import the suite, a worker on other code)
refused before any run, in one line."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.harness.suite_config import load_suite_config

pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[1]
DASK = Path(sys.executable).with_name("dask")
START_TIMEOUT_S = 60.0
SCORES = ["convergence_time_s", "path_rms_m", "path_max_m", "speed_rms", "speed_mean",
          "constraint_margin", "violations", "effort", "iterations_median", "failures"]  # fmt: skip


def scheduler_args(port: int) -> list[str]:
    """docs/cli.md's scheduler command, on ``port``."""
    return ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"]


def worker_args(address: str, n: int) -> list[str]:
    """docs/cli.md's worker command: ``n`` processes of one thread each."""
    return ["worker", address, "--nworkers", str(n), "--nthreads", "1", "--no-dashboard"]


def test_the_docs_give_these_commands() -> None:
    readme = (ROOT / "docs" / "cli.md").read_text()
    assert "export PYTHONPATH=$PWD" in readme
    for args in (scheduler_args(8786), worker_args("tcp://127.0.0.1:8786", 2)):
        assert " ".join([".venv/bin/dask", *args]) in readme
    assert "suite --config quick --scheduler tcp://127.0.0.1:8786" in readme


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _wait_for_port(port: int, proc: subprocess.Popen[bytes], log: Path) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"the scheduler exited: {log.read_text()}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise AssertionError(f"no scheduler on port {port} after {START_TIMEOUT_S} s")


def _wait_for_workers(address: str, n: int) -> None:
    import distributed

    with distributed.Client(address, timeout="30s") as client:
        client.wait_for_workers(n, timeout=START_TIMEOUT_S)


def _stop(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM to the process (dask shuts its nannies down), then its session if needed."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the session this test started
            proc.wait(timeout=10)


@contextmanager
def cluster(logs: Path, workers: dict[Path, int], scheduler_path: bool = True) -> Iterator[str]:
    """A scheduler on a free loopback port and ``dask worker`` processes, ``workers`` maps
    the checkout each worker process group is started from (cwd and PYTHONPATH, as the
    docs/cli.md says) to its number of processes. ``scheduler_path`` False starts the scheduler
    without PYTHONPATH, away from the repository. Yields the address; stops them all."""
    logs.mkdir(parents=True, exist_ok=True)
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    started: list[subprocess.Popen[bytes]] = []

    def start(args: list[str], cwd: Path, path: Path | None, log: Path) -> subprocess.Popen[bytes]:
        proc_env = {**env, "PYTHONPATH": str(path)} if path is not None else env
        proc = subprocess.Popen([str(DASK), *args], cwd=cwd, env=proc_env,
                                stdout=subprocess.DEVNULL, stderr=log.open("wb"),
                                start_new_session=True)  # fmt: skip
        started.append(proc)
        return proc

    try:
        sched_cwd = ROOT if scheduler_path else logs
        scheduler = start(scheduler_args(port), sched_cwd, ROOT if scheduler_path else None,
                          logs / "scheduler.log")  # fmt: skip
        _wait_for_port(port, scheduler, logs / "scheduler.log")
        for i, (checkout, n) in enumerate(workers.items()):
            start(worker_args(address, n), checkout, checkout, logs / f"worker{i}.log")
        _wait_for_workers(address, sum(workers.values()))
        yield address
    finally:
        for proc in reversed(started):
            _stop(proc)


def _suite(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchmarks", "suite", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)  # fmt: skip


def _same_results(local: Path, remote: Path) -> pd.DataFrame:
    a = pd.read_csv(local / "results.csv").sort_values("key").reset_index(drop=True)
    b = pd.read_csv(remote / "results.csv").sort_values("key").reset_index(drop=True)
    assert list(a.key) == list(b.key)
    key = ["key", "hash", "status", "success", "message"]  # the outcome has no timing in it
    pd.testing.assert_frame_equal(a[key + SCORES], b[key + SCORES], check_exact=False, rtol=1e-9)
    return a


@pytest.mark.slow
def test_the_quick_suite_through_dask_processes_equals_the_local_pool(tmp_path: Path) -> None:
    """docs/cli.md's commands, as separate processes: the runs of the quick suite and a
    seeded Monte-Carlo sweep (initial states and noise drawn per seed) give the local
    pool's keys, hashes and scores."""
    mc = tmp_path / "mc.toml"
    mc.write_text('solvers = ["pmp", "ipopt"]\nscenarios = ["noise", "circle-centre"]\n'
                  'steps = 20\nseeds = 2\ninitial_offset_m = 2.0\ninitial_heading = "any"\n'
                  'policies = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    for config in ("quick", str(mc)):
        local = _suite("--config", config, "--workers", "2", "--out", str(tmp_path / "local"))
        assert local.returncode == 0, local.stderr
    with cluster(tmp_path / "logs", {ROOT: 2}) as address:
        for config in ("quick", str(mc)):
            remote = _suite("--config", config, "--scheduler", address,
                            "--out", str(tmp_path / "dask"))  # fmt: skip
            assert remote.returncode == 0, remote.stderr
            assert "0 reused (same hash)" in remote.stderr.splitlines()[-1]
    table = _same_results(tmp_path / "local", tmp_path / "dask")
    assert len(table) == len(load_suite_config("quick").cases) + 8  # and the sweep's 8
    drawn = table[table.scenario.isin(["noise", "circle-centre"])]
    assert drawn.initial_state.nunique() == 4  # 2 seeds x 2 scenarios, drawn, not the nominal


def _other_checkout(tmp_path: Path) -> Path:
    """A copy of the code folders in its own git repository, then changed (a dirty tree)."""
    copy = tmp_path / "other"
    for name in ("formulations", "solvers", "benchmarks", "reports"):
        shutil.copytree(ROOT / name, copy / name, ignore=shutil.ignore_patterns("__pycache__"))
    git = ["git", "-c", "user.name=test", "-c", "user.email=test@example.org"]
    for args in (["init", "-q"], ["add", "."], ["commit", "-q", "-m", "copy"]):
        subprocess.run([*git, *args], cwd=copy, check=True, capture_output=True, timeout=60)
    with (copy / "benchmarks" / "scores.py").open("a") as fh:
        fh.write("# a local change\n")
    return copy


@pytest.mark.slow
def test_a_worker_on_other_code_is_refused_before_any_run(tmp_path: Path) -> None:
    """A worker started from another checkout (another commit, a changed tree) would store
    its numbers under the client's stamp: the suite refuses, one line, exit 2, no run."""
    other = _other_checkout(tmp_path)
    with cluster(tmp_path / "logs", {ROOT: 1, other: 1}) as address:
        proc = _suite("--config", "quick", "--scheduler", address, "--out", str(tmp_path / "o"))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: --scheduler: worker tcp://127.0.0.1:"), lines[0]
    assert "+dirty." in lines[0] and "(the client's: " in lines[0]
    assert not (tmp_path / "o").exists()  # refused before anything was written


@pytest.mark.slow
def test_a_scheduler_that_cannot_import_the_suite_is_named(tmp_path: Path) -> None:
    """The old trap: a scheduler started away from the repository without
    PYTHONPATH cannot deserialise the suite's tasks. One line says what to do."""
    with cluster(tmp_path / "logs", {ROOT: 1}, scheduler_path=False) as address:
        proc = _suite("--config", "quick", "--scheduler", address, "--out", str(tmp_path / "o"))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"error: --scheduler: the cluster at {address} cannot load the "
                               "suite's code (ModuleNotFoundError"), lines[0]  # fmt: skip
    assert lines[0].endswith("with PYTHONPATH=$PWD (README: Run a study)")
    assert not (tmp_path / "o").exists()
