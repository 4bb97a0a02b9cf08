"""Run a suite: plan the cases of a config, skip those already stored, run the rest on a
local process pool or a Dask cluster, and store every outcome as soon as it arrives.

A stored run is reused only when its key and its hash match; the hash
(:func:`benchmarks.harness.run_task.run_identity`) covers every input that decides the
numbers. The client stamps every task with its code; a worker whose code or package
versions differ refuses it, and a Dask cluster is checked (scheduler importing the suite,
workers on the client's code) before the first run (:mod:`benchmarks.harness.dask_cluster`).

Each run is isolated: an exception inside a run becomes a row with status ``error`` and
its message; locally, every run executes in a supervised worker process
(:mod:`benchmarks.harness.isolation`, also with one worker), so a run whose process dies
(``crashed``), runs past its wall-time limit (``timeout``) or past its memory limit
(``out-of-memory``) becomes a row of its own, with the last step it reached; the other
runs go on. Such a row is a result: a later call reuses it unless asked to rerun failed
runs. Each run's trace is written as it arrives and the table rewritten atomically at most
every :data:`~benchmarks.harness.table_writer.TABLE_EVERY_S` s in the background and when
the suite ends, so an interrupted suite (SIGINT, SIGTERM) leaves every completed run on
disk, and the same command later completes the rest.
"""

from __future__ import annotations

import itertools
import signal
import sys
import threading
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.harness.cases import CaseConfig
from benchmarks.harness.dask_cluster import dask_results
from benchmarks.harness.environment import (
    code_stamp,
    usable_cores,
)
from benchmarks.harness.isolation import (
    JobLimits,
    Stopped,
    WorkerStartError,
    supervise,
)
from benchmarks.harness.outcome import STOPPED, stopped_outcome
from benchmarks.harness.run_task import (
    Outcome,
    SolverKey,
    Task,
    environment_record,
    execute_case,
    row_base,
    run_hash,
)
from benchmarks.harness.store import (
    load_results,
    save_environment,
    save_results,
    save_scenario,
    save_trace,
)
from benchmarks.harness.table_writer import TableWriter
from formulations.errors import ConfigError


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


SETUP_ALLOWANCE_S = 900.0
"""The default wall-time limit's allowance for a run's set-up (building and compiling
its solver, the first use of a compiled library), s."""

REALTIME_FACTOR = 30.0
"""The default wall-time limit's allowance per simulated second of the run."""

DEFAULT_MEMORY_LIMIT_MB = 4096.0
"""The default limit on a worker's resident memory, MB."""


def run_steps(case: CaseConfig) -> int:
    """The sampling periods the case simulates (its ``steps`` or its scenario's T / dt)."""
    scenario = case.resolved_scenario
    return case.steps or round(float(scenario["duration_s"]) / float(scenario["dt"]))


def default_run_timeout_s(case: CaseConfig) -> float:
    """The default wall-time limit of a run, s: :data:`SETUP_ALLOWANCE_S` plus
    :data:`REALTIME_FACTOR` times its simulated duration (steps x dt)."""
    duration_s = run_steps(case) * float(case.resolved_scenario["dt"])
    return SETUP_ALLOWANCE_S + REALTIME_FACTOR * duration_s


@dataclass(frozen=True)
class RunLimits:
    """A suite's per-run limits: wall time, s, and the worker's resident memory, MB; None
    takes the default (:func:`default_run_timeout_s`, :data:`DEFAULT_MEMORY_LIMIT_MB`)."""

    run_timeout_s: float | None = None
    memory_limit_mb: float | None = None

    def timeout_s(self, task: Task) -> float:
        given = self.run_timeout_s
        return default_run_timeout_s(task.case) if given is None else given

    @property
    def memory_mb(self) -> float:
        given = self.memory_limit_mb
        return DEFAULT_MEMORY_LIMIT_MB if given is None else given


def _stopped_row(task: Task, stop: Stopped) -> dict[str, Any]:
    """The row of a run whose process died or was stopped: what happened, and where."""
    total = run_steps(task.case)
    where = (f"at step {stop.step} of {total}" if stop.step
             else f"during set-up (before step 1 of {total})")  # fmt: skip
    if stop.status == "crashed":
        text = f"the run's process {stop.how()} {where}, {stop.elapsed_s:.1f} s into the run"
    elif stop.status == "timeout":
        text = (f"stopped {where}: past the run's wall-time limit of {stop.limit:g} s "
                "(run_timeout_s, --run-timeout)")  # fmt: skip
    else:
        held = f"held {stop.rss_mb:.0f} MB, " if stop.rss_mb is not None else ""
        text = (f"stopped {where}: the run's process {held}past the run's memory limit of "
                f"{stop.limit:g} MB (memory_limit_mb, --memory-limit)")  # fmt: skip
    return {**row_base(task), **stopped_outcome(stop.status, text), "wall_s": stop.elapsed_s,
            "last_step": stop.step, "exit_signal": stop.exit_signal,
            "exit_code": stop.exit_code}  # fmt: skip


def _local_results(tasks: list[Task], workers: int, limits: RunLimits | None = None,
                   setup: Callable[[], object] | None = None
                   ) -> Generator[Outcome, None, None]:  # fmt: skip
    """Every task's outcome from ``workers`` supervised worker processes (one at least;
    each calls ``setup()`` first): a run that crashes or passes a limit is a stopped row,
    the other runs go on."""
    limits = limits or RunLimits()
    guard = JobLimits(limits.timeout_s, limits.memory_mb)
    try:
        for task, result in supervise(tasks, execute_case, max(1, workers), guard, setup):
            yield Outcome(_stopped_row(task, result)) if isinstance(result, Stopped) else result
    except WorkerStartError as exc:
        raise ConfigError(f"suite: {exc}; their error is above on stderr") from None


@dataclass
class Plan:
    """What a suite call will do: the runs to compute and how many stored ones it reuses."""

    todo: list[Task]
    reused: int
    scenario_files: dict[str, str]


def plan_suite(cases: list[CaseConfig], out: Path, rows: dict[str, dict[str, Any]],
               rerun: bool, rerun_failed: bool = False) -> Plan:  # fmt: skip
    """Hash every case; a case whose key is stored with the same hash and no error is
    reused (unless ``rerun``; a crashed, timed-out or out-of-memory run unless
    ``rerun_failed`` too); every resolved scenario is written to ``out``/scenarios. The
    runs to compute come :func:`interleaved`."""
    stamp = code_stamp()
    solvers: dict[SolverKey, dict[str, Any]] = {}
    todo, files = [], {}
    for case in interleaved(cases):
        h = run_hash(case, solvers)
        files[case.label()] = save_scenario(out, case.resolved_scenario)
        done = rows.get(case.label())
        status = done.get("status") if done is not None else None
        if not rerun and done is not None and done.get("hash") == h and status != "error" \
                and not (rerun_failed and status in STOPPED):  # fmt: skip
            continue
        todo.append(Task(case, h, stamp))
    return Plan(todo, len(cases) - len(todo), files)


def _open_store(out: Path) -> dict[str, dict[str, Any]]:
    """The store ``out`` made ready for a suite: created, the temporary files of a killed
    process removed, this machine's environment recorded; its rows by key."""
    out.mkdir(parents=True, exist_ok=True)
    for stale in [*out.glob(".*.tmp"), *out.glob("runs/.*.tmp"), *out.glob("scenarios/.*.tmp")]:
        stale.unlink(missing_ok=True)  # left by a process killed mid-write; never read
    save_environment(out, environment_record())
    table = load_results(out)
    records: list[dict[str, Any]] = [{str(k): v for k, v in r.items()}
                                     for r in table.to_dict("records")]  # fmt: skip
    return {str(r["key"]): r for r in records}


def store_outcome(out: Path, rows: dict[str, dict[str, Any]], outcome: Outcome,
                  scenario_file: str, side_by_side: float,
                  table: TableWriter | None = None) -> None:  # fmt: skip
    """Store one run in ``out``: its trace (if it has one), then its row, stamped with its
    scenario's file and the number of runs that ran side by side with it (NaN: unknown),
    into ``rows`` (by key), the table rewritten now (by ``table`` in the background, when
    given)."""
    if outcome.trace is not None:
        save_trace(out, outcome.row["hash"], outcome.trace)
    outcome.row["scenario_file"] = scenario_file
    outcome.row["runs_side_by_side"] = side_by_side
    rows[outcome.row["key"]] = outcome.row
    if table is not None:
        table.submit(list(rows.values()))
    else:
        save_results(out, list(rows.values()))


def run_suite(
    cases: list[CaseConfig],
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    rerun: bool = False,
    progress: Callable[[int], Any] | None = None,
    on_plan: Callable[[Plan], Any] | None = None,
    rerun_failed: bool = False,
    limits: RunLimits | None = None,
    worker_setup: Callable[[], object] | None = None,
) -> pd.DataFrame:
    """Run the ``cases`` not yet stored in ``out`` (all with ``rerun``; with
    ``rerun_failed``, the crashed, timed-out and out-of-memory ones too); returns the table.

    ``on_plan`` hears the plan (runs reused and to compute) before the first run;
    ``progress`` hears every finished or reused run; ``limits`` are the local runs'
    wall-time and memory limits; ``worker_setup`` (importable by name) runs in each local
    worker before its first run."""
    labels = [case.label() for case in cases]
    if len(set(labels)) != len(labels):
        raise ConfigError("suite: two cases have the same key (their rows would collide)")
    rows = _open_store(out)
    plan = plan_suite(cases, out, rows, rerun, rerun_failed)
    if on_plan is not None:
        on_plan(plan)
    if progress is not None and plan.reused:
        progress(plan.reused)
    local = workers or usable_cores()
    results = (dask_results(plan.todo, scheduler) if scheduler
               else _local_results(plan.todo, local, limits, worker_setup))  # fmt: skip
    side_by_side = np.nan if scheduler else max(1, min(local, len(plan.todo)))
    _STOP.clear()
    previous = ({s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
                if _main_thread() else {})  # fmt: skip
    table = TableWriter(out)
    try:
        for outcome in results:
            if _STOP.is_set():
                raise Terminated()
            scenario_file = plan.scenario_files[outcome.row["key"]]
            store_outcome(out, rows, outcome, scenario_file, side_by_side, table)
            if progress is not None:
                progress(1)
    finally:
        results.close()  # stops the workers now, not when the generator is collected
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        written = table.close(list(rows.values()))  # every stored run, interrupted or not
    return written


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


PROGRESS_EVERY_S = 30.0
"""Where stderr is not a terminal (a log file), a line of progress at most this often, s."""


def progress_bar(total: int) -> tuple[Callable[[int], Any], Callable[[], None]]:
    """(update, close) of a tqdm bar on stderr; where stderr is not a terminal, a plain line
    ``suite: 120 of 218 runs done (55 s)`` at most every :data:`PROGRESS_EVERY_S`."""
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, unit="run", file=sys.stderr)
        return bar.update, bar.close
    start = time.perf_counter()
    state: dict[str, float] = {"done": 0.0, "said": start}

    def update(n: int) -> None:
        state["done"] += n
        now = time.perf_counter()
        if now - state["said"] >= PROGRESS_EVERY_S and state["done"] < total:
            state["said"] = now
            print(f"suite: {state['done']:.0f} of {total} runs done ({now - start:.0f} s)",
                  file=sys.stderr, flush=True)  # fmt: skip

    return update, lambda: None
