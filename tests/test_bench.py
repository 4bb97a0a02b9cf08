"""make bench's pieces: the stage runner and its stages.json, the horizon study on a
process pool, labels spelt as in the configs, and stored runs kept across a relabel."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pandas as pd
import pytest

from benchmarks import bench
from benchmarks.cases import CaseConfig
from benchmarks.cli import build_parser
from benchmarks.horizon import horizon_study
from benchmarks.suite import _renamed, _row_base, interleaved
from benchmarks.suite_config import load_suite_config
from reports.tables import horizon_table, stage_table


def test_every_stage_command_is_a_valid_command_line() -> None:
    parser = build_parser()
    stages = bench.bench_stages(Path("out"))
    assert [s.name for s in stages][-1] == "report"
    for stage in stages:
        for argv in stage.commands:
            parser.parse_args(list(argv))  # exits on a bad command line


def test_bench_records_each_stage_and_stops_at_a_failure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = ("run", "--solver", "pmp", "--weights", "fixed", "--steps", "2",
           "--out", str(tmp_path / "one"))  # fmt: skip
    stages = [bench.Stage("one run", "a 2-step run", (run,)),
              bench.Stage("report", "of a folder without results", (("report", str(tmp_path)),)),
              bench.Stage("never", "not reached", (run,))]  # fmt: skip
    monkeypatch.setattr(bench, "bench_stages", lambda out: stages)
    status = bench.run_bench(tmp_path, since=time.time() - 3.0)
    assert status == 2  # the report's "no results" error
    doc = json.loads((tmp_path / "stages.json").read_text())
    names = [s["name"] for s in doc["stages"]]
    assert names == ["install", "one run", "report"]
    install, one, report = doc["stages"]
    assert 3.0 <= install["seconds"] < 10.0 and one["status"] == 0 and report["status"] == 2
    assert one["cpu_s"] > 0 and one["commands"][0].startswith("python -m benchmarks run")
    table = stage_table(tmp_path)
    assert table is not None and table["rows"][-1][0] == "total"
    assert table["total_s"] == pytest.approx(sum(s["seconds"] for s in doc["stages"]))


def test_horizon_study_on_two_workers(tmp_path: Path) -> None:
    solvers = (("ipopt", {}, (10, 20)), ("pmp", {}, (10,)))
    table = horizon_study(tmp_path, steps=3, workers=2, solvers=solvers)
    assert list(zip(table.solver, table.N, strict=True)) == [("ipopt", 10), ("ipopt", 20),
                                                            ("pmp", 10)]  # fmt: skip
    stored = pd.read_csv(tmp_path / "horizon.csv")
    assert set(stored.solver_family) == {"interior-point", "barrier-pmp"}
    assert stored.solver_reference.tolist() == [True, True, False]
    shown = horizon_table(tmp_path)
    assert shown is not None and "pmp: not run at every N" in shown["note"]


def test_labels_are_spelt_as_in_the_configs() -> None:
    assert CaseConfig("sqp", solver_options={"qp_solver": "daqp"}).solver_label() == "sqp[qp=daqp]"
    config = load_suite_config("default")
    labels = {case.solver_label() for case in config.cases}
    doc = (Path(config.source)).read_text()
    assert all(f'"{label}"' in doc for label in labels)


def test_a_relabelled_run_replaces_its_stored_row() -> None:
    case = CaseConfig("sqp", solver_options={"qp_solver": "daqp"})
    old = {**_row_base(case, "h"), "key": "sqp[qp_solver=daqp]/logistic(beta=1)/paper"}
    other = {**_row_base(CaseConfig("pmp"), "h2")}
    rows = {old["key"]: old, other["key"]: other}
    assert _renamed(rows, [case]) == [old["key"]]
    assert _renamed(rows, [CaseConfig("pmp")]) == []


def test_the_suite_starts_each_worker_on_another_solver() -> None:
    cases = [CaseConfig(s, weights="fixed", alpha=a) for s in ("pmp", "ipopt") for a in (0.5, 0.9)]
    order = [(c.solver, c.alpha) for c in interleaved(cases)]
    assert order == [("pmp", 0.5), ("ipopt", 0.5), ("pmp", 0.9), ("ipopt", 0.9)]
