"""Run a suite: plan the cases of a config, skip those already stored, run the rest on a
local process pool or a Dask cluster, and store every outcome as soon as it arrives.

A stored run is reused only when its key and its hash match; the hash
(:func:`run_identity`) covers every input that decides the numbers. The client stamps
every task with its code; a worker whose code or package versions differ refuses it, and a
Dask cluster is checked (scheduler importing the suite, workers on the client's code)
before the first run.

Each run is isolated: an exception inside a run becomes a row with status ``error`` and
its message; locally, every run executes in a supervised worker process
(:mod:`benchmarks.harness.isolation`, also with one worker), so a run whose process dies
(``crashed``), runs past its wall-time limit (``timeout``) or past its memory limit
(``out-of-memory``) becomes a row of its own, with the last step it reached; the other
runs go on. Such a row is a result: a later call reuses it unless asked to rerun failed
runs. The table is rewritten atomically after every run, so an interrupted suite (SIGINT,
SIGTERM) leaves every completed run on disk, and the same command later completes the rest.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Generator
from concurrent.futures import CancelledError
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.harness.environment import (
    code_stamp,
    git_commit,
    machine,
    package_versions,
    usable_cores,
)
from benchmarks.harness.isolation import (
    JobLimits,
    StepCounter,
    Stopped,
    WorkerStartError,
    supervise,
)
from benchmarks.harness.outcome import STOPPED, error_outcome, stopped_outcome
from benchmarks.harness.scores import INPUT_NAMES
from benchmarks.harness.store import (
    load_results,
    save_environment,
    save_results,
    save_scenario,
    save_trace,
)
from benchmarks.policies.kinds import POLICY_PARAMETERS
from formulations.errors import ConfigError
from solvers.provenance import solver_identity
from solvers.reference import respell

SolverKey = tuple[str, str]


def run_identity(case: CaseConfig, solvers: dict[SolverKey, dict[str, Any]] | None = None
                 ) -> dict[str, Any]:  # fmt: skip
    """Everything that decides a run's numbers, as plain data: the case (policy options
    that apply, seed, steps, Monte-Carlo draw), the resolved scenario (every value, not
    the file's path), the solver's identity (spec, options, resolved settings, plugin
    code stamp), the code (commit and changes), package versions and the machine.
    ``solvers`` caches solver identities between cases."""
    case_part = {k: v for k, v in case.identity().items() if k != "scenario"}
    key = (case.solver, json.dumps(case.solver_options, sort_keys=True, default=str))
    cached = solvers.get(key) if solvers is not None else None
    solver = cached or solver_identity(case.solver, case.solver_options)
    if solvers is not None:
        solvers[key] = solver
    return {"case": case_part, "scenario": case.resolved_scenario, "solver": solver,
            **code_stamp(), "machine": machine()}  # fmt: skip


def run_hash(case: CaseConfig, solvers: dict[SolverKey, dict[str, Any]] | None = None) -> str:
    """Hash of :func:`run_identity` (16 hex digits)."""
    blob = json.dumps(run_identity(case, solvers), sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


class WorkerMismatch(ConfigError):
    """A worker's code or package versions differ from the client's: its numbers would be
    stored under the client's stamp, so the run is refused."""


def stamp_difference(mine: dict[str, Any], theirs: dict[str, Any]) -> str:
    """What differs between two :func:`code_stamp` records ("" if nothing)."""
    if mine["commit"] != theirs["commit"]:
        return f"code {theirs['commit']} (the client's: {mine['commit']})"
    ours, other = mine["versions"], theirs["versions"]
    changed = [f"{k} {other.get(k, '-')} (the client's: {ours.get(k, '-')})"
               for k in sorted(set(ours) | set(other)) if ours.get(k) != other.get(k)]  # fmt: skip
    return ", ".join(changed)


@dataclass(frozen=True)
class Task:
    """One run as a worker receives it: the case, the hash the client stamped it with and
    the client's :func:`code_stamp`, which the worker checks against its own."""

    case: CaseConfig
    hash: str
    stamp: dict[str, Any]


@dataclass
class Outcome:
    """What a worker sends back: the summary row and the per-step trace (None on error)."""

    row: dict[str, Any]
    trace: pd.DataFrame | None = field(default=None)


def _row_base(task: Task) -> dict[str, Any]:
    case = task.case
    params = {p: np.nan if v is None else v for p, v in case.policy.columns().items()}
    return {
        "key": case.label(), "hash": task.hash, "solver": case.solver,
        "solver_label": case.solver_label(),
        "solver_options": json.dumps(case.solver_options, sort_keys=True),
        "policy": case.policy.kind, **params, "scenario": case.scenario_name,
        "vehicle": case.vehicle,
        "scenario_source": case.scenario, "seed": case.seed, "commit": task.stamp["commit"],
        "initial_offset_m": case.initial_offset_m, "initial_heading": case.initial_heading,
        "cpu": machine()["cpu"], "cores": machine()["cores"],
    }  # fmt: skip


_IDENTITY_KEYS = {"case", "solver", "policy", "scenario", "scenario_source", "vehicle",
                  "scenario_resolved", *POLICY_PARAMETERS}  # fmt: skip
"""Summary fields the row already holds (from the case) or the store keeps elsewhere."""


def _summary_row(base: dict[str, Any], summary: dict[str, Any]) -> dict[str, Any]:
    row = dict(base)
    for key, value in summary.items():
        if key in _IDENTITY_KEYS:
            continue
        if key == "margin_per_input":
            for name in INPUT_NAMES:
                row[f"margin_{name}"] = value.get(name, np.nan)
        elif isinstance(value, (dict, list)):
            row[key] = json.dumps(value, sort_keys=True)
        else:
            row[key] = np.nan if value is None else value
    return row


def _trace(steps: pd.DataFrame, log: Any) -> pd.DataFrame:
    """The steps table with the predicted objectives, eq. (22)'s bound and the fallback
    flag (NaN / False on the last row, which has no decision)."""
    trace = steps.copy()
    pad = len(trace) - len(log.predicted_J1)
    for name in ("predicted_J1", "predicted_J2", "shifted_value"):
        values = getattr(log, name)
        trace[name] = np.concatenate([values, np.full(pad, np.nan)])[: len(trace)]
    trace["fallback"] = np.concatenate([log.fallback, np.zeros(pad, bool)])[: len(trace)]
    miss = np.concatenate([log.deadline_miss, np.zeros(pad, bool)])[: len(trace)]
    trace["deadline_miss"] = miss
    for i, axis in enumerate("xy"):
        estimate = np.concatenate([log.current_estimate[:, i], np.full(pad, np.nan)])
        trace[f"current_est_{axis}"] = estimate[: len(trace)]
    return trace


def check_worker(stamp: dict[str, Any]) -> None:
    """Raise :class:`WorkerMismatch` unless this process runs the code (and package
    versions) of the client's ``stamp``."""
    difference = stamp_difference(stamp, code_stamp())
    if difference:
        raise WorkerMismatch(
            f"worker {os.uname().nodename} pid {os.getpid()} runs {difference}: its numbers "
            "would be stored under the client's stamp; start the workers from the client's "
            "checkout (same commit, same changes) and environment"
        )


def execute_case(task: Task, on_step: StepCounter | None = None) -> Outcome:
    """Run one case in this process. Refuses (raises :class:`WorkerMismatch`) if this
    process's code is not the client's; otherwise never raises: an exception inside the
    run becomes an error row. ``on_step`` hears each sampling instant's number."""
    check_worker(task.stamp)
    base = _row_base(task)
    tic = time.perf_counter()
    try:
        summary, steps, log = run_case(task.case, on_step=on_step)
    except Exception as exc:  # a crashing run is a recorded failure, not a crashed suite
        return Outcome({**base, **error_outcome(exc), "wall_s": time.perf_counter() - tic})
    row = _summary_row(base, summary)
    row["wall_s"] = time.perf_counter() - tic
    return Outcome(row, _trace(steps, log))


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
    return {**_row_base(task), **stopped_outcome(stop.status, text), "wall_s": stop.elapsed_s,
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


SETUP_HINT = ("start the scheduler and the workers from the repository root with "
              "PYTHONPATH=$PWD (README: Run a study)")  # fmt: skip


class ClusterError(ConfigError):
    """The Dask cluster cannot run the suite (unreachable, no workers, wrong code)."""


def _first_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".splitlines()[0]


def check_cluster(client: Any, address: str, stamp: dict[str, Any], wait_s: float = 30.0) -> int:
    """Before any run: the scheduler can import the suite's modules, at least one worker is
    connected and every worker runs the client's code (``stamp``). Returns the number of
    workers; raises :class:`ClusterError` or :class:`WorkerMismatch`."""
    try:
        client.wait_for_workers(1, timeout=wait_s)
    except Exception:  # distributed raises its own TimeoutError
        raise ClusterError(f"scheduler: no worker connected to {address} within "
                           f"{wait_s:g} s; {SETUP_HINT}") from None  # fmt: skip
    try:
        client.run_on_scheduler(code_stamp)
        stamps: dict[str, dict[str, Any]] = client.run(code_stamp)
    except Exception as exc:  # the scheduler or a worker could not load the function
        raise ClusterError(f"scheduler: the cluster at {address} cannot load the suite's "
                           f"code ({_first_line(exc)}); {SETUP_HINT}") from None  # fmt: skip
    for worker, theirs in sorted(stamps.items()):
        difference = stamp_difference(stamp, theirs)
        if difference:
            raise WorkerMismatch(
                f"scheduler: worker {worker} runs {difference}: its numbers would be stored "
                "under this client's stamp; start the workers from this checkout (same "
                "commit, same changes) and environment"
            )
    return len(stamps)


def connect(address: str) -> Any:
    """A Dask client of the scheduler at ``address``, the cluster checked
    (:func:`check_cluster`); raises :class:`ClusterError` if it cannot run the suite."""
    import distributed

    from benchmarks.harness.tls import client_has_certificate, handshake_refusal

    dask: Any = distributed  # untyped
    if address.startswith("tls://") and not client_has_certificate():
        raise ClusterError(f"scheduler: {address} takes only clients with a certificate of its "
                           "CA: give --tls-dir DIR, the folder `python -m benchmarks tls-certs` "
                           "wrote (README: Run a study)")  # fmt: skip
    try:
        client = dask.Client(address, timeout="30s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(handshake_refusal(address, exc) or f"scheduler: cannot connect to "
                           f"{address} ({_first_line(exc)})") from None  # fmt: skip
    try:
        check_cluster(client, address, code_stamp())
    except BaseException:
        client.close()
        raise
    return client


def _dask_results(tasks: list[Task], address: str) -> Generator[Outcome, None, None]:
    """Every task's outcome from the Dask cluster at ``address``: a worker lost in a run
    has Dask compute the run again elsewhere; a run that kills every worker it is given
    (Dask's KilledWorker) is a crashed row; a lost scheduler is a :class:`ClusterError`."""
    import distributed

    dask: Any = distributed  # untyped
    client = connect(address)
    futures: list[Any] = []
    lost = False
    try:
        futures = client.map(execute_case, tasks, pure=False)
        of = dict(zip(futures, tasks, strict=True))
        for future in dask.as_completed(futures):
            try:
                yield future.result()
            except CancelledError as exc:  # the scheduler is gone: so is every future
                lost = True
                raise ClusterError(
                    f"scheduler: lost the connection to {address} ({_first_line(exc)}); "
                    "the runs completed so far are stored: start the scheduler and the "
                    "workers again and run the same command to complete the rest"
                ) from None
            except dask.KilledWorker as exc:  # the run killed every worker it was given
                why = f"the Dask workers that ran it died ({_first_line(exc)})"
                yield Outcome({**_row_base(of[future]), **stopped_outcome("crashed", why)})
    except BaseException:
        if not lost:
            client.cancel(futures)
        raise
    finally:
        if lost:  # the client's reconnection, cancelled on close, would log tracebacks
            logging.disable(logging.ERROR)
        try:
            client.close()
        finally:
            if lost:
                logging.disable(logging.NOTSET)


@dataclass
class Plan:
    """What a suite call will do: the runs to compute and how many stored ones it reuses."""

    todo: list[Task]
    reused: int
    scenario_files: dict[str, str]


def _renamed(rows: dict[str, dict[str, Any]], cases: list[CaseConfig]) -> list[str]:
    """Keys of stored rows that hold a planned case under an older spelling of its label
    (``sqp[qp_solver=daqp]/...`` for ``sqp[qp=daqp]/...``): the stored row is superseded."""
    planned = {case.label() for case in cases}
    return [key for key in rows if key not in planned and respell(key) in planned]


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
    out.mkdir(parents=True, exist_ok=True)
    for stale in [*out.glob(".*.tmp"), *out.glob("runs/.*.tmp"), *out.glob("scenarios/.*.tmp")]:
        stale.unlink(missing_ok=True)  # left by a process killed mid-write; never read
    save_environment(out, environment_record())
    table = load_results(out)
    records: list[dict[str, Any]] = [{str(k): v for k, v in r.items()}
                                     for r in table.to_dict("records")]  # fmt: skip
    rows: dict[str, dict[str, Any]] = {str(r["key"]): r for r in records}
    for key in _renamed(rows, cases):
        del rows[key]
    plan = plan_suite(cases, out, rows, rerun, rerun_failed)
    if on_plan is not None:
        on_plan(plan)
    if progress is not None and plan.reused:
        progress(plan.reused)
    local = workers or usable_cores()
    results = (_dask_results(plan.todo, scheduler) if scheduler
               else _local_results(plan.todo, local, limits, worker_setup))  # fmt: skip
    side_by_side = np.nan if scheduler else max(1, min(local, len(plan.todo)))
    _STOP.clear()
    previous = ({s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
                if _main_thread() else {})  # fmt: skip
    try:
        for outcome in results:
            if _STOP.is_set():
                raise Terminated()
            if outcome.trace is not None:
                save_trace(out, outcome.row["hash"], outcome.trace)
            outcome.row["scenario_file"] = plan.scenario_files[outcome.row["key"]]
            outcome.row["runs_side_by_side"] = side_by_side
            rows[outcome.row["key"]] = outcome.row
            save_results(out, list(rows.values()))
            if progress is not None:
                progress(1)
    finally:
        results.close()  # stops the workers now, not when the generator is collected
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return save_results(out, list(rows.values()))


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
