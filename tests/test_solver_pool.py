"""A suite worker's solver pool and its background table writer: a run on a pooled solver
(set up by an earlier run of another weighting) equals a run on a fresh one to the last
bit; a solver that diverged or a plugin is never pooled; the table is on disk within its
interval of the last row, and the final rows written when the writer closes."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.harness.cases import CaseConfig, case_scenario, run_case
from benchmarks.harness.environment import ROOT
from benchmarks.harness.solver_pool import SolverPool, pool_key
from benchmarks.harness.store import load_results
from benchmarks.harness.table_writer import TableWriter
from benchmarks.policies.policy_spec import fixed, logistic

STEPS = 25
PLUGIN = f"{ROOT / 'tests' / 'plugins' / 'misbehaving.py'}:WellBehaved"


def _key(case: CaseConfig) -> tuple[str, str, str]:
    return pool_key(case.solver, case.solver_options, case.resolved_scenario, case_scenario(case))


def _same(a: pd.DataFrame, b: pd.DataFrame) -> bool:
    """Every column but the solve times equal to the bit (NaN equal to NaN)."""
    columns = [c for c in a.columns if c != "solve_time_s"]
    return a[columns].equals(b[columns])


def test_a_pooled_solver_runs_as_a_fresh_one() -> None:
    first = CaseConfig(solver="sqp-rti", policy=fixed(0.99), steps=STEPS)
    second = CaseConfig(solver="sqp-rti", policy=logistic(1.0), steps=STEPS)
    pool = SolverPool()
    run_case(first, pool=pool)
    assert len(pool) == 1
    held = pool._held[_key(second)][1]
    summary, pooled, _ = run_case(second, pool=pool)
    assert pool._held[_key(second)][1] is held  # the same object ran the second case
    assert summary["setup_s"] == 0.0
    fresh_summary, fresh, _ = run_case(second)
    assert fresh_summary["setup_s"] > 0.0
    assert _same(pooled, fresh)
    assert summary["path_rms_m"] == fresh_summary["path_rms_m"]


def test_other_scenarios_options_and_plugins_get_their_own_solver() -> None:
    pool = SolverPool()
    base = CaseConfig(solver="pmp", policy=fixed(0.99), steps=5)
    run_case(base, pool=pool)
    run_case(CaseConfig(solver="pmp", policy=fixed(0.99), scenario="paper-ff", steps=5), pool=pool)
    run_case(CaseConfig(solver="pmp", policy=fixed(0.99), steps=5, seed=3, initial_offset_m=1.0),
             pool=pool)  # fmt: skip
    assert len(pool) == 3
    run_case(CaseConfig(solver=PLUGIN, policy=fixed(0.99), steps=5), pool=pool)
    assert len(pool) == 3
    small = SolverPool(size=2)
    for scenario in ("paper", "paper-ff", "paper"):
        run_case(CaseConfig(solver="pmp", policy=fixed(0.99), scenario=scenario, steps=5),
                 pool=small)  # fmt: skip
    assert len(small) == 2


def _rows_within(root: Path, n: int, seconds: float) -> bool:
    """Whether ``root``'s table holds ``n`` rows before ``seconds`` pass (the writer's thread
    writes it; a busy machine may delay the thread, never the outcome)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if (root / "results.csv").is_file() and len(load_results(root)) == n:
            return True
        time.sleep(0.02)
    return False


def test_the_table_follows_its_rows_and_closes_with_the_last(tmp_path: Path) -> None:
    row = {"key": "a", "hash": "h", "solver": "s", "solver_label": "s", "policy": "fixed",
           "alpha": 0.5, "beta": np.nan, "scenario": "paper", "seed": 0}  # fmt: skip
    writer = TableWriter(tmp_path, every_s=0.2)
    writer.submit([row])
    assert _rows_within(tmp_path, 1, 30.0)
    writer.submit([row, {**row, "key": "b"}])
    assert _rows_within(tmp_path, 2, 30.0)  # written by the thread, no run needed
    table = writer.close([row, {**row, "key": "b"}, {**row, "key": "c"}])
    assert list(table.key) == ["a", "b", "c"]
    assert list(load_results(tmp_path).key) == ["a", "b", "c"]


def test_a_solver_that_keeps_state_out_of_reset_s_reach_is_not_pooled() -> None:
    """CasADi's sqpmethod on qpOASES hot-starts from the previous call's active set: a
    second run on the same object would differ from a fresh one, so it is set up anew."""
    qp = {"qp_solver": "qpoases"}
    pool = SolverPool()
    run_case(CaseConfig("casadi-sqp", logistic(1.0), steps=60, solver_options=qp), pool=pool)
    assert len(pool) == 0
    second = CaseConfig("casadi-sqp", fixed(0.99), steps=60, solver_options=qp)
    summary, pooled, _ = run_case(second, pool=pool)
    assert summary["setup_s"] > 0.0
    assert _same(pooled, run_case(second)[1])
