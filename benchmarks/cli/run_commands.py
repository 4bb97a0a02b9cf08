"""The commands of one run and of a suite: run, solve, scenario, suite, export and
report."""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.exit_codes import EXIT_FAILED
from benchmarks.harness.cases import CaseConfig
from benchmarks.harness.environment import usable_cores
from benchmarks.harness.io import check_output_dir, check_output_file, write_json
from benchmarks.policies.kinds import POLICY_PARAMETERS, resolve_policy_options
from benchmarks.policies.policy_spec import PolicySpec, fixed
from benchmarks.studies.export_c import EXPORT_TIMING_JSON
from formulations.errors import ConfigError
from formulations.problem import build_problem
from formulations.scenario import NX, load_scenario
from solvers.gcc_compile import gcc_tally
from solvers.option_types import check_solver_options
from solvers.plugins import exception_line, raised_where
from solvers.reference import SolverRef
from solvers.registry import check_solver_name, make_solver


def warn_if_on_the_path(cases: Sequence[CaseConfig]) -> None:
    """A warning on stderr for each scenario (of a case that starts where the scenario does)
    whose vehicle starts on its path: its convergence time is 0 and its path scores measure
    tracking only."""
    from benchmarks.harness.scores import scenario_radius_m, starting_error_m

    seen = set()
    for case in cases:
        if case.randomized or case.scenario_name in seen:
            continue
        seen.add(case.scenario_name)
        scenario = case.loaded_scenario
        error, radius = starting_error_m(scenario), scenario_radius_m(scenario)
        if error < radius:
            print(f"warning: scenario {case.scenario_name} starts {error:.3f} m from its path "
                  f"(converged: within {radius:g} m): its convergence time is 0 "
                  f"and its path scores measure tracking only; move initial_state off the "
                  f"path to study convergence", file=sys.stderr)  # fmt: skip


def _use_tls(scheduler: str | None, tls_dir: Path | None) -> None:
    """``--tls-dir``'s client certificate made this process's Dask TLS configuration; a
    warning for a plain ``tcp://`` scheduler off loopback (anyone who reaches its port can
    run code there)."""
    from benchmarks.harness.tls import plain_tcp_warning, use_client_certificate

    if tls_dir is not None:
        if not (scheduler or "").startswith("tls://"):
            raise ConfigError("--tls-dir: applies only with --scheduler tls://HOST:PORT")
        use_client_certificate(tls_dir)
    warning = plain_tcp_warning(scheduler or "")
    if warning:
        print(f"warning: {warning}", file=sys.stderr)


def cmd_suite(args: argparse.Namespace) -> int:
    from benchmarks.harness.outcome import STOPPED
    from benchmarks.harness.run_folder import is_run_dir
    from benchmarks.harness.store import load_results
    from benchmarks.harness.suite import Plan, RunLimits, Terminated, progress_bar, run_suite
    from benchmarks.harness.suite_config import load_suite_config

    config = load_suite_config(args.config)
    check_output_dir(args.out)
    if is_run_dir(args.out):
        raise ConfigError(f"out: {args.out} holds a single run (summary.json, from run); "
                          "give the suite a folder of its own")  # fmt: skip
    if args.out.is_dir():
        load_results(args.out)  # a folder that holds something else fails here, before any run
    _use_tls(args.scheduler, args.tls_dir)
    if args.scheduler:
        from benchmarks.harness.dask_cluster import connect

        connect(args.scheduler).close()  # unreachable, no workers or other code: refused now
    cases = list(config.cases)
    warn_if_on_the_path(cases)
    local = args.workers or usable_cores()
    where = args.scheduler or f"{local} local worker{'s' if local != 1 else ''}"
    runs = f"{len(cases)} run{'s' if len(cases) != 1 else ''}"
    print(f"suite {config.source}: {runs} on {where} -> {args.out}", file=sys.stderr)
    planned: list[Plan] = []
    update, close = progress_bar(len(cases))
    limits = RunLimits(
        args.run_timeout if args.run_timeout is not None else config.run_timeout_s,
        args.memory_limit if args.memory_limit is not None else config.memory_limit_mb,
    )
    tic = time.perf_counter()
    try:
        table = run_suite(cases, args.out, workers=args.workers, scheduler=args.scheduler,
                          rerun=args.rerun, progress=update, on_plan=planned.append,
                          rerun_failed=args.rerun_failed, limits=limits)  # fmt: skip
    except (KeyboardInterrupt, Terminated):
        done = len(load_results(args.out))
        print(f"error: interrupted; {done} runs are stored in {args.out}, run the same "
              "command again to complete the rest", file=sys.stderr)  # fmt: skip
        return 130
    finally:
        close()
    reused = planned[0].reused if planned else 0
    mine = table[table.key.isin([case.label() for case in cases])]
    bad = mine[mine.status.isin(["error", "diverged", *STOPPED])]
    stopped = {s: int((mine.status == s).sum()) for s in STOPPED}
    print(f"{runs} stored in {time.perf_counter() - tic:.0f} s: {reused} reused "
          f"(same hash), {len(cases) - reused} computed; "
          f"{int(mine.status.isin(['error', 'diverged']).sum())} errored or diverged, "
          f"{stopped['crashed']} crashed, {stopped['timeout']} timed out, "
          f"{stopped['out-of-memory']} out of memory", file=sys.stderr)  # fmt: skip
    for _, row in bad.iterrows():
        print(f"  {row['key']}: {row['status']}: {row.get('message', '')}", file=sys.stderr)
    return 1 if sum(stopped.values()) else 0


def cmd_export(args: argparse.Namespace) -> int:
    from benchmarks.studies.export_c import export_controller, measure_export

    files = export_controller(args.solver, args.out, scenario=args.scenario, beta=args.beta,
                              steps=args.steps)  # fmt: skip
    print(f"wrote {len(files)} files to {args.out}; build with: make -C {args.out}",
          file=sys.stderr)  # fmt: skip
    if args.measure:
        t = measure_export(args.out, args.solver, scenario=args.scenario, beta=args.beta,
                           steps=args.steps)  # fmt: skip
        print(f"{args.solver} step time, C: median {t['c_median_ms']:.4f} ms, max "
              f"{t['c_max_ms']:.3f} ms; Python-called: median {t['python_median_ms']:.4f} ms, "
              f"max {t['python_max_ms']:.3f} ms; largest position difference "
              f"{t['max_position_difference_m']:.1e} m -> {args.out / EXPORT_TIMING_JSON}",
              file=sys.stderr)  # fmt: skip
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from benchmarks.harness.run_folder import is_run_dir
    from reports.figures import README_FIGURES
    from reports.render import render_report
    from reports.run_report import render_run_report

    if not args.dir.is_dir():
        raise ConfigError(f"report: {args.dir} is not a folder (a suite's --out or a run's)")
    check_output_dir(args.dir, "report")
    one_run = is_run_dir(args.dir)
    if args.figures_to is not None:
        if one_run:
            raise ConfigError(f"--figures-to: {args.dir} is one run's folder; the README's "
                              "figures come from a suite's (make bench: reports/out)")  # fmt: skip
        check_output_dir(args.figures_to, "figures-to")
    md, html = (render_run_report if one_run else render_report)(args.dir)
    print(f"wrote {md} and {html}", file=sys.stderr)
    if args.figures_to is not None:
        made = [args.dir / "figures" / name for name in README_FIGURES]
        missing = [p.name for p in made if not p.is_file()]
        if missing:
            raise ConfigError(f"--figures-to: the report of {args.dir} has no {', '.join(missing)} "
                              "(the headline needs a reference solver's runs, Fig. 1 the "
                              "scenario paper)")  # fmt: skip
        args.figures_to.mkdir(parents=True, exist_ok=True)
        for path in made:
            shutil.copyfile(path, args.figures_to / path.name)
        print(f"copied {', '.join(README_FIGURES)} to {args.figures_to}", file=sys.stderr)
    return 0


def cmd_scenario(args: argparse.Namespace) -> int:
    from formulations.scenario import scenario_to_toml

    sys.stdout.write(scenario_to_toml(load_scenario(args.scenario)))
    return 0


def _solver_spec(solver: str, qp_solver: str | None) -> tuple[str, dict[str, Any]]:
    """``--solver NAME`` or ``NAME[key=value,...]`` and ``--qp-solver``, validated: the
    name, every option and the backend (an error for a solver that solves no QP)."""
    ref = SolverRef.parse(solver, "--solver")
    name, options = ref.name, dict(ref.options)
    if qp_solver is not None:
        backend = check_solver_name(name).check_qp_backend(qp_solver)
        if "qp_solver" in options:
            raise ConfigError("--qp-solver: given twice (in --solver and --qp-solver)")
        options = check_solver_options(name, {**options, "qp_solver": backend})
    return name, options


def cmd_run(args: argparse.Namespace) -> int:
    from benchmarks.harness.run_folder import check_run_out, record_run, write_run_dir

    if args.deadline is not None and not args.deadline > 0:
        raise ConfigError(f"--deadline: must be a positive number of ms, got {args.deadline:g}")
    name, options = _solver_spec(args.solver, args.qp_solver)
    params = resolve_policy_options(
        args.policy, {p: getattr(args, p) for p in POLICY_PARAMETERS},
        name=lambda o: f"--{o}", policy=f"--policy {args.policy}",
    )  # fmt: skip
    case = CaseConfig(solver=name, policy=PolicySpec(args.policy, params),
                      scenario=args.scenario, steps=args.steps, solver_options=options,
                      deadline_ms=args.deadline)  # fmt: skip
    check_output_dir(args.out)
    check_run_out(args.out)
    warn_if_on_the_path([case])
    print(f"running {case.label()} ...", file=sys.stderr)
    try:
        outcome, summary = record_run(case)
    except ConfigError as exc:  # bad input; raised inside a plugin's method, it says where
        where = raised_where(exc)
        if where:
            raise ConfigError(f"{exc} ({where})") from None
        raise
    except Exception as exc:  # the run itself raised (a solver's set-up, a backend)
        if args.traceback:
            traceback.print_exception(exc, file=sys.stderr)
        hint = "" if args.traceback else "; --traceback prints its traceback"
        print(f"error: the run raised {exception_line(exc)}{hint}", file=sys.stderr)
        return EXIT_FAILED
    write_run_dir(args.out, case, outcome, summary)
    conv = summary["convergence_time_s"]
    runs, gcc_s = gcc_tally()
    compiled = "nothing compiled (cached or interpreted)"
    if runs:
        compiled = f"gcc compiled {runs} {'library' if runs == 1 else 'libraries'} in {gcc_s:.1f} s"
    print(
        f"{case.label()}: status {summary['status']}, convergence "
        f"{'never' if conv is None else f'{conv:.1f} s'}, "
        f"mean surge {summary['speed_mean']:.3f} m/s, "
        f"median solve {summary['solve_median_ms']:.2f} ms, worst "
        f"{summary['solve_max_ms']:.1f} ms, {summary['deadline_misses']} over "
        f"{'the deadline' if summary.get('deadline_ms') is not None else 'the sampling period'}; "
        f"{compiled} -> {args.out}",
        file=sys.stderr,
    )
    return 0 if summary["status"] in ("ok", "failures") else 1


def _read_states(path: Path) -> list[np.ndarray]:
    if not path.is_file():
        raise ConfigError(f"--states: file not found: {path}")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"--states: {path} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("states"), list) or not doc["states"]:
        raise ConfigError(f'states: {path} must hold {{"states": [[x, y, psi, u, v, r, s], ...]}}')
    out = []
    for i, row in enumerate(doc["states"]):
        if not isinstance(row, list) or len(row) != NX:
            raise ConfigError(f"states[{i}]: expected a list of {NX} numbers, got {row!r}")
        if any(not isinstance(v, (int, float)) or isinstance(v, bool) for v in row):
            raise ConfigError(f"states[{i}]: expected numbers, got {row!r}")
        arr = np.array(row, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"states[{i}]: must be finite, got {row!r}")
        out.append(arr)
    return out


def cmd_solve(args: argparse.Namespace) -> int:
    fixed(args.alpha)  # validates alpha in (0, 1)
    states = _read_states(args.states)
    name, options = _solver_spec(args.solver, args.qp_solver)
    scenario = load_scenario(args.scenario)
    check_output_file(args.out)
    problem = build_problem(scenario)
    solver = make_solver(name, problem, **options)
    solutions: list[dict[str, Any]] = []
    for xi in states:
        xi = problem.wrap_heading(problem.augment(xi))  # a zero current estimate, if any
        solver.reset()
        tic = time.perf_counter()
        result = solver.solve(xi, args.alpha, None)
        elapsed = time.perf_counter() - tic
        cost, j1, j2 = problem.evaluate(xi, result.x, args.alpha)
        solutions.append({
            "w": result.x.tolist(), "cost": cost, "J1": j1, "J2": j2,
            "status": result.status.value, "iterations": result.nit, "solve_time_s": elapsed,
        })  # fmt: skip
    write_json(args.out, {"solver": args.solver, "alpha": args.alpha, "scenario": scenario.name,
                          "scenario_source": args.scenario, "solutions": solutions})  # fmt: skip
    bad = sum(s["status"] != "success" for s in solutions)
    print(f"{len(solutions)} solves, {bad} not successful -> {args.out}", file=sys.stderr)
    return 0
