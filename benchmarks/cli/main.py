"""Command line of the suite: ``python -m benchmarks COMMAND ...`` (docs/cli.md).

Every command checks all its inputs and its output location before any work; every bad
input ends in one line ``error: ...`` on stderr and exit status 2. An option that does not
apply (``--beta`` with ``--policy fixed``, ``--step`` without ``--run``) is an error too.
``python -m benchmarks COMMAND --help`` lists a command's options with examples.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from benchmarks.cli.checks import CHECK_COMMANDS, add_check_parsers
from benchmarks.cli.info import EXAMPLES as INFO_EXAMPLES
from benchmarks.cli.info import INFO_COMMANDS, add_info_parsers
from benchmarks.cli.parity_command import EXAMPLES as PARITY_EXAMPLES
from benchmarks.cli.parity_command import add_parity_parser, cmd_parity
from benchmarks.exit_codes import EXIT_FAILED, EXIT_USAGE
from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.harness.environment import usable_cores
from benchmarks.harness.io import check_output_dir, check_output_file, write_csv, write_json
from benchmarks.harness.policies import (
    PARAMETER_MEANING,
    POLICIES,
    POLICY_KINDS,
    POLICY_PARAMETERS,
    resolve_policy_options,
)
from benchmarks.harness.store import StoreError
from benchmarks.studies.contract import positive_int
from benchmarks.studies.files import EXPORT_TIMING_JSON, LIMITS_CSV, PARETO_CSV, PARETO_MARKS_CSV
from benchmarks.studies.horizon import STEPS, horizon_lines
from benchmarks.studies.registry import studies
from benchmarks.studies.timing import PASSES
from formulations.errors import ConfigError
from formulations.problem import build_problem
from formulations.scenario import MAX_HORIZON, NAMED_SCENARIOS, NX, load_scenario
from formulations.weights import FixedWeight
from solvers.compiled import gcc_tally
from solvers.registry import REGISTRY, check_solver_name, check_solver_options, make_solver
from solvers.sqp.backends import BACKENDS


def _spec_help() -> str:
    return (f"a registered name ({', '.join(REGISTRY)}) or a plugin package.module:Class or "
            "path/file.py:Class, optionally with [key=value,...]")  # fmt: skip


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message instead of usage + message."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"error: {message}\n")


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    value = _finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


_positive_int = positive_int


SCENARIO_HELP = f"a named scenario ({', '.join(NAMED_SCENARIOS)}) or FILE.toml"


def _option_help(option: str) -> str:
    """``--beta``'s help from the policies' declarations: what it is, who takes it."""
    uses = [f"required with --policy {kind}" if option in spec.required
            else f"taken by --policy {kind} (default {spec.defaults[option]:g})"
            for kind, spec in POLICIES.items() if option in spec.takes]  # fmt: skip
    return f"{PARAMETER_MEANING[option]}; {', '.join(uses)}; refused by the other policies"


def _policy_help() -> str:
    takes = "; ".join(f"{kind}: {', '.join('--' + o for o in spec.takes) or 'no options'}"
                      for kind, spec in POLICIES.items())  # fmt: skip
    return f"weight policy (options it takes: {takes})"


EXAMPLES = {
    "run": """
examples:
  # the paper's logistic weight (beta = 1), IPOPT, 20 s -> out/ipopt-b1/summary.json, steps.csv
  python -m benchmarks run --solver ipopt --policy logistic --beta 1 --out out/ipopt-b1
  # a fixed weight on the feed-forward scenario, the SQP on condensed DAQP, the first 6 s
  python -m benchmarks run --solver sqp --qp-solver daqp-condensed --policy fixed \\
      --alpha 0.99 --scenario paper-ff --steps 60 --out out/sqp-daqp
  # the deadline mode: every decision within the 100 ms sampling period
  python -m benchmarks run --solver sqp --policy logistic --beta 1 --scenario circle-centre \\
      --deadline 100 --out out/sqp-rt
  # the stabilizing weight of eq. (22), a scenario file (docs/scenarios.md)
  python -m benchmarks run --solver pmp --policy stabilizing --beta 10 \\
      --scenario my-scenario.toml --out out/pmp-stab
""",
    "solve": """
examples:
  # states.json: {"states": [[0.5, 0, 0, 0, 0, 0, 0], [1, 1, 0.5, 0.8, 0, 0, 1]]}
  python -m benchmarks solve --solver ipopt --alpha 0.5 --states states.json --out sol.json
  python -m benchmarks solve --solver pmp --alpha 0.99 --scenario paper-ff \\
      --states states.json --out sol-pmp.json
""",
    "pareto": """
examples:
  # the front at the scenario's initial state, three solvers
  python -m benchmarks pareto --solvers ipopt,pmp,sqp --scenario paper --out out/front
  # at the measured state of step 5 of a run written by `run`
  python -m benchmarks pareto --solvers ipopt --run out/ipopt-b1 --step 5 --out out/front-5
  # at a given state x,y,psi,u,v,r,s
  python -m benchmarks pareto --state 1,0.5,0,1,0,0,1 --points 11 --out out/front-s
""",
    "limit": """
examples:
  # T_min of two scenarios -> out/limit/limits.csv
  python -m benchmarks limit --scenarios paper,circle-centre --out out/limit
  # every named scenario
  python -m benchmarks limit --out reports/out
""",
    "suite": """
examples:
  # the quick study (a run per solver and scenario) -> out/quick/results.csv, runs/*.parquet
  python -m benchmarks suite --config quick --out out/quick
  # the Monte-Carlo robustness sweep on two local workers; a second call resumes
  python -m benchmarks suite --config robustness --workers 2 --out reports/out
  # on a Dask cluster over TLS (certificates: tls-certs; start the workers from the
  # repository root, docs/cli.md: A Dask cluster)
  python -m benchmarks suite --config my-study.toml --scheduler tls://10.0.0.1:8786 \
      --tls-dir tls --out out/s
""",
    "report": """
examples:
  # report.md and report.html from what `suite` stored in out/quick
  python -m benchmarks report out/quick
  # after make bench: the README's pictures regenerated (= make figures)
  python -m benchmarks report reports/out --figures-to docs/figures
""",
    "horizon": """
examples:
  # median solve time at N = 10, 20, 40, 80 -> out/horizon/horizon.csv
  python -m benchmarks horizon --out out/horizon
  python -m benchmarks horizon --horizons 10,20 --solvers pmp,fatrop --out out/h-two
  python -m benchmarks horizon --steps 5 --workers 1 --out out/horizon-short
""",
    "bench": """
examples:
  # what make bench runs: every study, then the report -> reports/out/report.html
  python -m benchmarks bench --out reports/out
  # with the time since make started counted as the install stage
  python -m benchmarks bench --out reports/out --since "$(date +%s)"
  # the studies, their commands and the files they write; then two of them again
  python -m benchmarks bench --list
  python -m benchmarks bench --only horizon,report --out reports/out
""",
    "compile-ahead": """
examples:
  # what make bench starts in the background: the solvers of the later studies compiled
  python -m benchmarks compile-ahead --only realtime,robustness,horizon
  # the solvers of your own suite, before running it
  python -m benchmarks compile-ahead --config my_suite.toml
""",
    "export": """
examples:
  # the real-time PMP controller as C for the paper scenario; build and run its closed loop
  python -m benchmarks export --solver pmp-rt --out out/export-rt
  make -C out/export-rt && out/export-rt/closed_loop     # -> out/export-rt/steps.csv
  # the converged PMP, beta = 10, 60 steps; also time it beside the Python-called solver
  python -m benchmarks export --solver pmp --scenario paper-ff --beta 10 --steps 60 \
      --measure --out out/export-pmp                      # -> out/export-pmp/export_timing.json
""",
    "scenario": """
examples:
  # a named scenario, every value resolved, as TOML (a starting point for a file)
  python -m benchmarks scenario paper-ff
  # what a scenario file resolves to after its base and overrides
  python -m benchmarks scenario my-scenario.toml
""",
    "perf-check": """
examples:
  # the gate as CI runs it; exit 1 on a regression
  python -m benchmarks perf-check --out out/perf
  # two solvers, without the micro-benchmarks
  python -m benchmarks perf-check --solvers ipopt,pmp --no-micro
  # accept HEAD's figures as the new baseline (commit first: HEAD becomes the reference)
  python -m benchmarks perf-check --update-baseline --reason "sqp: faster QP updates"
  # the gate's own power: detection of 10-50 % slowdowns and false alarms, 10 runs
  python -m benchmarks perf-check --power --out out/perf-power
""",
    "conformance": """
examples:
  # judge one solver on the certified set and the two closed loops (exit 1 if it does not
  # conform)
  python -m benchmarks conformance --solver fatrop
  # an outside solver given by its file, a subset of the set
  python -m benchmarks conformance --solver examples/single_shooting.py:SingleShooting \
      --per-class 2
  # every registered solver, results stored for the report, never failing
  python -m benchmarks conformance --solver registered --out reports/out --no-fail
""",
    "precision": """
examples:
  # work-precision: each solver's declared accuracy knob swept over the certified set
  python -m benchmarks precision --solvers ipopt,pmp,fatrop --out out/precision
  python -m benchmarks precision --solvers registered --per-class 1 --out out/precision
""",
    "certify": """
examples:
  # regenerate the certified open-loop problem set (a minute or two; reproducible)
  python -m benchmarks certify --out benchmarks/data/certified.json
""",
    **INFO_EXAMPLES,
    "parity": PARITY_EXAMPLES,
}
"""One epilog per command: ``python -m benchmarks COMMAND --help`` shows these examples."""


def _command(sub: Any, name: str, help_text: str) -> argparse.ArgumentParser:
    """A sub-command parser whose help ends with the command's examples."""
    parser: argparse.ArgumentParser = sub.add_parser(
        name, help=help_text, description=f"{help_text} (docs/cli.md)",
        epilog=EXAMPLES[name], formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    return parser


def _add_run_parsers(sub: Any) -> None:
    run = _command(sub, "run", "one closed-loop run -> summary.json, steps.csv")
    run.add_argument("--solver", required=True, help=_spec_help())
    run.add_argument(
        "--policy",
        "--weights",
        dest="policy",
        required=True,
        choices=list(POLICY_KINDS),
        help=_policy_help(),
    )  # --weights: its old name
    for option in POLICY_PARAMETERS:
        run.add_argument(f"--{option}", type=_finite_float, default=None,
                         help=_option_help(option))  # fmt: skip
    run.add_argument(
        "--qp-solver",
        default=None,
        help=f"SQP only: {', '.join(BACKENDS)} (default: osqp) or a qpsolvers backend",
    )
    run.add_argument("--scenario", default="paper", help=SCENARIO_HELP)
    run.add_argument("--steps", type=_positive_int, default=None,
                     help="sampling periods (default: the scenario's T / dt)")  # fmt: skip
    run.add_argument("--deadline", type=_finite_float, default=None, metavar="MS",
                     help="deadline mode: each decision within MS ms (default: the "
                          "scenario's deadline_ms, off)")  # fmt: skip
    run.add_argument("--out", required=True, type=Path, help="a folder")

    solve = _command(sub, "solve", "open-loop solves from given states -> OUT.json")
    solve.add_argument("--solver", required=True, help=_spec_help())
    solve.add_argument("--alpha", type=_finite_float, required=True)
    solve.add_argument("--qp-solver", default=None, help="SQP only: the QP backend")
    solve.add_argument("--scenario", default="paper", help=SCENARIO_HELP)
    solve.add_argument("--states", required=True, type=Path, help="JSON {'states': [[7], ...]}")
    solve.add_argument("--out", required=True, type=Path, help="a JSON file")

    scenario = _command(sub, "scenario", "print a scenario, every value resolved, as TOML")
    scenario.add_argument("scenario", help=SCENARIO_HELP)


def _add_study_parsers(sub: Any) -> None:
    pareto = _command(sub, "pareto", "Pareto front J1 against J2 at one state -> DIR")
    pareto.add_argument("--solvers", default="ipopt",
                        help="comma-separated specs, e.g. ipopt,pmp,sqp[qp=daqp]")  # fmt: skip
    pareto.add_argument("--scenario", default="paper", help=SCENARIO_HELP)
    where = pareto.add_mutually_exclusive_group()
    where.add_argument("--state", default=None, help="x,y,psi,u,v,r,s (default: the initial)")
    where.add_argument("--run", type=Path, default=None, help="a run folder (its steps.csv)")
    pareto.add_argument("--step", type=int, default=None,
                        help="with --run: the sampling instant (default 0)")  # fmt: skip
    pareto.add_argument("--points", type=_positive_int, default=21)
    pareto.add_argument("--out", required=True, type=Path)

    limit = _command(sub, "limit", "time-optimal reaching time per scenario -> DIR")
    limit.add_argument("--scenarios", default=None,
                       help="comma-separated (default: every named scenario)")  # fmt: skip
    limit.add_argument("--out", required=True, type=Path)

    suite = _command(sub, "suite", "a study: solvers x weightings x scenarios -> DIR")
    suite.add_argument(
        "--config",
        default="default",
        help="default, quick, scenarios, vehicles, realtime, robustness, speed or FILE.toml",
    )
    where_run = suite.add_mutually_exclusive_group()
    where_run.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        help="local processes (default: the number of cores)",
    )
    where_run.add_argument("--scheduler", default=None,
                           help="Dask scheduler address (tls://HOST:PORT with --tls-dir; "
                           "tcp://HOST:PORT on loopback)")  # fmt: skip
    suite.add_argument("--tls-dir", type=Path, default=None, metavar="DIR",
                       help="with --scheduler tls://...: the folder tls-certs wrote (its "
                       "ca.pem, client.pem, client-key.pem)")  # fmt: skip
    suite.add_argument("--rerun", action="store_true", help="redo runs already stored")
    suite.add_argument("--rerun-failed", action="store_true",
                       help="redo the stored runs that crashed, timed out or ran out of "
                       "memory (reused otherwise: they are results)")  # fmt: skip
    suite.add_argument("--run-timeout", type=_positive_float, default=None, metavar="S",
                       help="a local run's wall-time limit, s (default: the config's "
                       "run_timeout_s, else 900 s + 30 x the run's simulated time)")  # fmt: skip
    suite.add_argument("--memory-limit", type=_positive_float, default=None, metavar="MB",
                       help="a local run's memory limit (its process's resident set), MB "
                       "(default: the config's memory_limit_mb, else 4096)")  # fmt: skip
    suite.add_argument("--out", required=True, type=Path)

    report = _command(sub, "report", "DIR/report.md and DIR/report.html from a suite's "
                            "folder or a run's (summary.json, steps.csv)")  # fmt: skip
    report.add_argument("dir", type=Path)
    report.add_argument("--figures-to", type=Path, metavar="DIR",
                        help="also copy the headline figure and Fig. 1 (scenario paper) "
                             "into DIR, e.g. docs/figures (a suite's folder only)")  # fmt: skip

    horizon = _command(sub, "horizon", "solve time against N -> DIR/horizon.csv")
    horizon.add_argument("--steps", type=_positive_int, default=STEPS,
                         help=f"closed-loop steps per point (default {STEPS})")  # fmt: skip
    horizon.add_argument("--horizons", default=None,
                         help=f"comma-separated N, each at most {MAX_HORIZON} (default: "
                         "configs/studies/horizon.toml's, 10,20,40,80)")  # fmt: skip
    horizon.add_argument("--solvers", default=None,
                         help="comma-separated specs (default: the study's own list)")  # fmt: skip
    horizon.add_argument("--workers", type=_positive_int, default=None,
                         help="local processes that compile the points first (default: the "
                         "number of cores)")  # fmt: skip
    horizon.add_argument("--passes", type=_positive_int, default=PASSES,
                         help=f"timed passes (default {PASSES})")  # fmt: skip
    horizon.add_argument("--scenario", default="paper",
                         help="the named scenario run at each N (default paper)")  # fmt: skip
    horizon.add_argument("--out", required=True, type=Path)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m benchmarks", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_run_parsers(sub)
    _add_study_parsers(sub)

    export = _command(sub, "export", "a solver's controller step as standalone C -> DIR")
    exportable = ", ".join(name for name, spec in REGISTRY.items() if spec.exportable)
    export.add_argument("--solver", required=True, help=f"an exportable solver: {exportable}")
    export.add_argument("--scenario", default="paper",
                        help="a named scenario or FILE.toml (library and driver)")  # fmt: skip
    export.add_argument("--beta", type=_finite_float, default=1.0,
                        help="the driver's logistic slope")  # fmt: skip
    export.add_argument("--steps", type=_positive_int, default=None,
                        help="the driver's sampling periods (default: T / dt)")  # fmt: skip
    export.add_argument("--measure", action="store_true",
                        help="also build and run it, run the Python-called solver on the same "
                        "case, write DIR/export_timing.json")  # fmt: skip
    export.add_argument("--out", required=True, type=Path, help="folder for the C sources")

    ahead = _command(sub, "compile-ahead", "set up the solvers of studies of make bench, so "
                     "that their generated C is compiled into the cache")  # fmt: skip
    which = ahead.add_mutually_exclusive_group(required=True)
    which.add_argument("--only", metavar="STUDIES",
                       help="comma-separated names of the studies (see bench --list)")  # fmt: skip
    which.add_argument("--config", metavar="CONFIG",
                       help="a suite config (as suite --config takes): its solvers")  # fmt: skip

    bench = _command(sub, "bench", "the studies of make bench (--full: of make bench-full), "
                     "then the report -> DIR")  # fmt: skip
    bench.add_argument("--since", type=_finite_float, default=None,
                       help="epoch seconds when make started (the install stage)")  # fmt: skip
    bench.add_argument("--install-record", type=Path, default=None,
                       help="the Makefile's record of the install (start, load, CPU)")  # fmt: skip
    bench.add_argument(
        "--only",
        default=None,
        metavar="STUDIES",
        help="comma-separated names of the studies to run (see --list)",
    )
    bench.add_argument(
        "--full", action="store_true",
        help="every study (make bench-full); without it the core ones (make bench)",
    )  # fmt: skip
    bench.add_argument(
        "--list", action="store_true", help="print the studies, their commands and files, and exit"
    )
    bench.add_argument("--out", type=Path, default=None, help="the output folder")

    add_check_parsers(lambda name, text: _command(sub, name, text), _spec_help(), _positive_int)
    for study in studies():  # the studies' own sub-commands
        if study.command is not None:
            EXAMPLES[study.name] = study.command.examples
            study.command.add_arguments(_command(sub, study.name, study.command.help))
    add_parity_parser(lambda name, text: _command(sub, name, text), _positive_int)
    add_info_parsers(lambda name, text: _command(sub, name, text), _positive_int)

    perf = _command(sub, "perf-check", "gate the quick suite and micro-benchmarks")
    perf.add_argument("--solvers", default=None, help="comma-separated subset (default: all)")
    perf.add_argument("--no-micro", action="store_true", help="skip the micro-benchmarks")
    perf.add_argument("--update-baseline", action="store_true")
    perf.add_argument("--reason", default="", help="why the baseline changes (required)")
    perf.add_argument("--out", type=Path, default=None, help="keep the measurements here")
    perf.add_argument(
        "--calibration-scale",
        type=_finite_float,
        default=1.0,
        help="multiply the calibration time (to simulate another machine; stored ratios)",
    )
    perf.add_argument("--reference", default=None,
                      help="commit to pair the timings with (default: the baseline's), or "
                      "'stored' for the baseline's stored ratios")  # fmt: skip
    perf.add_argument("--power", action="store_true",
                      help="run the gate's power study instead (slowdowns of 10-50 %% and "
                      "unchanged runs; about 2.5 min a run)")  # fmt: skip
    perf.add_argument("--runs", type=_positive_int, default=10,
                      help="runs of the power study (default 10)")  # fmt: skip
    perf.add_argument("--factors", default="1.1,1.2,1.3,1.5",
                      help="the power study's slowdown factors, each > 1 (default "
                      "1.1,1.2,1.3,1.5)")  # fmt: skip
    return parser


def _factors(text: str) -> tuple[float, ...]:
    """``--factors 1.1,1.5``: finite numbers above 1."""
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(f"factors: expected comma-separated numbers, got {text!r}") from None
    if not values or not all(1.0 < v < math.inf for v in values):
        raise ConfigError(f"factors: expected numbers above 1, got {text!r}")
    return values


def _horizons(text: str) -> tuple[int, ...]:
    """``--horizons 10,20,40``: positive integers, each at most MAX_HORIZON."""
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(f"horizons: expected comma-separated integers, got {text!r}") from None
    if not values or any(n < 1 for n in values):
        raise ConfigError(f"horizons: expected integers >= 1, got {text!r}")
    too_long = [n for n in values if n > MAX_HORIZON]
    if too_long:
        raise ConfigError(f"horizons: at most {MAX_HORIZON} stages, got {too_long[0]} (the "
                          "solvers' set-up grows with N: minutes to hours beyond it)")  # fmt: skip
    return values


def _cmd_horizon(args: argparse.Namespace) -> int:
    from benchmarks.harness.suite_config import parse_solver, split_specs
    from benchmarks.studies.horizon import horizon_study

    horizons = _horizons(args.horizons) if args.horizons is not None else horizon_lines().horizons
    chosen = None
    if args.solvers is not None:
        chosen = [(*parse_solver(s, "--solvers"), None) for s in split_specs(args.solvers)]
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


def _cmd_bench(args: argparse.Namespace) -> int:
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


def _cmd_compile_ahead(args: argparse.Namespace) -> int:
    from benchmarks.studies.compile_ahead import compile_ahead, distinct, suite_setups
    from benchmarks.studies.registry import select_studies

    if args.config is not None:
        setups = distinct(suite_setups(args.config))
    else:
        studies = select_studies(args.only)
        setups = distinct(x for s in studies if s.setups is not None for x in s.setups())
    return 1 if compile_ahead(setups) else 0


def _cmd_perf_check(args: argparse.Namespace) -> int:
    from benchmarks.gate.perf_check import perf_check

    solvers = None
    if args.solvers:
        solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
        for s in solvers:
            check_solver_name(s)
    if not args.calibration_scale > 0:
        raise ConfigError(f"calibration-scale: must be positive, got {args.calibration_scale!r}")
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

    from benchmarks.gate.perf_check import BASELINE, respelt
    from benchmarks.gate.perf_power import power_markdown, power_study

    if not BASELINE.is_file():
        raise ConfigError(f"perf-check --power: no baseline at {BASELINE} (its tolerances)")
    baseline = json.loads(BASELINE.read_text())
    baseline["tolerances"] = respelt(baseline.get("tolerances", {}))
    record = power_study(baseline, out, runs, solvers,
                         lambda s: print(f"perf-check --power: {s}", file=sys.stderr,
                                         flush=True), factors)  # fmt: skip
    print(power_markdown(record))
    print(f"perf-check --power: written to {out}/power.md", file=sys.stderr)
    return 0


def _warn_if_on_the_path(cases: Sequence[CaseConfig]) -> None:
    """A warning on stderr for each scenario (of a case that starts where the scenario does)
    whose vehicle starts on its path: its convergence time is 0 and its path scores measure
    tracking only."""
    from benchmarks.harness.scores import scenario_radius_m, starting_error_m
    from formulations.scenario import scenario_from_mapping

    seen = set()
    for case in cases:
        if case.randomized or case.scenario_name in seen:
            continue
        seen.add(case.scenario_name)
        scenario = scenario_from_mapping(case.resolved_scenario)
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


def _cmd_suite(args: argparse.Namespace) -> int:
    from benchmarks.harness.outcome import STOPPED
    from benchmarks.harness.store import load_results
    from benchmarks.harness.suite import Plan, RunLimits, Terminated, progress_bar, run_suite
    from benchmarks.harness.suite_config import load_suite_config

    config = load_suite_config(args.config)
    check_output_dir(args.out)
    if args.out.is_dir():
        load_results(args.out)  # a folder that holds something else fails here, before any run
    _use_tls(args.scheduler, args.tls_dir)
    if args.scheduler:
        from benchmarks.harness.suite import connect

        connect(args.scheduler).close()  # unreachable, no workers or other code: refused now
    cases = list(config.cases)
    _warn_if_on_the_path(cases)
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


def _cmd_export(args: argparse.Namespace) -> int:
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


def _cmd_report(args: argparse.Namespace) -> int:
    from reports.figures import README_FIGURES
    from reports.render import render_report
    from reports.run_report import is_run_dir, render_run_report

    if not args.dir.is_dir():
        raise ConfigError(f"report: {args.dir} is not a folder (a suite's --out or a run's)")
    check_output_dir(args.dir, "report")
    one_run = is_run_dir(args.dir)
    if args.figures_to is not None:
        if one_run:
            raise ConfigError(f"figures-to: {args.dir} is one run's folder; the README's "
                              "figures come from a suite's (make bench: reports/out)")  # fmt: skip
        check_output_dir(args.figures_to, "figures-to")
    md, html = (render_run_report if one_run else render_report)(args.dir)
    print(f"wrote {md} and {html}", file=sys.stderr)
    if args.figures_to is not None:
        made = [args.dir / "figures" / name for name in README_FIGURES]
        missing = [p.name for p in made if not p.is_file()]
        if missing:
            raise ConfigError(f"figures-to: the report of {args.dir} has no {', '.join(missing)} "
                              "(the headline needs a reference solver's runs, Fig. 1 the "
                              "scenario paper)")  # fmt: skip
        args.figures_to.mkdir(parents=True, exist_ok=True)
        for path in made:
            shutil.copyfile(path, args.figures_to / path.name)
        print(f"copied {', '.join(README_FIGURES)} to {args.figures_to}", file=sys.stderr)
    return 0


def _cmd_scenario(args: argparse.Namespace) -> int:
    from formulations.scenario import scenario_to_toml

    sys.stdout.write(scenario_to_toml(load_scenario(args.scenario)))
    return 0


def _solver_spec(solver: str, qp_solver: str | None) -> tuple[str, dict[str, Any]]:
    """``--solver NAME`` or ``NAME[key=value,...]`` and ``--qp-solver``, validated: the
    name, every option and the backend (an error for a solver that solves no QP)."""
    from benchmarks.harness.suite_config import parse_solver

    name, options = parse_solver(solver, "--solver")
    if qp_solver is not None:
        backend = check_solver_name(name).check_qp_backend(qp_solver)
        if "qp_solver" in options:
            raise ConfigError("qp-solver: given twice (in --solver and --qp-solver)")
        options = check_solver_options(name, {**options, "qp_solver": backend})
    return name, options


def _cmd_run(args: argparse.Namespace) -> int:
    if args.deadline is not None and not args.deadline > 0:
        raise ConfigError(f"deadline: must be a positive number of ms, got {args.deadline:g}")
    name, options = _solver_spec(args.solver, args.qp_solver)
    params = resolve_policy_options(
        args.policy, {p: getattr(args, p) for p in POLICY_PARAMETERS},
        name=lambda o: f"--{o}", policy=f"--policy {args.policy}",
    )  # fmt: skip
    case = CaseConfig(solver=name, policy=args.policy, scenario=args.scenario,
                      steps=args.steps, solver_options=options, alpha=params.get("alpha"),
                      beta=params.get("beta"), eps=params.get("eps"),
                      slack=params.get("slack"), deadline_ms=args.deadline)  # fmt: skip
    check_output_dir(args.out)
    _warn_if_on_the_path([case])
    print(f"running {case.label()} ...", file=sys.stderr)
    try:
        summary, steps, _ = run_case(case)
    except ConfigError:
        raise
    except Exception as exc:  # the run itself raised (a solver's set-up, a backend)
        print(f"error: the run raised {type(exc).__name__}: {str(exc).splitlines()[0]}",
              file=sys.stderr)  # fmt: skip
        return 1
    write_json(args.out / "summary.json", summary)
    write_csv(args.out / "steps.csv", steps)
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
        raise ConfigError(f"states: file not found: {path}")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"states: {path} is not valid JSON: {exc}") from None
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


def _cmd_solve(args: argparse.Namespace) -> int:
    FixedWeight(args.alpha)  # validates alpha in (0, 1)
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


def _pareto_state(args: argparse.Namespace) -> np.ndarray | None:
    """The state of ``--state`` or ``--run DIR --step K``; None for the scenario's initial."""
    if args.step is not None and args.run is None:
        raise ConfigError("--step: applies only with --run DIR (the instant of that run)")
    if args.state is not None:
        try:
            values = [float(v) for v in args.state.split(",")]
        except ValueError:
            raise ConfigError(f"state: expected {NX} comma-separated numbers, got "
                              f"{args.state!r}") from None  # fmt: skip
        if len(values) != NX or not all(math.isfinite(v) for v in values):
            raise ConfigError(f"state: expected {NX} finite numbers, got {args.state!r}")
        return np.array(values)
    if args.run is not None:
        import pandas as pd

        path = args.run / "steps.csv"
        if not path.is_file():
            raise ConfigError(f"run: {path} not found (a folder written by `run`)")
        steps = pd.read_csv(path)
        step = 0 if args.step is None else args.step
        if not 0 <= step < len(steps):
            raise ConfigError(f"step: {path} has steps 0..{len(steps) - 1}, got {step}")
        row: np.ndarray = steps.loc[step, ["x", "y", "psi", "u", "v", "r", "s"]].to_numpy(float)
        return row
    return None


def _cmd_pareto(args: argparse.Namespace) -> int:
    from benchmarks.harness.suite_config import parse_solver, split_specs
    from benchmarks.studies.pareto import monotonicity_breaks, pareto_study
    from reports.figures import pareto_figure

    names = split_specs(args.solvers)
    if not names:
        raise ConfigError("--solvers: give at least one solver")
    specs = [parse_solver(n, "--solvers") for n in names]  # validates every spec before any setup
    if args.points < 2:
        raise ConfigError(f"points: need at least 2, got {args.points}")
    scenario = load_scenario(args.scenario)
    state = _pareto_state(args)
    check_output_dir(args.out)
    problem = build_problem(scenario)
    solvers = {n: make_solver(name, problem, **opts)
               for n, (name, opts) in zip(names, specs, strict=True)}  # fmt: skip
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


def _cmd_limit(args: argparse.Namespace) -> int:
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


STUDY_COMMANDS = {s.name: s.command.main for s in studies() if s.command is not None}
"""The sub-commands the studies declare."""

COMMANDS = {"run": _cmd_run, "pareto": _cmd_pareto, "limit": _cmd_limit, "solve": _cmd_solve,
            "suite": _cmd_suite, "report": _cmd_report, "perf-check": _cmd_perf_check,
            "horizon": _cmd_horizon, "scenario": _cmd_scenario, "export": _cmd_export,
            "bench": _cmd_bench, "compile-ahead": _cmd_compile_ahead, **STUDY_COMMANDS,
            "parity": cmd_parity,
            **CHECK_COMMANDS, **INFO_COMMANDS}  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the command; bad input -> one line on stderr, exit 2."""
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except (ConfigError, StoreError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # a write that the up-front checks could not foresee
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as exc:  # work that could not be done (a measurement, a build)
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
