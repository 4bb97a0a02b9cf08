"""The folder of one run (``python -m benchmarks run --out DIR``): a one-row results store,
the same row and trace a suite stores for that case (:mod:`benchmarks.harness.store`),
and beside it the run's summary.json and steps.csv, both taken from that one record.

Layout::

    results.csv, runs/<hash>.parquet, scenarios/<name>-<digest>.toml, environment.json
                 the store, as a suite writes it, holding this one run
    summary.json the summary the row is flattened from (nested fields kept nested)
    steps.csv    the trace's steps columns (:data:`~benchmarks.harness.trace.STEP_COLUMNS`)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.harness.cases import CaseConfig
from benchmarks.harness.environment import code_stamp
from benchmarks.harness.io import write_csv, write_json
from benchmarks.harness.run_task import Outcome, Task, environment_record, record_case, run_hash
from benchmarks.harness.store import (
    StoreError,
    load_results,
    load_trace,
    results_path,
    save_environment,
    save_scenario,
    stored_scenario,
)
from benchmarks.harness.suite import store_outcome
from benchmarks.harness.trace import steps_of
from formulations.errors import ConfigError
from formulations.scenario import Scenario

SUMMARY_JSON = "summary.json"
STEPS_CSV = "steps.csv"


def is_run_dir(root: Path) -> bool:
    """A folder ``run`` wrote (it holds summary.json), whether or not it has the store."""
    return (root / SUMMARY_JSON).is_file()


def check_run_out(out: Path) -> None:
    """Refuse (ConfigError) an ``--out`` that holds a suite's store: ``run`` would replace
    its table by one row."""
    if results_path(out).is_file() and not is_run_dir(out):
        raise ConfigError(f"out: {out} holds a suite's results (results.csv, no summary.json); "
                          "give run a folder of its own")  # fmt: skip


def record_run(case: CaseConfig) -> tuple[Outcome, dict[str, Any]]:
    """Run ``case`` in this process as a suite's worker would (hash, row, trace) and its
    summary; raises what the run raises."""
    return record_case(Task(case, run_hash(case), code_stamp()))


def write_run_dir(out: Path, case: CaseConfig, outcome: Outcome, summary: dict[str, Any]
                  ) -> None:  # fmt: skip
    """Write ``out`` as the folder of this one run, replacing a previous run's record."""
    check_run_out(out)
    out.mkdir(parents=True, exist_ok=True)
    for stale in [*out.glob("runs/*.parquet"), *out.glob("scenarios/*.toml"), *out.glob(".*.tmp")]:
        stale.unlink()  # a previous run's record in this folder: the store holds one run
    save_environment(out, environment_record())
    store_outcome(out, {}, outcome, save_scenario(out, case.resolved_scenario), 1)
    write_json(out / SUMMARY_JSON, summary)
    if outcome.trace is not None:
        write_csv(out / STEPS_CSV, steps_of(outcome.trace))


def load_run_dir(root: Path) -> tuple[pd.Series, pd.DataFrame, Scenario]:
    """The run's row, trace and resolved scenario from ``root``'s store; StoreError (one
    line) for a folder from before ``run`` kept a store, or one holding another count."""
    if not results_path(root).is_file():
        raise StoreError(f"{root}: a run's folder from before runs kept their record "
                         "(summary.json and steps.csv, no results.csv); re-run it with "
                         "python -m benchmarks run ... --out DIR")  # fmt: skip
    table = load_results(root)
    if len(table) != 1:
        raise StoreError(f"{root}: a run's folder holds one run, its results.csv {len(table)}")
    row = table.iloc[0]
    trace = load_trace(root, str(row["hash"]))
    if trace is None:
        raise StoreError(f"{root}: the run's trace runs/{row['hash']}.parquet is missing")
    try:
        scenario = stored_scenario(root, row)
    except ConfigError as exc:
        raise StoreError(f"{root}: the run's scenario cannot be rebuilt ({exc})") from None
    return row, trace, scenario
