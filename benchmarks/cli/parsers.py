"""The sub-command parsers of the suite's own commands (the studies, checks, parity and
info commands add theirs from their modules)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from benchmarks.cli.common import (
    SCENARIO_HELP,
    finite_float,
    option_help,
    policy_help,
    positive_float,
    positive_int,
    spec_help,
)
from benchmarks.cli.examples import command
from benchmarks.policies.kinds import POLICY_KINDS, POLICY_PARAMETERS
from benchmarks.studies.horizon import STEPS
from benchmarks.studies.timing import PASSES
from formulations.scenario import MAX_HORIZON
from solvers.registry import REGISTRY, reference_solver
from solvers.sqp.backends import BACKENDS


def add_run_parsers(sub: Any) -> None:
    run = command(sub, "run", "one closed-loop run -> a one-run store (results.csv, "
                  "runs/HASH.parquet), summary.json, steps.csv")  # fmt: skip
    run.add_argument("--solver", required=True, help=spec_help())
    run.add_argument("--policy", required=True, choices=list(POLICY_KINDS), help=policy_help())
    for option in POLICY_PARAMETERS:
        run.add_argument(f"--{option}", type=finite_float, default=None,
                         help=option_help(option))  # fmt: skip
    run.add_argument(
        "--qp-solver",
        default=None,
        help=f"SQP only: {', '.join(BACKENDS)} (default: osqp) or a qpsolvers backend",
    )
    run.add_argument("--scenario", default="paper", help=SCENARIO_HELP)
    run.add_argument("--steps", type=positive_int, default=None,
                     help="sampling periods (default: the scenario's T / dt)")  # fmt: skip
    run.add_argument("--deadline", type=finite_float, default=None, metavar="MS",
                     help="deadline mode: each decision within MS ms (default: the "
                          "scenario's deadline_ms, off)")  # fmt: skip
    run.add_argument("--out", required=True, type=Path, help="a folder")
    run.add_argument("--traceback", action="store_true",
                     help="when the run raises, its traceback before the error")  # fmt: skip

    solve = command(sub, "solve", "open-loop solves from given states -> OUT.json")
    solve.add_argument("--solver", required=True, help=spec_help())
    solve.add_argument("--alpha", type=finite_float, required=True)
    solve.add_argument("--qp-solver", default=None, help="SQP only: the QP backend")
    solve.add_argument("--scenario", default="paper", help=SCENARIO_HELP)
    solve.add_argument("--states", required=True, type=Path, help="JSON {'states': [[7], ...]}")
    solve.add_argument("--out", required=True, type=Path, help="a JSON file")

    scenario = command(sub, "scenario", "print a scenario, every value resolved, as TOML")
    scenario.add_argument("scenario", help=SCENARIO_HELP)


def add_study_parsers(sub: Any) -> None:
    """pareto, limit, suite, report and horizon, in this order."""
    _add_pareto_limit(sub)
    _add_suite_report(sub)
    _add_horizon(sub)


def _add_pareto_limit(sub: Any) -> None:
    pareto = command(sub, "pareto", "Pareto front J1 against J2 at one state -> DIR")
    pareto.add_argument("--solvers", default=reference_solver(),
                        help="comma-separated specs, e.g. ipopt,pmp,sqp[qp=daqp]")  # fmt: skip
    pareto.add_argument("--scenario", default="paper", help=SCENARIO_HELP)
    where = pareto.add_mutually_exclusive_group()
    where.add_argument("--state", default=None, help="x,y,psi,u,v,r,s (default: the initial)")
    where.add_argument("--run", type=Path, default=None, help="a run folder (its steps.csv)")
    pareto.add_argument("--step", type=int, default=None,
                        help="with --run: the sampling instant (default 0)")  # fmt: skip
    pareto.add_argument("--points", type=positive_int, default=21)
    pareto.add_argument("--out", required=True, type=Path)

    limit = command(sub, "limit", "time-optimal reaching time per scenario -> DIR")
    limit.add_argument("--scenarios", default=None,
                       help="comma-separated (default: every named scenario)")  # fmt: skip
    limit.add_argument("--out", required=True, type=Path)


def _add_suite_report(sub: Any) -> None:
    suite = command(sub, "suite", "a study: solvers x weightings x scenarios -> DIR")
    suite.add_argument(
        "--config",
        default="default",
        help="default, quick, scenarios, vehicles, realtime, robustness, speed or FILE.toml",
    )
    where_run = suite.add_mutually_exclusive_group()
    where_run.add_argument(
        "--workers",
        type=positive_int,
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
    suite.add_argument("--run-timeout", type=positive_float, default=None, metavar="S",
                       help="a local run's wall-time limit, s (default: the config's "
                       "run_timeout_s, else 900 s + 30 x the run's simulated time)")  # fmt: skip
    suite.add_argument("--memory-limit", type=positive_float, default=None, metavar="MB",
                       help="a local run's memory limit (its process's resident set), MB "
                       "(default: the config's memory_limit_mb, else 4096)")  # fmt: skip
    suite.add_argument("--out", required=True, type=Path)

    report = command(sub, "report", "DIR/report.md and DIR/report.html from a suite's "
                            "folder or a run's")  # fmt: skip
    report.add_argument("dir", type=Path)
    report.add_argument("--figures-to", type=Path, metavar="DIR",
                        help="also copy the headline figure and Fig. 1 (scenario paper) "
                             "into DIR, e.g. docs/figures (a suite's folder only)")  # fmt: skip


def _add_horizon(sub: Any) -> None:
    horizon = command(sub, "horizon", "solve time against N -> DIR/horizon.csv")
    horizon.add_argument("--steps", type=positive_int, default=STEPS,
                         help=f"closed-loop steps per point (default {STEPS})")  # fmt: skip
    horizon.add_argument("--horizons", default=None,
                         help=f"comma-separated N, each at most {MAX_HORIZON} (default: "
                         "configs/studies/horizon.toml's, 10,20,40,80)")  # fmt: skip
    horizon.add_argument("--solvers", default=None,
                         help="comma-separated specs (default: the study's own list)")  # fmt: skip
    horizon.add_argument("--workers", type=positive_int, default=None,
                         help="local processes that compile the points first (default: the "
                         "number of cores)")  # fmt: skip
    horizon.add_argument("--passes", type=positive_int, default=PASSES,
                         help=f"timed passes (default {PASSES})")  # fmt: skip
    horizon.add_argument("--scenario", default="paper",
                         help="the named scenario run at each N (default paper)")  # fmt: skip
    horizon.add_argument("--out", required=True, type=Path)


def add_bench_parsers(sub: Any) -> None:
    """export, compile-ahead and bench, in this order."""
    export = command(sub, "export", "a solver's controller step as standalone C -> DIR")
    exportable = ", ".join(name for name, spec in REGISTRY.items() if spec.exportable)
    export.add_argument("--solver", required=True, help=f"an exportable solver: {exportable}")
    export.add_argument("--scenario", default="paper",
                        help="a named scenario or FILE.toml (library and driver)")  # fmt: skip
    export.add_argument("--beta", type=finite_float, default=1.0,
                        help="the driver's logistic slope")  # fmt: skip
    export.add_argument("--steps", type=positive_int, default=None,
                        help="the driver's sampling periods (default: T / dt)")  # fmt: skip
    export.add_argument("--measure", action="store_true",
                        help="also build and run it, run the Python-called solver on the same "
                        "case, write DIR/export_timing.json")  # fmt: skip
    export.add_argument("--out", required=True, type=Path, help="folder for the C sources")

    ahead = command(sub, "compile-ahead", "set up the solvers of studies of make bench, so "
                     "that their generated C is compiled into the cache")  # fmt: skip
    which = ahead.add_mutually_exclusive_group(required=True)
    which.add_argument("--only", metavar="STUDIES",
                       help="comma-separated names of the studies (see bench --list)")  # fmt: skip
    which.add_argument("--config", metavar="CONFIG",
                       help="a suite config (as suite --config takes): its solvers")  # fmt: skip

    bench = command(sub, "bench", "the studies of make bench (--full: of make bench-full), "
                     "then the report -> DIR")  # fmt: skip
    bench.add_argument("--since", type=finite_float, default=None,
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


def add_perf_parser(sub: Any) -> None:
    perf = command(sub, "perf-check", "gate the quick suite and micro-benchmarks")
    perf.add_argument("--solvers", default=None, help="comma-separated subset (default: all)")
    perf.add_argument("--no-micro", action="store_true", help="skip the micro-benchmarks")
    perf.add_argument("--update-baseline", action="store_true")
    perf.add_argument("--reason", default="", help="why the baseline changes (required)")
    perf.add_argument("--out", type=Path, default=None, help="keep the measurements here")
    perf.add_argument(
        "--calibration-scale",
        type=finite_float,
        default=1.0,
        help="multiply the calibration time (to simulate another machine; stored ratios)",
    )
    perf.add_argument("--reference", default=None,
                      help="commit to pair the timings with (default: the baseline's), or "
                      "'stored' for the baseline's stored ratios")  # fmt: skip
    perf.add_argument("--power", action="store_true",
                      help="run the gate's power study instead (slowdowns of 10-50 %% and "
                      "unchanged runs; about 2.5 min a run)")  # fmt: skip
    perf.add_argument("--runs", type=positive_int, default=10,
                      help="runs of the power study (default 10)")  # fmt: skip
    perf.add_argument("--factors", default="1.1,1.2,1.3,1.5",
                      help="the power study's slowdown factors, each > 1 (default "
                      "1.1,1.2,1.3,1.5)")  # fmt: skip
