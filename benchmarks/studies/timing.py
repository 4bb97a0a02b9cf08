"""The timing protocol: the report's step times, taken in one controlled procedure.

The closed-loop studies store their runs first (their scores and outcomes do not depend
on time). Then one process, pinned to one CPU, with every solver set up beforehand (every
library compiled, nothing else of ``make bench`` running), runs each stored case's closed
loop again through the harness's own :func:`~benchmarks.harness.closed_loop.run_closed_loop`
for every solver, warm-started as in the study: the same states, warm starts and
decisions, which is checked (the applied inputs against the stored trace), not assumed.

The grain is a whole closed loop: a *pass* runs every case once for every solver, the
solvers interleaved case by case and their order rotated from pass to pass, so that every
solver meets the same moments of the machine's load. Warm-up passes (each solver's first
case once) are discarded: a solver's first run in a process is slower. :data:`MIN_PASSES`
passes always run; another, up to :data:`PASSES`, while some solver's pass medians
disagree by more than :data:`AGREEMENT` (:func:`disagreeing`): where two passes agree a
third adds nothing, and where one was slowed the median of three outvotes it. Every timed run
gives its median warm step, p99, worst step and first (cold-start) solve, each in CPU
time (the process's, over the harness's timed region: what the solve computed, not the
time it waited while other work had the CPU) and in wall time, and the median of the
solver's own core time where it reports one. CPU time is the protocol's figure: on a
shared machine a preemption lands in a long solve more often than in a short one, so
wall-time ratios grow with the load, while CPU time stays what the solve costs a CPU of
its own.

:func:`summarise` turns the passes into one figure per solver: the median over passes of
the pass's median over cases, the interval over the passes, and the ratio to a yardstick
as the median of the per-pass ratios (a load that slows one pass cancels in its ratio).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.harness.cases import CaseConfig, case_scenario
from benchmarks.harness.closed_loop import CPU_TIME, run_closed_loop
from benchmarks.harness.store import RESULTS_CSV, load_results, load_trace
from benchmarks.policies.kinds import PLAIN_POLICIES, Policy
from benchmarks.studies.contract import Command, Study, positive_int
from benchmarks.studies.timing_process import cpu_mhz, frozen_heap, pinned
from formulations.errors import ConfigError
from formulations.experiment import Experiment
from formulations.problem import Problem, build_problem
from solvers.base import CORE_TIME, Solver
from solvers.registry import make_solver

TIMING_CSV = "timing.csv"
"""The timing protocol's rows."""
TIMING_CONDITIONS_JSON = "timing_conditions.json"
"""The protocol's conditions: the CPU, the passes, the load, the clock and its cost."""

PASSES = 3
"""Most timed passes; each figure's interval is over the passes run."""
MIN_PASSES = 2
"""Timed passes always run; more (up to :data:`PASSES`) only while the passes disagree."""
AGREEMENT = 0.05
"""Passes agree when every solver's pass medians (CPU, median over its cases) range over at
most this share of their median; where they do not, another pass follows, and the median of
three then discards an outlying pass."""
WARMUP_PASSES = 1
STEPS = 60
"""Steps of each timed closed loop (6 s of the 20 s run: the approach and path
following): the first steps of the stored run, replayed exactly."""
REPLAY_TOLERANCE = 1e-9
"""Largest difference of an applied input to the stored run's, relative to the input's
range, for the timed run to count as the same run."""
INPUT_COLUMNS = ("Fu", "Fv", "Fr", "vs")


@dataclass
class TimedCase:
    """One closed loop to time: its solver label and run key, the problem and the solver
    set up for it (shared by the cases of one label and problem), the run's own experiment
    (its plant, its initial state), a fresh weight policy
    per run, the noise seed, the steps, and the inputs it must apply (steps, 4): a stored
    run's, or None to take the first run's (every later run is checked against them)."""

    label: str
    key: str
    problem: Problem
    experiment: Experiment
    solver: Solver
    policy: Callable[[], Policy]
    seed: int
    steps: int
    recorded: np.ndarray | None = None
    hash: str = ""

    @property
    def run(self) -> str:
        """The case without its solver (``logistic(beta=1)/paper``)."""
        return self.key[len(self.label) + 1 :]


def timed_cases(config: Any) -> list[CaseConfig]:
    """The cases of suite config ``config`` that the protocol times: the plain weightings'
    runs (one solve a step, the runs every solver makes) without a deadline."""
    return [c for c in config.cases if c.policy.kind in PLAIN_POLICIES and c.deadline_ms is None]


def _recorded_inputs(root: Path, rows: dict[str, dict[str, Any]], case: CaseConfig,
                     steps: int, identities: dict[tuple[str, str], dict[str, Any]] | None = None
                     ) -> tuple[np.ndarray, str]:  # fmt: skip
    """The stored run's applied inputs (its first ``steps``) and its hash, checked against
    the case's (``identities``: the solver identities already taken, by solver and
    options)."""
    from benchmarks.harness.run_task import run_hash

    row = rows.get(case.label())
    if row is None or row.get("status") == "error":
        raise ConfigError(f"timing: no stored run of {case.label()} in {root}; run the study "
                          "first (python -m benchmarks suite --config ... --out DIR)")  # fmt: skip
    if row.get("hash") != run_hash(case, identities):
        raise ConfigError(f"timing: the stored run of {case.label()} in {root} was made by "
                          "other code or inputs; run the study again first")  # fmt: skip
    trace = load_trace(root, str(row["hash"]), list(INPUT_COLUMNS))
    if trace is None:
        raise ConfigError(f"timing: the stored run of {case.label()} has no trace in {root}")
    inputs = trace.loc[:, list(INPUT_COLUMNS)].to_numpy(float)
    inputs = inputs[:, ~np.all(np.isnan(inputs), axis=0)]  # the slots the vehicle fills
    return inputs[: min(steps, len(inputs) - 1)], str(row["hash"])


def set_up(cases: list[CaseConfig], root: Path, steps: int,
           progress: Callable[[str], Any] | None = None) -> list[TimedCase]:  # fmt: skip
    """Every case with its stored inputs and its solver, set up (untimed, compiled) once
    per solver label and scenario."""
    table = load_results(root)
    rows = {str(r["key"]): {str(k): v for k, v in r.items()} for r in table.to_dict("records")}
    solvers: dict[tuple[str, str], tuple[Problem, Solver]] = {}
    identities: dict[tuple[str, str], dict[str, Any]] = {}
    out = []
    for case in cases:
        recorded, run_hash = _recorded_inputs(root, rows, case, steps, identities)
        key = (case.solver_label(), json.dumps(case.resolved_scenario, sort_keys=True, default=str))
        if key not in solvers:
            if progress is not None:
                progress(f"timing: setting up {case.solver_label()} ({case.scenario_name})")
            problem = build_problem(case_scenario(case).spec)
            solvers[key] = (problem, make_solver(case.solver, problem, **case.solver_options))
        problem, solver = solvers[key]
        experiment = case_scenario(case).experiment
        timed = TimedCase(case.solver_label(), case.label(), problem, experiment, solver,
                          case.policy.build, case.seed, len(recorded), recorded,
                          run_hash)  # fmt: skip
        out.append(timed)
    return out


def _figures(ms: np.ndarray, prefix: str) -> dict[str, float]:
    """Median, p95 and p99 of the warm steps, the worst step and the first (cold) solve,
    ms."""
    warm = ms[1:] if ms.size > 1 else ms
    return {f"{prefix}median_ms": float(np.median(warm)),
            f"{prefix}p95_ms": float(np.quantile(warm, 0.95)),
            f"{prefix}p99_ms": float(np.quantile(warm, 0.99)),
            f"{prefix}max_ms": float(ms.max()), f"{prefix}first_ms": float(ms[0])}  # fmt: skip


def clock_cost_s(samples: int = 2000) -> float:
    """The CPU time an empty timed region reads (s, median of ``samples``): the cost of
    the clock reads themselves, taken off every step's CPU time."""
    reads = np.empty(samples)
    for i in range(samples):
        cpu = time.process_time()
        tic = time.perf_counter()
        time.perf_counter() - tic
        reads[i] = time.process_time() - cpu
    return float(np.median(reads))


def time_run(tc: TimedCase, clock_cost: float = 0.0) -> dict[str, Any]:
    """One closed loop of ``tc`` (its stored length): the run's step-time figures in ms,
    CPU time (``median_ms``, ..., less ``clock_cost`` s a step) and wall time
    (``wall_median_ms``, ...), the solver's own core time where it reports one, and how
    far its applied inputs are from the stored ones."""
    log = run_closed_loop(tc.problem, tc.experiment, tc.solver, tc.policy(), steps=tc.steps,
                          seed=tc.seed)  # fmt: skip
    wall = np.asarray(log.solve_time_s, dtype=float) * 1e3
    cpu = np.array([step.get(CPU_TIME, math.nan) for step in log.info], dtype=float)
    cpu = np.maximum(cpu - clock_cost, 0.0) * 1e3
    core = np.array([step.get(CORE_TIME, math.nan) for step in log.info[1:]], dtype=float)
    span = np.maximum(tc.problem.ub - tc.problem.lb, 1e-12)
    applied = np.asarray(log.inputs, dtype=float)
    if tc.recorded is None:
        tc.recorded = applied.copy()
    n = min(len(applied), len(tc.recorded))
    diff = (float(np.max(np.abs(applied[:n] - tc.recorded[:n]) / span)) if n == tc.steps
            else math.inf)  # fmt: skip
    return {
        **_figures(cpu, ""), **_figures(wall, "wall_"),
        "core_median_ms": (float(np.nanmedian(core)) * 1e3
                           if core.size and np.isfinite(core).any() else math.nan),
        "iterations_median": float(np.median(log.iterations[1:] if tc.steps > 1
                                             else log.iterations)),
        "failures": log.failures, "steps": tc.steps, "replay_max_diff": diff,
        "replay_equal": bool(diff <= REPLAY_TOLERANCE),
    }  # fmt: skip


def _moment(cpu: int | None) -> dict[str, Any]:
    from benchmarks.gate.timing import calibrate

    return {"time": time.time(), "load_1min": round(os.getloadavg()[0], 2),
            "cpu_mhz": cpu_mhz(cpu), "calibration_s": calibrate(repeats=3)}  # fmt: skip


def _pass_order(cases: list[TimedCase], k: int) -> list[TimedCase]:
    """Case by case; within a case, the solvers rotated by ``k`` places."""
    by_case: dict[str, list[TimedCase]] = {}
    for tc in cases:
        by_case.setdefault(tc.run, []).append(tc)
    order = []
    for group in by_case.values():
        shift = k % len(group)
        order += group[shift:] + group[:shift]
    return order


def disagreeing(rows: pd.DataFrame, agreement: float = AGREEMENT) -> list[str]:
    """The solver labels of ``rows`` whose pass medians (CPU, the median over each pass's
    cases of the per-run medians) range over more than ``agreement`` of their median."""
    per_pass = rows.groupby(["solver_label", "pass"]).median_ms.median()
    out = []
    for label, medians in per_pass.groupby(level="solver_label"):
        middle = float(medians.median())
        if middle > 0 and (float(medians.max()) - float(medians.min())) / middle > agreement:
            out.append(str(label))
    return out


def run_timing(cases: list[TimedCase], passes: int = PASSES, warmup: int = WARMUP_PASSES,
               cpu: int | None = None, progress: Callable[[str], Any] | None = None,
               min_passes: int = MIN_PASSES, agreement: float = AGREEMENT
               ) -> tuple[pd.DataFrame, dict[str, Any]]:  # fmt: skip
    """Time ``cases`` (already set up): ``warmup`` discarded passes of each solver's first
    case, then ``min_passes`` passes of every case and more, up to ``passes``, while
    :func:`disagreeing` names a solver. Returns the rows (label, key, pass and
    :func:`time_run`'s figures) and the conditions (CPU, passes, load, clock, the gate's
    calibration workload before and after, the full collections of the garbage collector
    while it timed)."""
    with pinned(cpu) as chosen, frozen_heap() as collections:
        rows, conditions = _timed_passes(cases, passes, warmup, chosen, progress,
                                         min(min_passes, passes), agreement)  # fmt: skip
        conditions["gc_full_collections"] = collections()
        return rows, conditions


def _timed_passes(cases: list[TimedCase], passes: int, warmup: int, pinned: int | None,
                  progress: Callable[[str], Any] | None, min_passes: int, agreement: float
                  ) -> tuple[pd.DataFrame, dict[str, Any]]:  # fmt: skip
    start = _moment(pinned)
    cost = clock_cost_s()
    firsts: dict[str, TimedCase] = {}
    for tc in cases:
        firsts.setdefault(tc.label, tc)
    for _ in range(warmup):
        for tc in firsts.values():
            time_run(tc, cost)
    rows = []
    moments = []
    for k in range(passes):
        tic = time.perf_counter()
        for tc in _pass_order(cases, k):
            rows.append(
                {
                    "solver_label": tc.label,
                    "key": tc.key,
                    "hash": tc.hash,
                    "run": tc.run,
                    "pass": k,
                    **time_run(tc, cost),
                }
            )
        wall = round(time.perf_counter() - tic, 2)
        load = round(os.getloadavg()[0], 2)
        moments.append({"pass": k, "wall_s": wall, "load_1min": load, "cpu_mhz": cpu_mhz(pinned)})
        if progress is not None:
            progress(f"timing: pass {k + 1} done ({moments[-1]['wall_s']:.0f} s)")
        if k + 1 >= min_passes:
            apart = disagreeing(pd.DataFrame(rows), agreement)
            if not apart:
                break
            if progress is not None and k + 1 < passes:
                progress(f"timing: the passes disagree by more than {agreement:.0%} for "
                         f"{', '.join(apart)}: another pass")  # fmt: skip
    end = _moment(pinned)
    conditions = {"cpu": pinned, "passes": len(moments), "max_passes": passes,
                  "min_passes": min_passes, "agreement": agreement,
                  "disagreeing": disagreeing(pd.DataFrame(rows), agreement) if rows else [],
                  "warmup_passes": warmup,
                  "steps": max((tc.steps for tc in cases), default=0),
                  "cases": len({tc.run for tc in cases}),
                  "solvers": len(firsts), "start": start, "end": end, "per_pass": moments,
                  "replay_tolerance": REPLAY_TOLERANCE, "grain": "closed loop",
                  "clock": "cpu", "clock_cost_us": round(cost * 1e6, 3)}  # fmt: skip
    return pd.DataFrame(rows), conditions


def timing_study(root: Path, config: str = "default", passes: int = PASSES,
                 warmup: int = WARMUP_PASSES, steps: int = STEPS, cpu: int | None = None,
                 progress: Callable[[str], Any] | None = None,
                 min_passes: int = MIN_PASSES) -> pd.DataFrame:  # fmt: skip
    """Time the stored runs of suite ``config`` in ``root``; writes :data:`TIMING_CSV` and
    :data:`TIMING_CONDITIONS_JSON` there and returns the rows."""
    from benchmarks.harness.suite_config import load_suite_config

    chosen = timed_cases(load_suite_config(config))
    if not chosen:
        raise ConfigError(f"timing: config {config!r} has no plain-weighting case to time")
    cases = set_up(chosen, root, steps, progress)
    tic = time.perf_counter()
    rows, conditions = run_timing(cases, passes, warmup, cpu, progress, min_passes)
    conditions["wall_s"] = round(time.perf_counter() - tic, 1)
    conditions["config"] = config
    rows.to_csv(root / TIMING_CSV, index=False)
    (root / TIMING_CONDITIONS_JSON).write_text(json.dumps(conditions, indent=2) + "\n")
    return rows


def _per_pass(rows: pd.DataFrame) -> pd.DataFrame:
    """Per solver label and pass: the median over its cases of the per-run medians (both
    clocks), the worst case's p99 and worst step, the median first solve and core time."""
    if "wall_median_ms" not in rows:  # rows of one clock only
        rows = rows.assign(wall_median_ms=rows.median_ms, wall_max_ms=rows.max_ms)
    return rows.groupby(["solver_label", "pass"]).agg(
        median_ms=("median_ms", "median"), wall_median_ms=("wall_median_ms", "median"),
        p99_ms=("p99_ms", "max"), max_ms=("max_ms", "max"),
        wall_max_ms=("wall_max_ms", "max"), first_ms=("first_ms", "median"),
        core_median_ms=("core_median_ms", "median"), replay_equal=("replay_equal", "all"),
    ).reset_index()  # fmt: skip


def _ratio(g: pd.DataFrame, ref: pd.DataFrame | None, column: str) -> float:
    """The median over passes of ``g``'s ``column`` over ``ref``'s in the same pass."""
    if ref is None:
        return math.nan
    ratios = (g.set_index("pass")[column] / ref.set_index("pass")[column]).dropna()
    return float(ratios.median()) if len(ratios) else math.nan


def summarise(rows: pd.DataFrame, yardstick: str | None) -> pd.DataFrame:
    """One row per solver label: the median over passes of the pass's median (over
    cases) of the per-run median CPU time (``median_ms``) with the passes' range
    (``median_lo_ms``, ``median_hi_ms``) and the same of wall time (``wall_median_ms``),
    the worst case's p99 (each case's the median over its passes, as the per-run tables
    give it), the worst step of all passes (CPU and
    wall), the median first solve, the core median, the ratios to ``yardstick``'s as the
    median of per-pass ratios (``vs_yardstick``, ``wall_vs_yardstick``) and whether
    every timed run was the stored one (``replay_equal``)."""
    per_pass = _per_pass(rows)
    ref = per_pass[per_pass.solver_label == yardstick] if yardstick is not None else None
    worst_p99 = rows.groupby(["solver_label", "key"]).p99_ms.median().groupby(level=0).max()
    out = []
    for label, g in per_pass.groupby("solver_label"):
        out.append({
            "solver_label": str(label), "median_ms": float(g.median_ms.median()),
            "median_lo_ms": float(g.median_ms.min()), "median_hi_ms": float(g.median_ms.max()),
            "wall_median_ms": float(g.wall_median_ms.median()),
            "p99_ms": float(worst_p99[label]), "max_ms": float(g.max_ms.max()),
            "wall_max_ms": float(g.wall_max_ms.max()), "first_ms": float(g.first_ms.median()),
            "core_median_ms": float(g.core_median_ms.median()),
            "vs_yardstick": _ratio(g, ref, "median_ms"),
            "wall_vs_yardstick": _ratio(g, ref, "wall_median_ms"),
            "replay_equal": bool(g.replay_equal.all()), "passes": len(g),
        })  # fmt: skip
    return pd.DataFrame(out)


EXAMPLES = """
examples:
  # after `python -m benchmarks suite --config default --out reports/out`
  python -m benchmarks timing --out reports/out
  # five passes always, on CPU 0
  python -m benchmarks timing --passes 5 --min-passes 5 --cpu 0 --out reports/out
"""


def _add_arguments(timing: argparse.ArgumentParser) -> None:
    timing.add_argument("--config", default="default",
                        help="the config whose runs DIR holds (default: default)")  # fmt: skip
    timing.add_argument("--passes", type=positive_int, default=PASSES,
                        help=f"most timed passes (default {PASSES})")  # fmt: skip
    timing.add_argument("--min-passes", type=positive_int, default=MIN_PASSES,
                        help=f"timed passes always run (default {MIN_PASSES}); more, up to "
                             f"--passes, while a solver's pass medians range over more "
                             f"than {AGREEMENT * 100:g} %% of their median")  # fmt: skip
    timing.add_argument("--warmup", type=int, default=WARMUP_PASSES,
                        help=f"discarded passes first (default {WARMUP_PASSES})")  # fmt: skip
    timing.add_argument("--steps", type=positive_int, default=STEPS,
                        help=f"steps of each timed closed loop (default {STEPS})")  # fmt: skip
    timing.add_argument("--cpu", type=int, default=None,
                        help="the CPU to pin to (default: the last one allowed)")  # fmt: skip
    timing.add_argument("--out", required=True, type=Path,
                        help="the study's folder (its results.csv and runs/)")  # fmt: skip


def _main(args: argparse.Namespace) -> int:
    if args.warmup < 0:
        raise ConfigError(f"--warmup: expected an integer >= 0, got {args.warmup}")
    if not (args.out / RESULTS_CSV).is_file():
        raise ConfigError(f"--out: {args.out} holds no study (no {RESULTS_CSV}); run "
                          f"`python -m benchmarks suite --config {args.config} --out "
                          f"{args.out}` first")  # fmt: skip

    def say(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    rows = timing_study(args.out, args.config, args.passes, args.warmup, args.steps, args.cpu,
                        progress=say, min_passes=args.min_passes)  # fmt: skip
    summary = summarise(rows, None).sort_values("median_ms")
    for r in summary.to_dict("records"):
        replay = "" if r["replay_equal"] else "; NOT the stored run"
        say(
            f"{r['solver_label']}: {r['median_ms']:.3f} ms [{r['median_lo_ms']:.3f}, "
            f"{r['median_hi_ms']:.3f}] over {r['passes']} passes{replay}"
        )
    unequal = int((~summary.replay_equal).sum())
    if unequal:
        say(
            f"timing: {unequal} solvers did not repeat their stored runs (their decisions "
            "depend on something the inputs do not fix)"
        )
    return 0


STUDIES = (
    Study("timing", "timing protocol",
          "the default study's fixed and logistic runs timed again on one pinned CPU, every "
          "solver set up first, the solvers interleaved pass by pass (the report's step times)",
          lambda d: (("timing", "--out", d),), (TIMING_CSV, TIMING_CONDITIONS_JSON), order=100,
          core=True,
          command=Command("time a stored study's runs again on one pinned CPU, solvers "
                          "interleaved pass by pass -> DIR/timing.csv", EXAMPLES,
                          _add_arguments, _main)),
)  # fmt: skip
