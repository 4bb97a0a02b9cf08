"""Solver references: a solver by name with the options that make a variant.

A reference is written ``name[key=value,...]`` (``sqp[qp=daqp]``, ``pmp[max_iter=3]``) or,
for a plugin, ``package.module:Class[...]`` / ``path/file.py:Class[...]``. This module is
the one place that parses such a text, validates its options against the solver's
constructor, spells its label (short option names, sorted; a plugin by the name it
declares, :func:`solvers.registry.display_name`) and maps the short names of
:data:`OPTION_ALIASES` to the constructor fields they stand for, for the registered solvers
that take a QP backend only (a plugin's options are its own).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from formulations.errors import ConfigError
from solvers.option_types import check_solver_options

OPTION_ALIASES = {"qp": "qp_solver"}
"""Short option names (``sqp[qp=daqp]``) and the constructor field each stands for; labels
spell options the short way. They apply to the registered solvers that declare a QP backend
(``SolverSpec.qp_backends``), never to a plugin."""

_TEXT = re.compile(r"^([A-Za-z0-9_-]+|[^\[\]:]+:[A-Za-z_]\w*)(?:\[(.*)\])?$")
"""A registered name or a plugin ``where:Class``, then ``[key=value,...]``."""


def aliases(name: str) -> dict[str, str]:
    """The short option names solver ``name`` takes: :data:`OPTION_ALIASES` for a
    registered solver that declares a QP backend, none for the others and for plugins."""
    from solvers.registry import REGISTRY

    spec = REGISTRY.get(name)
    return OPTION_ALIASES if spec is not None and spec.qp_backends is not None else {}


def option_value(text: str) -> Any:
    """An option's value from its text: bool, none, int, float or the text itself."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    if low == "none":
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            continue
    return text


@dataclass(frozen=True)
class SolverRef:
    """A solver ``name`` (registered or plugin) with its constructor ``options`` (the long
    field names, ``qp_solver`` not ``qp``). Two references are equal when their names and
    options are; :attr:`label` is the spelling configs, run keys and tables use (a plugin
    under the name it declares, :func:`solvers.registry.display_name`)."""

    name: str
    options: Mapping[str, Any] = field(default_factory=dict)

    def __hash__(self) -> int:
        return hash(self.label)

    @property
    def label(self) -> str:
        """``sqp`` or, with options, ``sqp[qp=daqp]``: short names, sorted by them."""
        from solvers.registry import display_name

        name = display_name(self.name)
        if not self.options:
            return name
        short = {long: alias for alias, long in aliases(self.name).items()}
        items = sorted((short.get(k, k), v) for k, v in self.options.items())
        return f"{name}[{','.join(f'{k}={v}' for k, v in items)}]"

    def __str__(self) -> str:
        return self.label

    @classmethod
    def parse(cls, text: str, where: str = "solvers") -> SolverRef:
        """``"sqp[qp=daqp]"`` -> ``SolverRef("sqp", {"qp_solver": "daqp"})``, validated:
        every option a constructor field of the solver, of its type, and the solver
        constructible with them (its QP backend installed, ...); a plugin likewise.
        ``where``: what the errors name (the config key, or the command-line option)."""
        match = _TEXT.match(text.strip()) if isinstance(text, str) else None
        if match is None:
            raise ConfigError(f"{where}: malformed solver entry {text!r} (expected "
                              "name[key=value], package.module:Class[...] or "
                              "path/file.py:Class[...])")  # fmt: skip
        name, body = match.group(1), match.group(2)
        options: dict[str, Any] = {}
        short = aliases(name)
        for item in body.split(",") if body else []:
            key, sep, raw = item.partition("=")
            if not sep or not key.strip():
                raise ConfigError(f"{where}: {text!r}: malformed option {item.strip()!r} "
                                  "(expected key=value)")  # fmt: skip
            options[short.get(key.strip(), key.strip())] = option_value(raw.strip())
        return cls(name, check_solver_options(name, options, where=f"{where}: {text!r}"))


def name_of(label: str) -> str:
    """The solver name of a label or reference text (``sqp[qp=daqp]`` -> ``sqp``; a
    plugin's ``where:Class`` whole), nothing validated."""
    return label.strip().partition("[")[0]


def split_refs(text: str) -> list[str]:
    """A comma-separated list of solver references, commas inside ``[...]`` kept:
    ``"ipopt,sqp[qp=daqp,kkt_tol=1e-6]"`` -> ``["ipopt", "sqp[qp=daqp,kkt_tol=1e-6]"]``."""
    out, depth, current = [], 0, ""
    for char in text:
        depth += {"[": 1, "]": -1}.get(char, 0)
        if char == "," and depth == 0:
            out.append(current)
            current = ""
        else:
            current += char
    out.append(current)
    return [s.strip() for s in out if s.strip()]
