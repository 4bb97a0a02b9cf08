"""Run a suite: plan the cases of a config, skip those already stored, run the rest on a
local process pool or a Dask cluster, and store every outcome as soon as it arrives.

Each run is isolated: an exception inside a run becomes a row with status ``error`` and
its message; the other runs go on. The table is rewritten atomically after every run, so
an interrupted suite (SIGINT, SIGTERM, a killed worker) leaves every completed run on disk,
and the same command later completes the rest.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.cases import CaseConfig, run_case
from benchmarks.environment import git_commit, machine, package_versions
from benchmarks.store import load_results, save_environment, save_results, save_trace
from solvers.registry import REGISTRY


def run_hash(case: CaseConfig) -> str:
    """Hash of everything that decides a run's numbers (16 hex digits)."""
    identity = {
        "case": asdict(case), "registered_options": REGISTRY[case.solver].options,
        "versions": package_versions(), "commit": git_commit(), "machine": machine(),
    }  # fmt: skip
    blob = json.dumps(identity, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


@dataclass
class Outcome:
    """What a worker sends back: the summary row and the per-step trace (None on error)."""

    row: dict[str, Any]
    trace: pd.DataFrame | None = field(default=None)


def _row_base(case: CaseConfig, h: str) -> dict[str, Any]:
    return {
        "key": case.label(), "hash": h, "solver": case.solver, "solver_label": case.solver_label(),
        "solver_options": json.dumps(case.solver_options, sort_keys=True),
        "weights": case.weights, "alpha": case.alpha if case.weights == "fixed" else np.nan,
        "beta": case.beta if case.weights in ("logistic", "stabilizing") else np.nan,
        "eps": case.eps if case.weights == "lexicographic" else np.nan,
        "slack": case.slack if case.weights == "stabilizing" else np.nan,
        "scenario": case.scenario, "seed": case.seed, "commit": git_commit(),
        "initial_offset_m": case.initial_offset_m, "initial_heading": case.initial_heading,
        "cpu": machine()["cpu"], "cores": machine()["cores"],
    }  # fmt: skip


IDENTITY = (
    "solver",
    "solver_options",
    "weights",
    "alpha",
    "beta",
    "eps",
    "slack",
    "scenario",
    "seed",
    "initial_offset_m",
    "initial_heading",
)
"""The row fields that identify a case apart from its key (which follows the label's
spelling): a stored row with the same identity under another key is the same case."""


def _identity(row: dict[str, Any]) -> tuple[Any, ...]:
    """The row's :data:`IDENTITY` fields, NaN and missing cells as None."""
    values = (row.get(f) for f in IDENTITY)
    return tuple(None if v is None or (isinstance(v, float) and math.isnan(v)) else v
                 for v in values)  # fmt: skip


def _renamed(rows: dict[str, dict[str, Any]], cases: list[CaseConfig]) -> list[str]:
    """Keys of stored rows that hold a planned case under an older key (a renamed label)."""
    planned = {case.label() for case in cases}
    identities = {_identity(_row_base(case, "")) for case in cases}
    return [key for key, row in rows.items()
            if key not in planned and _identity(row) in identities]  # fmt: skip


def execute_case(case: CaseConfig) -> Outcome:
    """Run one case in this process; never raises (an exception becomes an error row)."""
    h = run_hash(case)
    base = _row_base(case, h)
    tic = time.perf_counter()
    try:
        summary, steps, log = run_case(case)
    except Exception as exc:  # a crashing run is a recorded failure, not a crashed suite
        message = f"{type(exc).__name__}: {exc}".splitlines()[0]
        return Outcome({**base, "status": "error", "message": message,
                        "wall_s": time.perf_counter() - tic})  # fmt: skip
    row = dict(base)
    for key, value in summary.items():
        if key in ("case", "solver", "weights", "alpha", "beta", "eps", "slack", "scenario"):
            continue
        if key == "margin_per_input":
            for name, margin in zip(("Fu", "Fv", "Fr", "vs"), value, strict=False):
                row[f"margin_{name}"] = margin
        elif isinstance(value, (dict, list)):
            row[key] = json.dumps(value, sort_keys=True)
        else:
            row[key] = np.nan if value is None else value
    row["wall_s"] = time.perf_counter() - tic
    trace = steps.copy()
    n = len(log.predicted_J1)
    pad = len(trace) - n
    trace["predicted_J1"] = np.concatenate([log.predicted_J1, np.full(pad, np.nan)])[: len(trace)]
    trace["predicted_J2"] = np.concatenate([log.predicted_J2, np.full(pad, np.nan)])[: len(trace)]
    trace["shifted_value"] = np.concatenate([log.shifted_value, np.full(pad, np.nan)])[: len(trace)]
    trace["fallback"] = np.concatenate([log.fallback, np.zeros(pad, bool)])[: len(trace)]
    return Outcome(row, trace)


def environment_record() -> dict[str, Any]:
    return {"versions": package_versions(), "machine": machine(), "commit": git_commit(),
            "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}  # fmt: skip


class Terminated(BaseException):
    """SIGTERM, turned into an exception so that the suite can stop cleanly. A
    BaseException, like KeyboardInterrupt, so that no run's error handling records it."""


_STOP = threading.Event()
"""Set by SIGTERM. The exception alone is not enough: raised while IPOPT runs, CasADi
catches it (it becomes a failed solve), so the flag is also checked between runs, and the
outcome of a run that was interrupted is not stored."""


def _on_signal(signum: int, frame: FrameType | None) -> None:
    _STOP.set()
    if signum == signal.SIGINT:
        raise KeyboardInterrupt()
    raise Terminated()


def interleaved(cases: list[CaseConfig]) -> list[CaseConfig]:
    """``cases`` round robin over the solver variants (the first case of each variant, then
    the second, ...): the workers start on different solvers, so each compiles a different
    library at first use instead of one waiting for the other's. The stored table is
    sorted whatever the order."""
    groups: dict[str, list[CaseConfig]] = {}
    for case in cases:
        groups.setdefault(case.solver_label(), []).append(case)
    rounds = itertools.zip_longest(*groups.values())
    return [case for batch in rounds for case in batch if case is not None]


def _local_results(cases: list[CaseConfig], workers: int) -> Iterator[Outcome]:
    if workers <= 1:
        for case in cases:
            yield execute_case(case)
        return
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(execute_case, case): case for case in cases}
        try:
            for future in cf.as_completed(futures):
                try:
                    yield future.result()
                except cf.process.BrokenProcessPool:
                    raise
                except Exception as exc:  # pickling or transport trouble for one run
                    case = futures[future]
                    yield Outcome({**_row_base(case, run_hash(case)), "status": "error",
                                   "message": f"{type(exc).__name__}: {exc}"})  # fmt: skip
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _dask_results(cases: list[CaseConfig], address: str) -> Iterator[Outcome]:
    import distributed

    dask: Any = distributed  # untyped
    with dask.Client(address, timeout="30s") as client:
        futures = client.map(execute_case, cases, pure=False)
        try:
            for future in dask.as_completed(futures):
                yield future.result()
        except BaseException:
            client.cancel(futures)
            raise


def run_suite(
    cases: list[CaseConfig],
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    rerun: bool = False,
    progress: Callable[[int], Any] | None = None,
) -> pd.DataFrame:
    """Run the ``cases`` not yet stored in ``out`` (all with ``rerun``); returns the table."""
    out.mkdir(parents=True, exist_ok=True)
    for stale in [*out.glob(".*.tmp"), *out.glob("runs/.*.tmp")]:
        stale.unlink(missing_ok=True)  # left by a process killed mid-write; never read
    save_environment(out, environment_record())
    table = load_results(out)
    records: list[dict[str, Any]] = [{str(k): v for k, v in r.items()}
                                     for r in table.to_dict("records")]  # fmt: skip
    rows: dict[str, dict[str, Any]] = {str(r["key"]): r for r in records}
    for key in _renamed(rows, cases):
        del rows[key]
    todo = []
    for case in cases:
        done = rows.get(case.label())
        if not rerun and done is not None and done.get("hash") == run_hash(case) \
                and done.get("status") != "error":  # fmt: skip
            continue
        todo.append(case)
    skipped = len(cases) - len(todo)
    if progress is not None and skipped:
        progress(skipped)
    todo = interleaved(todo)
    results = (_dask_results(todo, scheduler) if scheduler
               else _local_results(todo, workers or os.cpu_count() or 1))  # fmt: skip
    _STOP.clear()
    previous = ({s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
                if _main_thread() else {})  # fmt: skip
    try:
        for outcome in results:
            if _STOP.is_set():
                raise Terminated()
            if outcome.trace is not None:
                save_trace(out, outcome.row["hash"], outcome.trace)
            rows[outcome.row["key"]] = outcome.row
            save_results(out, list(rows.values()))
            if progress is not None:
                progress(1)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return save_results(out, list(rows.values()))


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def progress_bar(total: int) -> tuple[Callable[[int], Any], Callable[[], None]]:
    """(update, close) of a tqdm bar on stderr, silent when stderr is not a terminal."""
    from tqdm import tqdm

    bar = tqdm(total=total, unit="run", disable=not sys.stderr.isatty(), file=sys.stderr)
    return bar.update, bar.close
