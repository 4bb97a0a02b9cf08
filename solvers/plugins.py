"""Solvers from outside the suite: ``package.module:ClassName`` or ``path/to/file.py:ClassName``.

A plugin is a class that implements the :class:`solvers.base.Solver` protocol. It is named
by where it lives, never registered: a module importable from ``PYTHONPATH`` (the
repository root is on it when the suite runs), or a Python file (a relative path is taken
from the current directory; in a suite config, from the config's folder first, as scenario
files are). Every problem becomes a :class:`ConfigError` of one line.

Optional class attributes declare what the solver promises, as the registry's
:class:`solvers.registry.SolverSpec` fields do for registered solvers:

``contract``
    ``"converged"`` (default), ``"barrier"`` or ``"real-time"`` (see
    :mod:`benchmarks.studies.solver_contracts`).
``accuracy_option``, ``accuracy_sweep``
    The constructor keyword of its accuracy knob and the values to sweep, loosest first
    (see :mod:`benchmarks.studies.precision`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import inspect
import re
import sys
from functools import cache
from pathlib import Path
from typing import Any

from formulations.errors import ConfigError, did_you_mean

PROTOCOL_METHODS = ("setup", "solve", "reset", "settings")
"""The callables of :class:`solvers.base.Solver`; ``name`` is checked on the instance."""
CALLED_METHODS = (*PROTOCOL_METHODS, "start_at")
"""The methods the suite calls on a solver (``start_at``: :class:`solvers.base.StartsAtState`)."""
_LOADED: list[type] = []
"""The plugin classes :func:`load_plugin` has returned in this process."""
SOLVE_ARGUMENTS = ("xi0", "alpha", "warm_start", "shift")

_CLASS = re.compile(r"^[A-Za-z_]\w*$")
_MODULE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


def is_plugin(target: str) -> bool:
    """True for ``module:Class`` and ``file.py:Class``; registered names hold no colon."""
    return ":" in target


def split_target(target: str) -> tuple[str, str]:
    """``("package.module" or "path/file.py", "ClassName")``, validated in form only."""
    where, _, cls = target.rpartition(":")
    if not _CLASS.match(cls) or not where:
        raise ConfigError(f"solver: {target!r}: expected package.module:ClassName or "
                          "path/to/file.py:ClassName")  # fmt: skip
    if not where.endswith(".py") and not _MODULE.match(where):
        raise ConfigError(f"solver: {target!r}: {where!r} is neither a module name nor a .py file")
    return where, cls


def _module_from_file(path: Path) -> Any:
    """Import the file under a private module name (one per file; registered in
    ``sys.modules`` so that dataclasses and pickling find it)."""
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:12]
    stem = re.sub(r"\W", "_", path.stem)
    name = f"_mompc_plugin_{stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"solver: cannot load {str(path)!r} as Python")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def _import(where: str, target: str) -> Any:
    try:
        if where.endswith(".py"):
            path = Path(where).resolve()
            if not path.is_file():
                raise ConfigError(f"solver: {target!r}: file not found: {where}")
            return _module_from_file(path)
        return importlib.import_module(where)
    except ConfigError:
        raise
    except Exception as exc:  # whatever the plugin's import raises: one line
        first = str(exc).splitlines()[0] if str(exc) else ""
        raise ConfigError(f"solver: {target!r} does not import: {type(exc).__name__}: "
                          f"{first}") from None  # fmt: skip


def protocol_gaps(cls: type) -> list[str]:
    """What ``cls`` lacks of the Solver protocol (methods, and ``solve``'s arguments)."""
    missing = [m for m in PROTOCOL_METHODS if not callable(getattr(cls, m, None))]
    if "solve" not in missing:
        try:
            params = inspect.signature(cls.solve).parameters  # type: ignore[attr-defined]
        except (TypeError, ValueError):
            return missing
        names = [p for p in params if p != "self"]
        takes_all = any(p.kind is p.VAR_KEYWORD for p in params.values())
        if not takes_all and names[: len(SOLVE_ARGUMENTS)] != list(SOLVE_ARGUMENTS):
            missing.append(f"solve({', '.join(SOLVE_ARGUMENTS)})")
    return missing


@cache
def load_plugin(target: str) -> type:
    """The class named by ``target``, checked against the Solver protocol."""
    where, name = split_target(target)
    module = _import(where, target)
    cls = getattr(module, name, None)
    if not isinstance(cls, type):
        classes = [
            k
            for k, v in vars(module).items()
            if isinstance(v, type) and callable(getattr(v, "solve", None))
        ]
        raise ConfigError(f"solver: {target!r}: {where} has no class {name!r}"
                          f"{did_you_mean(name, classes)}")  # fmt: skip
    gaps = protocol_gaps(cls)
    if gaps:
        raise ConfigError(f"solver: {target!r} does not implement the Solver protocol "
                          f"(solvers.base): missing {', '.join(gaps)}")  # fmt: skip
    _LOADED.append(cls)
    return cls


def _shown(filename: str) -> str:
    """``filename`` relative to the current directory when it lies inside it."""
    path = Path(filename)
    try:
        return str(path.resolve().relative_to(Path.cwd()))
    except ValueError:
        return filename


def raised_where(exc: BaseException) -> str:
    """Where in a plugin ``exc`` was raised, from its traceback: ``in the plugin's
    settings(), raised at mine/wrapped.py line 12`` (the outermost plugin method of
    :data:`CALLED_METHODS` on the traceback, the line where it was raised), or, when code
    the plugin called raised it, ``..., from its call at mine/wrapped.py line 15`` (the
    plugin file's last line on the traceback); "" when no plugin method is on it."""
    method, plugin_file = "", ""
    tb = exc.__traceback__
    last = in_plugin = None
    while tb is not None:
        code = tb.tb_frame.f_code
        owner = tb.tb_frame.f_locals.get("self") if code.co_name in CALLED_METHODS else None
        if not method and owner is not None and isinstance(owner, tuple(_LOADED)):
            method, plugin_file = code.co_name, code.co_filename
        if method and code.co_filename == plugin_file:
            in_plugin = tb
        last = tb
        tb = tb.tb_next
    if not method or last is None or in_plugin is None:
        return ""
    how = "raised at" if in_plugin is last else "from its call at"
    return (f"in the plugin's {method}(), {how} {_shown(plugin_file)} "
            f"line {in_plugin.tb_lineno}")  # fmt: skip


def exception_line(exc: BaseException) -> str:
    """One line for an exception a run raised: ``Type: first line of its message``, then,
    when a plugin's method raised it, where (:func:`raised_where`) in parentheses."""
    text = f"{type(exc).__name__}: {exc}".splitlines()[0]
    where = raised_where(exc)
    return f"{text} ({where})" if where else text


def source_digest(cls: type) -> str:
    """sha256 (16 hex digits) of the file that defines ``cls`` ("" if it has none): part
    of a run's identity, so that editing a plugin invalidates its stored results."""
    try:
        source = inspect.getsourcefile(cls)
    except TypeError:
        return ""
    if source is None or not Path(source).is_file():
        return ""
    return hashlib.sha256(Path(source).read_bytes()).hexdigest()[:16]


def constructor_options(cls: type) -> set[str] | None:
    """The keywords ``cls(...)`` takes (None: any, it has ``**kwargs``). Dataclass fields
    starting with ``_`` are private and never options."""
    if dataclasses.is_dataclass(cls):
        return {f.name for f in dataclasses.fields(cls) if f.init and not f.name.startswith("_")}
    try:
        params = inspect.signature(cls).parameters
    except (TypeError, ValueError):
        return set()
    if any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return None
    return {n for n, p in params.items() if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}


def check_instance(solver: Any, target: str) -> None:
    """The instance part of the protocol: a ``name`` that is a string."""
    if not isinstance(getattr(solver, "name", None), str):
        raise ConfigError(f"solver: {target!r} does not implement the Solver protocol "
                          "(solvers.base): its instances have no str attribute 'name'")  # fmt: skip
