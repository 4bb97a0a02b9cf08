"""Each command's examples: ``python -m benchmarks COMMAND --help`` ends with them."""

from __future__ import annotations

import argparse
from typing import Any

from benchmarks.cli.info import EXAMPLES as INFO_EXAMPLES
from benchmarks.cli.parity_command import EXAMPLES as PARITY_EXAMPLES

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
  # one run's report: its scores, scenario, settings and figures
  python -m benchmarks report out/ipopt-b1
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


def command(sub: Any, name: str, help_text: str) -> argparse.ArgumentParser:
    """A sub-command parser whose help ends with the command's examples."""
    parser: argparse.ArgumentParser = sub.add_parser(
        name, help=help_text, description=f"{help_text} (docs/cli.md)",
        epilog=EXAMPLES[name], formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    return parser
