"""One run of a suite as a worker receives it and what it sends back: the run's identity
and hash (every input that decides its numbers), the worker's check of the client's code
stamp, and the run executed in this process into its summary row and per-step trace."""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.harness.environment import (
    code_stamp,
    git_commit,
    machine,
    package_versions,
)
from benchmarks.harness.isolation import (
    StepCounter,
)
from benchmarks.harness.outcome import error_outcome
from benchmarks.harness.scores import INPUT_NAMES
from benchmarks.harness.solver_pool import SolverPool
from benchmarks.policies.kinds import POLICY_PARAMETERS
from formulations.errors import ConfigError
from solvers.provenance import solver_identity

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


def row_base(task: Task) -> dict[str, Any]:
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


def record_case(task: Task, on_step: StepCounter | None = None,
                pool: SolverPool | None = None) -> tuple[Outcome, dict[str, Any]]:  # fmt: skip
    """Run ``task``'s case in this process into its one record: the row and trace the store
    keeps (:class:`Outcome`) and the summary the row is flattened from (``run``'s
    summary.json), its solver from ``pool`` where it holds one (:func:`run_case`). Raises
    what the run raises."""
    base = row_base(task)
    tic = time.perf_counter()
    summary, trace, _ = run_case(task.case, on_step=on_step, pool=pool)
    row = _summary_row(base, summary)
    row["wall_s"] = time.perf_counter() - tic
    return Outcome(row, trace), summary


WORKER_POOL = SolverPool()
"""The solvers this process (a suite's worker) keeps set up between its runs."""


def execute_case(task: Task, on_step: StepCounter | None = None) -> Outcome:
    """Run one case in this process (:func:`record_case`), its solver kept in
    :data:`WORKER_POOL` for the worker's later runs of the same solver and scenario.
    Refuses (raises :class:`WorkerMismatch`) if this process's code is not the client's;
    otherwise never raises: an exception inside the run becomes an error row. ``on_step``
    hears each sampling instant's number."""
    check_worker(task.stamp)
    tic = time.perf_counter()
    try:
        return record_case(task, on_step, WORKER_POOL)[0]
    except Exception as exc:  # a crashing run is a recorded failure, not a crashed suite
        row = {**row_base(task), **error_outcome(exc), "wall_s": time.perf_counter() - tic}
        return Outcome(row)


def environment_record() -> dict[str, Any]:
    return {"versions": package_versions(), "machine": machine(), "commit": git_commit(),
            "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}  # fmt: skip
