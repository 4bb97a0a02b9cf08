"""The timing protocol: stored runs timed again on one pinned CPU, the decisions checked
against the stored ones, the figures in the report; and outcomes that do not move with
the machine's load."""

from __future__ import annotations

import gc
import json
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.harness.suite import run_suite
from benchmarks.harness.suite_config import load_suite_config
from benchmarks.studies.timing import (
    TIMING_CONDITIONS_JSON,
    TIMING_CSV,
    disagreeing,
    run_timing,
    set_up,
    summarise,
    time_run,
    timed_cases,
)
from benchmarks.studies.timing_process import frozen_heap
from reports.render import render_report

ROOT = Path(__file__).resolve().parents[1]
STEPS = 20
OUTCOME = ["key", "hash", "status", "success", "failures", "message", "convergence_time_s",
           "path_rms_m", "speed_mean", "constraint_margin", "effort"]  # fmt: skip


def _config(tmp_path: Path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text('solvers = ["ipopt", "pmp", "pmp-rt"]\nscenarios = ["paper"]\n'
                    f'seeds = [0]\nsteps = {STEPS}\n'
                    'policies = [{ kind = "logistic", beta = 1.0 }, '
                    '{ kind = "fixed", alpha = 0.5 }]\n')  # fmt: skip
    return path


def _study(tmp_path: Path, name: str) -> tuple[Path, Path]:
    config = _config(tmp_path)
    out = tmp_path / name
    run_suite(list(load_suite_config(config).cases), out, workers=1)
    return config, out


def test_the_protocol_times_every_stored_run_again_and_checks_its_decisions(
    tmp_path: Path,
) -> None:
    """Through the command line: every solver's every case timed in every pass, the same
    decisions as the stored runs, the conditions written; the process's CPUs are the
    pinned one's only while it times."""
    config, out = _study(tmp_path, "study")
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks", "timing", "--config", str(config), "--passes",
         "2", "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = pd.read_csv(out / TIMING_CSV)
    assert len(rows) == 3 * 2 * 2  # solvers x cases x passes
    assert rows.replay_equal.all() and (rows.replay_max_diff == 0.0).all()
    assert (rows.median_ms > 0).all() and (rows.steps == STEPS).all()
    conditions = json.loads((out / TIMING_CONDITIONS_JSON).read_text())
    assert conditions["passes"] == 2 and conditions["warmup_passes"] == 1
    if hasattr(os, "sched_getaffinity"):
        assert conditions["cpu"] in os.sched_getaffinity(0)
    summary = summarise(rows, "ipopt").set_index("solver_label")
    assert summary.loc["ipopt", "vs_yardstick"] == 1.0
    assert 0 < summary.loc["pmp", "vs_yardstick"] < 1.0  # pmp is the faster one here


def test_a_timed_run_that_is_not_the_stored_one_is_flagged(tmp_path: Path) -> None:
    """The replay check can fail: one stored input moved by 1 N makes the timed run
    differ from it, and the row says so."""
    config, out = _study(tmp_path, "study")
    cases = [c for c in timed_cases(load_suite_config(config)) if c.solver == "pmp"]
    timed = set_up(cases[:1], out, STEPS)
    assert time_run(timed[0])["replay_equal"]
    assert timed[0].recorded is not None
    timed[0].recorded = timed[0].recorded.copy()
    timed[0].recorded[3, 0] += 1.0
    figures = time_run(timed[0])
    assert not figures["replay_equal"] and figures["replay_max_diff"] > 1e-4


def test_run_timing_restores_the_processs_cpus_and_its_collector(tmp_path: Path) -> None:
    config, out = _study(tmp_path, "study")
    before = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    cases = set_up(timed_cases(load_suite_config(config))[:2], out, 5)
    rows, conditions = run_timing(cases, passes=1, warmup=0)
    assert len(rows) == 2
    if before is not None:
        assert os.sched_getaffinity(0) == before
    assert gc.get_freeze_count() == 0 and conditions["gc_full_collections"] >= 0


def test_the_set_up_is_out_of_the_collectors_reach_while_timing() -> None:
    """Inside the context the objects alive at its start are frozen (a full collection
    does not scan them) and full collections are counted; after it, nothing is frozen."""
    kept = [[i] for i in range(10_000)]
    with frozen_heap() as full_collections:
        assert gc.get_freeze_count() >= len(kept)
        gc.collect()
        assert full_collections() == 1
    assert gc.get_freeze_count() == 0


def test_passes_disagree_where_a_solvers_pass_medians_range_beyond_the_agreement() -> None:
    """Per solver, the pass medians are the medians over its cases; their range over
    their median against the agreement."""
    rows = pd.DataFrame(
        [("a", k, p, ms) for p, (one, two) in enumerate([(1.0, 3.0), (1.04, 3.0)])
         for k, ms in (("x", one), ("y", one), ("z", two))]  # a: medians 1.0 and 1.04
        + [("b", k, p, ms) for p, m in enumerate([1.0, 1.2]) for k, ms in (("x", m), ("y", m))],
        columns=["solver_label", "key", "pass", "median_ms"],
    )  # fmt: skip
    assert disagreeing(rows, 0.05) == ["b"]
    assert disagreeing(rows, 0.03) == ["a", "b"]
    assert disagreeing(rows, 0.25) == []


def test_a_third_pass_runs_only_while_the_passes_disagree(tmp_path: Path) -> None:
    """At least ``min_passes``; more, up to ``passes``, while some solver disagrees: an
    agreement nothing meets gives every pass, one everything meets the least."""
    config, out = _study(tmp_path, "study")
    cases = set_up(timed_cases(load_suite_config(config))[:2], out, 5)
    rows, conditions = run_timing(cases, passes=3, warmup=0, min_passes=1,
                                  agreement=float("inf"))  # fmt: skip
    assert conditions["passes"] == 1 and set(rows["pass"]) == {0}
    assert conditions["disagreeing"] == [] and conditions["max_passes"] == 3
    rows, conditions = run_timing(cases, passes=3, warmup=0, min_passes=1, agreement=-1.0)
    assert conditions["passes"] == 3 and set(rows["pass"]) == {0, 1, 2}
    assert conditions["disagreeing"] == sorted({tc.label for tc in cases})


def test_the_report_takes_its_step_times_from_the_protocol(tmp_path: Path) -> None:
    """The leaderboard's median and worst run's p99 are the protocol's per-solver figures,
    the same as the protocol's table (the median over passes of each pass's median over
    the runs; the worst run's p99, each run's the median over the passes), its note and the
    timing section say how they were taken."""
    config, out = _study(tmp_path, "study")
    cases = set_up(timed_cases(load_suite_config(config)), out, STEPS)
    rows, conditions = run_timing(cases, passes=2, warmup=1)
    rows.to_csv(out / TIMING_CSV, index=False)
    (out / TIMING_CONDITIONS_JSON).write_text(json.dumps(conditions))
    md, _ = render_report(out)
    text = md.read_text()
    assert "How the timings were taken: one process pinned to CPU" in text
    assert "step times from the timing protocol" in text
    mine = rows[rows.solver_label == "pmp"]
    median = mine.groupby("pass").median_ms.median().median()
    p99 = mine.groupby("key").p99_ms.median().max()
    lines = [r for r in text.splitlines() if r.startswith("| pmp |")]
    board, protocol = lines[0], lines[1]  # the leaderboard's row, the protocol table's
    # the median marked "(unstable)" where its passes spread: what the machine's load did
    assert re.search(rf"\| {median:.3f}( \(unstable\))? \| {p99:.3f} \|", board), board
    assert protocol.startswith(f"| pmp | {median:.3f}") and f"| {p99:.3f} |" in protocol


@contextmanager
def _cpu_burners(n: int) -> Iterator[None]:
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait(timeout=10)


@pytest.mark.slow
def test_outcomes_are_the_same_on_a_quiet_and_a_loaded_machine(tmp_path: Path) -> None:
    """The same small study, once as it comes and once beside a CPU-bound process on each
    core: identical outcomes and scores (only the timing columns may differ)."""
    _, quiet = _study(tmp_path, "quiet")
    with _cpu_burners(2):
        _, loaded = _study(tmp_path, "loaded")
    a = pd.read_csv(quiet / "results.csv").sort_values("key").reset_index(drop=True)
    b = pd.read_csv(loaded / "results.csv").sort_values("key").reset_index(drop=True)
    pd.testing.assert_frame_equal(a[OUTCOME], b[OUTCOME], check_exact=True)
