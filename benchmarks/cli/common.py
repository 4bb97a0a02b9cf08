"""The command line's shared pieces: the one-line-error parser, argument types, and help
texts built from the registry and the policies' declarations."""

from __future__ import annotations

import argparse
import math
from typing import NoReturn

from benchmarks.exit_codes import EXIT_USAGE
from benchmarks.policies.kinds import PARAMETER_MEANING, POLICIES
from benchmarks.studies.contract import positive_int
from formulations.scenario import NAMED_SCENARIOS
from solvers.registry import REGISTRY

__all__ = ["EXIT_USAGE", "SCENARIO_HELP", "Parser", "finite_float", "option_help",
           "policy_help", "positive_float", "positive_int", "spec_help"]  # fmt: skip


def spec_help() -> str:
    return (f"a registered name ({', '.join(REGISTRY)}) or a plugin package.module:Class or "
            "path/file.py:Class, optionally with [key=value,...]")  # fmt: skip


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error message instead of usage + message."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"error: {message}\n")


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


SCENARIO_HELP = f"a named scenario ({', '.join(NAMED_SCENARIOS)}) or FILE.toml"


def option_help(option: str) -> str:
    """``--beta``'s help from the policies' declarations: what it is, who takes it."""
    uses = [f"required with --policy {kind}" if option in spec.required
            else f"taken by --policy {kind} (default {spec.defaults[option]:g})"
            for kind, spec in POLICIES.items() if option in spec.takes]  # fmt: skip
    return f"{PARAMETER_MEANING[option]}; {', '.join(uses)}; refused by the other policies"


def policy_help() -> str:
    takes = "; ".join(f"{kind}: {', '.join('--' + o for o in spec.takes) or 'no options'}"
                      for kind, spec in POLICIES.items())  # fmt: skip
    return f"weight policy (options it takes: {takes})"
