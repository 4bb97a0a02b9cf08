"""The Dask path under misbehaving runs, with real processes on loopback (the scheduler and
``dask worker`` started as the README says, tests/test_distributed.py's cluster): a worker
killed (SIGKILL) in the middle of a run loses no run and duplicates none (Dask computes it
again on a worker that lives, the client stores each run once); a run that kills every
worker it is given (a segmentation fault) is stored as ``crashed``, the others as on the
local pool."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from benchmarks.harness.store import load_results

pytest.importorskip("distributed")

from tests.test_distributed import ROOT, cluster

PLUGINS = ROOT / "tests" / "plugins" / "misbehaving.py"
FIELDS = ["key", "hash", "status", "convergence_time_s", "path_rms_m", "path_max_m",
          "effort", "failures"]  # fmt: skip


def _config(tmp_path: Path, solvers: list[str], seeds: int = 1) -> Path:
    f = tmp_path / "c.toml"
    listed = ", ".join(f'"{s}"' for s in solvers)
    f.write_text(f'solvers = [{listed}]\nscenarios = ["noise"]\nsteps = 8\nseeds = {seeds}\n'
                 'policies = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    return f


def _suite(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "benchmarks", "suite", *args], cwd=ROOT,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip


def _rows(out: Path) -> pd.DataFrame:
    return load_results(out).sort_values("key").reset_index(drop=True)


@pytest.mark.slow
def test_a_worker_killed_mid_run_loses_no_run(tmp_path: Path) -> None:
    import distributed

    dask: Any = distributed  # untyped
    config = _config(tmp_path, [f"{PLUGINS}:Slow", "pmp"], seeds=3)
    local = _suite("--config", str(config), "--workers", "2", "--out", str(tmp_path / "local"))
    assert local.wait(timeout=300) == 0, local.communicate()[1]
    with cluster(tmp_path / "logs", {ROOT: 2}) as address:
        remote = _suite("--config", str(config), "--scheduler", address,
                        "--out", str(tmp_path / "dask"))  # fmt: skip
        with dask.Client(address, timeout="30s") as client:
            deadline, victim = time.monotonic() + 120, None
            while victim is None and time.monotonic() < deadline:
                busy = [w for w, keys in client.processing().items()
                        if any("execute_case" in str(k) for k in keys)]  # fmt: skip
                pids = client.run(os.getpid)
                # a worker some seconds into its runs (a slow run takes ~2 s)
                if busy and remote.poll() is None and len(load_results(tmp_path / "dask")):
                    victim = pids[busy[0]]
                time.sleep(0.2)
            assert victim is not None, "no worker was running a run"
            os.kill(victim, signal.SIGKILL)
        _, err = remote.communicate(timeout=300)
    assert remote.returncode == 0, err
    logs = "".join(f.read_text() for f in (tmp_path / "logs").glob("worker*.log"))
    assert f"Worker process {victim} was killed by signal 9" in logs  # the nanny saw it
    dask, mine = _rows(tmp_path / "dask"), _rows(tmp_path / "local")
    assert len(dask) == 6 and dask.key.is_unique and (dask.status == "ok").all()
    pd.testing.assert_frame_equal(dask[FIELDS], mine[FIELDS], check_exact=False, rtol=1e-9)


@pytest.mark.slow
def test_a_run_that_kills_its_workers_is_stored_as_crashed(tmp_path: Path) -> None:
    config = _config(tmp_path, [f"{PLUGINS}:SegfaultAtFifth", "pmp"])
    with cluster(tmp_path / "logs", {ROOT: 2}) as address:
        remote = _suite("--config", str(config), "--scheduler", address,
                        "--out", str(tmp_path / "dask"))  # fmt: skip
        _, err = remote.communicate(timeout=300)
    assert remote.returncode == 1, err
    assert "1 crashed" in err.strip().splitlines()[-2]
    rows = _rows(tmp_path / "dask")
    assert sorted(rows.status) == ["crashed", "ok"]
    crashed = rows[rows.status == "crashed"].iloc[0]
    assert "the Dask workers that ran it died" in crashed.message


@pytest.mark.slow
def test_the_scheduler_killed_the_same_command_resumes_from_the_store(tmp_path: Path) -> None:
    import distributed

    dask: Any = distributed  # untyped
    config = _config(tmp_path, [f"{PLUGINS}:Slow"], seeds=4)
    out = tmp_path / "dask"
    with cluster(tmp_path / "logs", {ROOT: 2}) as address:
        remote = _suite("--config", str(config), "--scheduler", address, "--out", str(out))
        with dask.Client(address, timeout="30s") as client:
            scheduler = client.run_on_scheduler(os.getpid)
        deadline = time.monotonic() + 120
        while not len(load_results(out)) and time.monotonic() < deadline:
            time.sleep(0.1)
        os.kill(scheduler, signal.SIGKILL)
        _, err = remote.communicate(timeout=120)
    lines = err.strip().splitlines()
    assert remote.returncode == 2, err
    assert lines[-1].startswith(f"error: --scheduler: lost the connection to {address}"), err
    stored = len(load_results(out))
    assert 1 <= stored < 4
    with cluster(tmp_path / "logs-again", {ROOT: 2}) as address:
        again = _suite("--config", str(config), "--scheduler", address, "--out", str(out))
        _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert f"{stored} reused (same hash), {4 - stored} computed" in err
    rows = _rows(out)
    assert len(rows) == 4 and rows.key.is_unique and (rows.status == "ok").all()
