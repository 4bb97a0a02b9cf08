"""What a solver takes, read from its own declarations: the options of its constructor
(dataclass fields: name, type, default), their units (the class attribute
``option_units``), what each means (the first sentence of its entry in the class
docstring's ``Parameters`` section) and, for a solver that solves QP subproblems, its QP
backends (``SolverSpec.qp_backend_names``). ``python -m benchmarks solvers`` prints these.

``option_units`` maps an option to its unit: a physical unit (``m, rad, m/s, rad/s``), a
count (``iterations``), ``dimensionless`` or ``-`` for options that are not quantities
(switches, names). Every int or float option of a registered solver declares one
(tests/test_solver_options.py).
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import typing
from dataclasses import dataclass
from typing import Any

from solvers.option_types import describe_type
from solvers.registry import SolverSpec, solver_class

NO_UNIT = "-"
"""The unit of an option that is not a quantity (a switch, a name) or declares none."""
_ENTRY = re.compile(r"^(\w+(?:\s*,\s*\w+)*)\s*:\s*(.*)$")


@dataclass(frozen=True)
class OptionInfo:
    """One constructor option: ``default`` is the class's, ``registered`` the value the
    registered variant sets instead (None: it keeps the default)."""

    name: str
    kind: str
    default: Any
    unit: str
    meaning: str
    registered: Any = None

    @property
    def value(self) -> Any:
        """What the variant runs with unless the user sets the option."""
        return self.default if self.registered is None else self.registered


def _parameter_entries(doc: str) -> dict[str, str]:
    """``name -> text`` of a numpy-style ``Parameters`` section (an entry ``a, b : type``
    gives both names its text)."""
    lines = inspect.cleandoc(doc).splitlines()
    try:
        start = next(i for i, line in enumerate(lines[:-1])
                     if line == "Parameters" and set(lines[i + 1]) == {"-"})  # fmt: skip
    except StopIteration:
        return {}
    entries: dict[str, list[str]] = {}
    names: list[str] = []
    for line in lines[start + 2 :]:
        if not line.strip():
            if names and entries[names[0]]:
                names = []  # a blank line after an entry's text: the section's end or a note
            continue
        match = _ENTRY.match(line) if not line.startswith(" ") else None
        if match:
            names = [n.strip() for n in match.group(1).split(",")]
            for name in names:
                entries[name] = []
        elif names and line.startswith(" "):
            entries[names[0]].append(line.strip())
            for name in names[1:]:
                entries[name] = entries[names[0]]
        else:
            break
    return {name: " ".join(text) for name, text in entries.items()}


MEANING_CHARS = 80
"""A meaning longer than this is cut at a word and ends in `...` (the docstring has all)."""


def _first_sentence(text: str) -> str:
    """The text up to its first ``.`` or ``;`` outside parentheses that ends a clause,
    without reST roles and double backticks, at most :data:`MEANING_CHARS` long."""
    text = re.sub(r":\w+:`~?([^`]+)`", r"\1", text).replace("``", "")
    depth = 0
    for i, char in enumerate(text):
        depth += {"(": 1, ")": -1}.get(char, 0)
        if depth == 0 and char in ".;" and (i + 1 == len(text) or text[i + 1] == " "):
            text = text[:i]
            break
    if len(text) > MEANING_CHARS:
        text = text[: MEANING_CHARS - 4].rsplit(" ", 1)[0] + " ..."
    return text


def _meanings(cls: type) -> dict[str, str]:
    """Each option's first sentence from the docstrings of ``cls`` and its bases (the
    class's own entry first)."""
    found: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        for name, text in _parameter_entries(klass.__doc__ or "").items():
            found[name] = _first_sentence(text)
    return found


def _units(cls: type) -> dict[str, str]:
    units: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        units.update(vars(klass).get("option_units", {}))
    return units


def solver_options(spec: SolverSpec) -> list[OptionInfo]:
    """The options of ``spec``'s class in declaration order, each with its default, the
    variant's registered value, unit and meaning. A class that is not a dataclass (a
    plugin taking keywords) gives its signature's keyword parameters."""
    cls = solver_class(spec)
    meanings, units = _meanings(cls), _units(cls)
    if dataclasses.is_dataclass(cls):
        hints = typing.get_type_hints(cls)
        params = [(f.name, describe_type(hints[f.name]), _field_default(f))
                  for f in dataclasses.fields(cls)
                  if f.init and not f.name.startswith("_") and f.name != "name"]  # fmt: skip
    else:
        signature = inspect.signature(cls)
        params = [(p.name, "any" if p.annotation is p.empty else str(p.annotation),
                   None if p.default is p.empty else p.default)
                  for p in signature.parameters.values()
                  if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]  # fmt: skip
    return [OptionInfo(name, kind, default, units.get(name, NO_UNIT), meanings.get(name, ""),
                       spec.options.get(name))
            for name, kind, default in params]  # fmt: skip


def _field_default(f: dataclasses.Field[Any]) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def text_default(value: Any) -> str:
    """A default as ``solvers`` prints it: ``none``, a float in ``%g``, else ``str``."""
    return "none" if value is None else f"{value:g}" if isinstance(value, float) else str(value)


def undeclared_units(spec: SolverSpec) -> list[str]:
    """The int or float options of ``spec`` whose class declares no unit."""
    cls = solver_class(spec)
    units = _units(cls)
    return [o.name for o in solver_options(spec)
            if re.search(r"\b(int|float)\b", o.kind) and o.name not in units]  # fmt: skip
