"""Solver options checked against the annotations of the solver's constructor fields.

A solver class that is a dataclass declares its options as fields; a config's or the
command line's option is accepted when it names a public field and its value fits the
field's annotation (``bool``, ``int``, ``float``, ``str``, ``None``, ``Literal`` and unions
of them; other annotations are left to the solver's own checks).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, Literal, Union

from formulations.errors import ConfigError, did_you_mean
from solvers.registry import check_options, check_solver_name, solver_class


def _matches(hint: Any, value: Any) -> bool:
    """Whether ``value`` fits the annotation ``hint`` (types this checker does not know
    pass: the solver's own set-up has the last word on them)."""
    origin = typing.get_origin(hint)
    if origin is Literal:
        return value in typing.get_args(hint)
    if origin in (Union, types.UnionType):
        return any(_matches(arg, value) for arg in typing.get_args(hint))
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    return True


def describe_type(hint: Any) -> str:
    """An option's annotation as the messages and ``solvers`` show it."""
    if typing.get_origin(hint) is Literal:
        return "one of " + ", ".join(map(str, typing.get_args(hint)))
    if isinstance(hint, type):
        return "none" if hint is type(None) else hint.__name__
    if typing.get_origin(hint) in (Union, types.UnionType):
        return " or ".join(describe_type(arg) for arg in typing.get_args(hint))
    return str(hint)


def check_solver_options(name: str, options: dict[str, Any], where: str = "") -> dict[str, Any]:
    """``options`` checked against the constructor fields of solver ``name``: every key a
    public field (the registered name excepted), every value of the field's type (an int
    where a float is expected becomes a float). Then the solver is constructed (not set up),
    which runs its own checks (e.g. the SQP's QP backend). ``where`` prefixes messages:
    the config key or command-line option, then the reference's text (``--solver:
    'sqp[x=1]'``); an unknown solver name is reported under the key or option alone."""
    spec = check_solver_name(name, where.partition(": ")[0] or "solver")
    cls = solver_class(spec)
    if spec.plugin or not dataclasses.is_dataclass(cls):  # keywords only: its own checks
        check_options(spec, options)
        return dict(options)
    hints = typing.get_type_hints(cls)
    fields = sorted(f.name for f in dataclasses.fields(cls)
                    if not f.name.startswith("_") and f.name != "name")  # fmt: skip
    prefix = f"{where}: " if where else ""
    out: dict[str, Any] = {}
    for key, value in options.items():
        if key not in fields:
            raise ConfigError(
                f"{prefix}unknown option {key!r} for solver {name!r} "
                f"(known: {', '.join(fields)}){did_you_mean(key, fields)}"
            )
        if not _matches(hints[key], value):
            raise ConfigError(f"{prefix}option {key} of solver {name!r}: expected "
                              f"{describe_type(hints[key])}, got {value!r}")  # fmt: skip
        is_float = hints[key] is float and isinstance(value, int)
        out[key] = float(value) if is_float else value
    try:
        cls(**{**spec.options, **out})  # its own checks (values, backends)
    except ConfigError as exc:
        raise ConfigError(f"{prefix}{exc}") from None
    return out
