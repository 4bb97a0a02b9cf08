"""The commands of the studies run from the CLI: horizon, bench, compile-ahead,
perf-check, pareto and limit."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from benchmarks.harness.io import check_output_dir, write_csv, write_json
from benchmarks.studies.horizon import horizon_lines
from benchmarks.studies.pareto import PARETO_CSV, PARETO_MARKS_CSV
from benchmarks.studies.physical_limit import LIMITS_CSV
from formulations.errors import ConfigError
from formulations.problem import build_problem
from formulations.scenario import MAX_HORIZON, NX, load_scenario
from solvers.reference import SolverRef, split_refs
from solvers.registry import check_solver_name, make_solver


def _factors(text: str) -> tuple[float, ...]:
    """``--factors 1.1,1.5``: finite numbers above 1."""
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(f"--factors: expected comma-separated numbers, got {text!r}") from None
    if not values or not all(1.0 < v < math.inf for v in values):
        raise ConfigError(f"--factors: expected numbers above 1, got {text!r}")
    return values


def _horizons(text: str) -> tuple[int, ...]:
    """``--horizons 10,20,40``: positive integers, each at most MAX_HORIZON."""
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(f"--horizons: expected comma-separated integers, got {text!r}") from None
    if not values or any(n < 1 for n in values):
        raise ConfigError(f"--horizons: expected integers >= 1, got {text!r}")
    too_long = [n for n in values if n > MAX_HORIZON]
    if too_long:
        raise ConfigError(f"--horizons: at most {MAX_HORIZON} stages, got {too_long[0]} (the "
                          "solvers' set-up grows with N: minutes to hours beyond it)")  # fmt: skip
    return values


def cmd_horizon(args: argparse.Namespace) -> int:
    from benchmarks.studies.horizon import horizon_study

    horizons = _horizons(args.horizons) if args.horizons is not None else horizon_lines().horizons
    chosen = None
    if args.solvers is not None:
        chosen = [(SolverRef.parse(s, "--solvers"), None) for s in split_refs(args.solvers)]
        if not chosen:
            raise ConfigError("--solvers: give at least one solver")
    load_scenario(args.scenario)  # an unknown name: its one-line error before any work
    check_output_dir(args.out)
    print(f"horizon study: {args.scenario}, N in {', '.join(map(str, horizons))}; "
          f"{args.steps} closed-loop steps a point (a first run compiles each solver at "
          "each N first: a long compile says so)", file=sys.stderr)  # fmt: skip
    table = horizon_study(
        args.out,
        steps=args.steps,
        horizons=horizons,
        solvers=chosen,
        workers=args.workers,
        passes=args.passes,
        scenario=args.scenario,
    )
    for solver, rows in table.groupby("solver"):
        times = ", ".join(f"N={r.N}: {r.median_ms:.3f} ms" for r in rows.itertuples())
        fails = int(rows.failures.sum())
        slope = rows.loglog_slope.iloc[0]
        slope_text = (f"{slope:.2f}" if math.isfinite(slope)
                      else "-" + (" (one N only)" if len(rows) == 1 else ""))  # fmt: skip
        print(f"{solver}: {times}; log-log slope {slope_text}; "
              f"{fails} failed solves", file=sys.stderr)  # fmt: skip
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from benchmarks.studies.bench import run_bench
    from benchmarks.studies.registry import core_names, describe, select_studies

    if args.only is not None and args.full:
        raise ConfigError("bench: --only and --full exclude each other")
    only = args.only if args.only is not None else (None if args.full else core_names())
    studies = select_studies(only)
    if args.list:
        print(describe(studies))
        return 0
    if args.out is None:
        raise ConfigError("bench: --out DIR is required (or --list)")
    return run_bench(args.out, since=args.since, install=args.install_record, only=only)


def cmd_compile_ahead(args: argparse.Namespace) -> int:
    from benchmarks.studies.compile_ahead import compile_ahead, distinct, suite_setups
    from benchmarks.studies.registry import select_studies

    if args.config is not None:
        setups = distinct(suite_setups(args.config))
    else:
        studies = select_studies(args.only)
        setups = distinct(x for s in studies if s.setups is not None for x in s.setups())
    return 1 if compile_ahead(setups) else 0


def cmd_perf_check(args: argparse.Namespace) -> int:
    from benchmarks.gate.perf_check import perf_check

    solvers = None
    if args.solvers:
        solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
        for s in solvers:
            check_solver_name(s, "--solvers")
    if not args.calibration_scale > 0:
        raise ConfigError(f"--calibration-scale: must be positive, got {args.calibration_scale!r}")
    if args.reason and not args.update_baseline:
        raise ConfigError("--reason: applies only with --update-baseline")
    if args.out is not None:
        check_output_dir(args.out)
    if args.power:
        if args.update_baseline or args.reference:
            raise ConfigError("--power: runs against this tree itself; it takes neither "
                              "--update-baseline nor --reference")  # fmt: skip
        return _perf_power(solvers, args.runs, args.out or Path("out/perf-power"),
                           _factors(args.factors))  # fmt: skip
    return perf_check(solvers=solvers, micro=not args.no_micro,
                      update_baseline=args.update_baseline, reason=args.reason, out=args.out,
                      calibration_scale=args.calibration_scale,
                      reference=args.reference)  # fmt: skip


def _perf_power(solvers: list[str] | None, runs: int, out: Path,
                factors: tuple[float, ...]) -> int:  # fmt: skip
    import json

    from benchmarks.gate.perf_check import BASELINE
    from benchmarks.gate.perf_power import power_markdown, power_study

    if not BASELINE.is_file():
        raise ConfigError(f"perf-check --power: no baseline at {BASELINE} (its tolerances)")
    baseline = json.loads(BASELINE.read_text())
    record = power_study(baseline, out, runs, solvers,
                         lambda s: print(f"perf-check --power: {s}", file=sys.stderr,
                                         flush=True), factors)  # fmt: skip
    print(power_markdown(record))
    print(f"perf-check --power: written to {out}/power.md", file=sys.stderr)
    return 0


def _pareto_state(args: argparse.Namespace) -> np.ndarray | None:
    """The state of ``--state`` or ``--run DIR --step K``; None for the scenario's initial."""
    if args.step is not None and args.run is None:
        raise ConfigError("--step: applies only with --run DIR (the instant of that run)")
    if args.state is not None:
        try:
            values = [float(v) for v in args.state.split(",")]
        except ValueError:
            raise ConfigError(f"--state: expected {NX} comma-separated numbers, got "
                              f"{args.state!r}") from None  # fmt: skip
        if len(values) != NX or not all(math.isfinite(v) for v in values):
            raise ConfigError(f"--state: expected {NX} finite numbers, got {args.state!r}")
        return np.array(values)
    if args.run is not None:
        import pandas as pd

        path = args.run / "steps.csv"
        if not path.is_file():
            raise ConfigError(f"--run: {path} not found (a folder written by `run`)")
        steps = pd.read_csv(path)
        step = 0 if args.step is None else args.step
        if not 0 <= step < len(steps):
            raise ConfigError(f"--step: {path} has steps 0..{len(steps) - 1}, got {step}")
        row: np.ndarray = steps.loc[step, ["x", "y", "psi", "u", "v", "r", "s"]].to_numpy(float)
        return row
    return None


def cmd_pareto(args: argparse.Namespace) -> int:
    from benchmarks.studies.pareto import monotonicity_breaks, pareto_study
    from reports.figures import pareto_figure

    names = split_refs(args.solvers)
    if not names:
        raise ConfigError("--solvers: give at least one solver")
    refs = [SolverRef.parse(n, "--solvers") for n in names]  # all validated before any setup
    if args.points < 2:
        raise ConfigError(f"--points: need at least 2, got {args.points}")
    scenario = load_scenario(args.scenario)
    state = _pareto_state(args)
    check_output_dir(args.out)
    problem = build_problem(scenario)
    solvers = {n: make_solver(ref.name, problem, **ref.options)
               for n, ref in zip(names, refs, strict=True)}  # fmt: skip
    xi = np.array(scenario.initial_state) if state is None else state
    print(f"Pareto front of {scenario.name} at {np.round(xi, 3).tolist()}: {len(names)} solvers x "
          f"{args.points} weights", file=sys.stderr)  # fmt: skip
    front, marks = pareto_study(problem, solvers, xi, args.points)
    write_csv(args.out / PARETO_CSV, front)
    write_csv(args.out / PARETO_MARKS_CSV, marks)
    write_json(args.out / "pareto.json", {"scenario": scenario.name, "state": xi.tolist(),
                                          "solvers": names, "points": args.points})  # fmt: skip
    figure = pareto_figure(front, marks, scenario.name, args.out / "pareto.png")
    for name, g in front.groupby("solver"):
        print(f"{name}: {int(g.non_dominated.sum())}/{len(g)} non-dominated, "
              f"{int((g.status != 'success').sum())} failed, {monotonicity_breaks(g)} "
              "monotonicity breaks", file=sys.stderr)  # fmt: skip
    print(f"wrote {args.out / PARETO_CSV} and {figure}", file=sys.stderr)
    return 0


def cmd_limit(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmarks.studies.physical_limit import minimum_time
    from formulations.scenario import NAMED_SCENARIOS

    names = ([s.strip() for s in args.scenarios.split(",") if s.strip()] if args.scenarios
             else list(NAMED_SCENARIOS))  # fmt: skip
    scenarios = [load_scenario(n) for n in names]  # validates every name first
    check_output_dir(args.out)
    rows = []
    for scenario in scenarios:
        limit = minimum_time(scenario)
        rows.append(dataclasses.asdict(limit))
        print(f"{scenario.name}: T_min = {limit.time_s:.3f} s ({limit.successes}/{limit.starts} "
              f"starts solved; re-simulated error {limit.verified_error_m:.4f} m)",
              file=sys.stderr)  # fmt: skip
    write_csv(args.out / LIMITS_CSV, pd.DataFrame(rows))
    return 0
