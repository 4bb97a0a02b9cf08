"""Command line of the suite: ``python -m benchmarks COMMAND ...`` (docs/cli.md).

Every command checks all its inputs and its output location before any work; every bad
input ends in one line ``error: ...`` on stderr and exit status 2. An option that does not
apply (``--beta`` with ``--policy fixed``, ``--step`` without ``--run``) is an error too.
``python -m benchmarks COMMAND --help`` lists a command's options with examples.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from benchmarks.cli.checks import CHECK_COMMANDS, add_check_parsers
from benchmarks.cli.common import Parser, as_typed, positive_int, spec_help
from benchmarks.cli.examples import EXAMPLES, command
from benchmarks.cli.info import INFO_COMMANDS, add_info_parsers
from benchmarks.cli.parity_command import add_parity_parser, cmd_parity
from benchmarks.cli.parsers import (
    add_bench_parsers,
    add_perf_parser,
    add_run_parsers,
    add_study_parsers,
)
from benchmarks.cli.run_commands import (
    cmd_export,
    cmd_report,
    cmd_run,
    cmd_scenario,
    cmd_solve,
    cmd_suite,
)
from benchmarks.cli.study_commands import (
    cmd_bench,
    cmd_compile_ahead,
    cmd_horizon,
    cmd_limit,
    cmd_pareto,
    cmd_perf_check,
)
from benchmarks.exit_codes import EXIT_FAILED, EXIT_USAGE
from benchmarks.harness.store import StoreError
from benchmarks.studies.registry import studies
from formulations.errors import ConfigError


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="python -m benchmarks", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    add_run_parsers(sub)
    add_study_parsers(sub)
    add_bench_parsers(sub)
    add_check_parsers(lambda name, text: command(sub, name, text), spec_help(), positive_int)
    for study in studies():  # the studies' own sub-commands
        if study.command is not None:
            EXAMPLES[study.name] = study.command.examples
            study.command.add_arguments(command(sub, study.name, study.command.help))
    add_parity_parser(lambda name, text: command(sub, name, text), positive_int)
    add_info_parsers(lambda name, text: command(sub, name, text), positive_int)
    add_perf_parser(sub)
    return parser


def command_parser(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    """The sub-command ``name``'s parser of :func:`build_parser`'s ``parser``."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    found: argparse.ArgumentParser = sub.choices[name]
    return found


STUDY_COMMANDS = {s.name: s.command.main for s in studies() if s.command is not None}
"""The sub-commands the studies declare."""

COMMANDS = {"run": cmd_run, "pareto": cmd_pareto, "limit": cmd_limit, "solve": cmd_solve,
            "suite": cmd_suite, "report": cmd_report, "perf-check": cmd_perf_check,
            "horizon": cmd_horizon, "scenario": cmd_scenario, "export": cmd_export,
            "bench": cmd_bench, "compile-ahead": cmd_compile_ahead, **STUDY_COMMANDS,
            "parity": cmd_parity,
            **CHECK_COMMANDS, **INFO_COMMANDS}  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the command; bad input -> one line on stderr, exit 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    typed = sys.argv[1:] if argv is None else list(argv)

    def named(exc: Exception) -> str:  # the option as typed (benchmarks.cli.common)
        return as_typed(str(exc), command_parser(parser, args.command), typed)

    try:
        return COMMANDS[args.command](args)
    except (ConfigError, StoreError) as exc:
        print(f"error: {named(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # a write that the up-front checks could not foresee
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as exc:  # work that could not be done (a measurement, a build)
        print(f"error: {named(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
