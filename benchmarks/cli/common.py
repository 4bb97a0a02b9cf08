"""The command line's shared pieces: the one-line-error parser, argument types, and help
texts built from the registry and the policies' declarations."""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Sequence
from typing import Any, NoReturn

from benchmarks.exit_codes import EXIT_USAGE
from benchmarks.policies.kinds import PARAMETER_MEANING, POLICIES
from benchmarks.studies.contract import positive_int
from formulations.errors import did_you_mean
from formulations.scenario import NAMED_SCENARIOS
from solvers.registry import REGISTRY

__all__ = ["EXIT_USAGE", "SCENARIO_HELP", "Parser", "as_typed", "finite_float", "option_help",
           "policy_help", "positive_float", "positive_int", "spec_help"]  # fmt: skip


def spec_help() -> str:
    return (f"a registered name ({', '.join(REGISTRY)}) or a plugin package.module:Class or "
            "path/file.py:Class, optionally with [key=value,...]")  # fmt: skip


ARGUMENT = re.compile(r"^argument ([^/:\s]+)(?:/[^:\s]+)*: ")
"""argparse's ``argument --policy: `` before a message about that argument."""


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error message instead of usage + message, naming the
    option as the help shows it (``--steps: ...``, as every other error about a value
    given on the command line does) and suggesting the closest of an option's choices."""

    def error(self, message: str) -> NoReturn:
        named = ARGUMENT.sub(r"\1: ", message)
        self.exit(EXIT_USAGE, f"error: {named}\n")

    def _check_value(self, action: argparse.Action, value: Any) -> None:
        if action.choices is not None and value not in action.choices:
            names = [str(c) for c in action.choices]
            hint = did_you_mean(value, names)
            message = f"invalid choice: {value!r} (choose from {', '.join(names)}){hint}"
            raise argparse.ArgumentError(action, message)


def as_typed(message: str, parser: argparse.ArgumentParser, argv: Sequence[str]) -> str:
    """``message`` (``field: what is wrong``) with its field named by the option that gave
    the value (``alpha: ...`` -> ``--alpha: ...``, ``qp_solver: ...`` -> ``--qp-solver:
    ...``): the option of ``parser`` whose name is the field, if ``argv`` gave it (by any
    of its names or an abbreviation), under its first name as the help shows it; any
    other message as it is (a key of a scenario file keeps its own name)."""
    field, sep, rest = message.partition(": ")
    key = field.lstrip("-").replace("-", "_")
    typed = [t.split("=", 1)[0] for t in argv if t.startswith("--") and len(t) > 2]
    for action in parser._actions if sep else []:
        options = [o for o in action.option_strings if o.startswith("--")]
        names = {action.dest, *(o[2:].replace("-", "_") for o in options)}
        if key in names and any(o.startswith(t) for o in options for t in typed):
            return f"{options[0]}: {rest}"
    return message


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
