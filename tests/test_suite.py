"""The suite: config parsing, isolation of failing runs, resumption, and a real Dask cluster."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from benchmarks.suite import run_suite
from benchmarks.suite_config import load_suite_config, parse_solver
from formulations.errors import ConfigError

SCORES = ["convergence_time_s", "path_rms_m", "path_max_m", "speed_rms", "speed_mean",
          "constraint_margin", "violations", "effort", "iterations_median", "failures"]  # fmt: skip


def _config(tmp_path: Path, solvers: str, steps: int = 15, name: str = "c.toml") -> Path:
    f = tmp_path / name
    f.write_text(f'solvers = [{solvers}]\nscenarios = ["paper"]\nsteps = {steps}\n'
                 'weights = [{kind = "logistic", beta = 1.0}, '
                 '{kind = "fixed", alpha = 0.5}]\n')  # fmt: skip
    return f


def test_solver_specs() -> None:
    assert parse_solver("sqp[qp=daqp]") == ("sqp", {"qp_solver": "daqp"})
    assert parse_solver("pmp[max_iter=3,realtime=true]") == (
        "pmp",
        {"max_iter": 3, "realtime": True},
    )
    with pytest.raises(ConfigError, match="unknown option 'colour=red'"):
        parse_solver("pmp[colour=red]")
    with pytest.raises(ConfigError, match="unknown solver 'pmq'"):
        parse_solver("pmq")


def test_shipped_configs_expand() -> None:
    default = load_suite_config("default")
    # 19 solver variants (peers included) x 5 paper weightings, plus 3 policies x 3
    # solvers; x 2 scenarios
    assert len(default.cases) == (19 * 5 + 3 * 3) * 2
    solving = {c.solver_label() for c in default.cases if c.weights != "fixed"
               and c.weights != "logistic"}  # fmt: skip
    assert solving == {"ipopt", "pmp", "sqp"}
    assert len(load_suite_config("quick").cases) == 8 * 2  # 8 solver variants, 2 scenarios


def test_failing_run_is_isolated_and_rerun_skips(tmp_path: Path) -> None:
    config = _config(tmp_path, '"pmp", "sqp[qp=nonexistent]"')
    cases = list(load_suite_config(config).cases)
    out = tmp_path / "out"
    table = run_suite(cases, out, workers=1)
    assert len(table) == 4
    bad = table[table.solver_label == "sqp[qp=nonexistent]"]
    assert (bad.status == "error").all()
    assert bad.message.str.contains("nonexistent").all()
    good = table[table.solver == "pmp"]
    assert (good.status == "ok").all()
    assert all((out / "runs" / f"{h}.parquet").is_file() for h in good.hash)
    before = (out / "results.csv").read_text()
    calls: list[int] = []
    again = run_suite(cases[:2], out, workers=1, progress=calls.append)
    assert calls == [2]  # both pmp runs were skipped, nothing ran
    assert (out / "results.csv").read_text() == before
    assert len(again) == 4


def test_monte_carlo_sweep_on_a_dask_cluster_gives_the_local_results(tmp_path: Path) -> None:
    """The robustness sweep's path: seeded initial conditions and measurement noise, run
    on a real Dask cluster (started here on loopback) and locally, the same numbers."""
    distributed = pytest.importorskip("distributed")
    config = tmp_path / "mc.toml"
    config.write_text('solvers = ["pmp", "ipopt"]\nscenarios = ["noise", "circle-centre"]\n'
                      'steps = 20\nseeds = 2\ninitial_offset_m = 2.0\ninitial_heading = "any"\n'
                      'weights = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    cases = list(load_suite_config(config).cases)
    assert len(cases) == 8 and len({c.seed for c in cases}) == 2
    local = run_suite(cases, tmp_path / "local", workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:  # fmt: skip
        remote = run_suite(cases, tmp_path / "dask", scheduler=cluster.scheduler_address)
    key = ["key", "hash"]
    a = local.sort_values("key").reset_index(drop=True)
    b = remote.sort_values("key").reset_index(drop=True)
    assert list(a.key) == list(b.key)
    pd.testing.assert_frame_equal(a[key + SCORES], b[key + SCORES], check_exact=False, rtol=1e-9)
    assert a.initial_state.nunique() == 4  # 2 seeds x 2 scenarios, drawn, not the nominal
