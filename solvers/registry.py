"""Registry of solvers by stable name; availability is checked without importing backends.

Besides making solvers, the registry says what a solver *is* for the run hash
(:func:`solver_identity`): its spec, its resolved settings and, for code outside this
repository, a stamp of that code (:func:`solver_source_stamp`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.metadata
import importlib.util
import types
import typing
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, Literal, Union

from formulations.errors import ConfigError, did_you_mean
from formulations.problem import Problem
from solvers.base import Solver


@dataclass(frozen=True)
class SolverSpec:
    """Where a solver lives and what it needs.

    ``options`` are the constructor keywords that make this registered variant.
    """

    name: str
    module: str
    cls: str
    requires: tuple[str, ...]
    description: str
    options: dict[str, Any] = field(default_factory=dict)

    def available(self) -> bool:
        """True when every required package can be found (nothing is imported)."""
        return all(importlib.util.find_spec(pkg) is not None for pkg in self.requires)


REGISTRY: dict[str, SolverSpec] = {}


def register(spec: SolverSpec) -> None:
    """Add ``spec`` under its name (tests register test doubles this way)."""
    REGISTRY[spec.name] = spec


register(
    SolverSpec(
        "ipopt",
        "solvers.ipopt_casadi",
        "IpoptSolver",
        ("casadi",),
        "CasADi/IPOPT, multiple shooting over the Euler model, exact Hessian",
    )
)
register(
    SolverSpec(
        "pmp",
        "solvers.pmp_barrier",
        "PmpNewtonSolver",
        ("casadi", "scipy"),
        "barrier PMP (paper IV-A), Newton on H_w = 0 with the exact Jacobian, to tolerance",
    )
)
register(
    SolverSpec(
        "pmp-rt",
        "solvers.pmp_barrier",
        "PmpNewtonSolver",
        ("casadi", "scipy"),
        "barrier PMP, real-time: one Newton step per sampling instant",
        # one step an instant: the shifted exact step, not the Gauss-Newton one (see
        # PmpNewtonSolver.indefinite)
        {"realtime": True, "max_iter": 1, "name": "pmp-rt", "indefinite": "shift"},
    )
)
register(
    SolverSpec(
        "pmp-cgmres",
        "solvers.pmp_cgmres",
        "PmpCgmresSolver",
        ("casadi", "scipy"),
        "barrier PMP by Ohtsuka's continuation/GMRES (matrix-free, forward differences)",
    )
)
register(
    SolverSpec(
        "sqp",
        "solvers.sqp_osqp",
        "SqpSolver",
        ("casadi", "osqp", "qpsolvers"),
        "SQP, multiple shooting, exact Hessian (sparsity-preserving convexification), OSQP",
        {"hessian": "exact"},
    )
)
register(
    SolverSpec(
        "sqp-gn",
        "solvers.sqp_osqp",
        "SqpSolver",
        ("casadi", "osqp", "qpsolvers"),
        "SQP, multiple shooting, Gauss-Newton Hessian, OSQP, l1 merit (converges linearly here)",
        {"hessian": "gauss-newton", "name": "sqp-gn"},
    )
)
register(SolverSpec(
    "sqp-rti", "solvers.sqp_osqp", "SqpSolver", ("casadi", "osqp", "qpsolvers"),
    "Gauss-Newton SQP real-time iteration: one QP per sampling instant",
    {"rti": True, "hessian": "gauss-newton", "name": "sqp-rti", "reinit_defect": 1.0,
     "qp_max_iter": 4000},
))  # fmt: skip


register(SolverSpec(
    "dompc", "solvers.dompc", "DoMpcSolver", ("casadi", "do_mpc"),
    "peer: do-mpc's MPC (discrete Euler model, IPOPT) on the same problem",
))  # fmt: skip


def check_solver_name(name: str) -> SolverSpec:
    """The spec of ``name``, or a ConfigError with a did-you-mean hint."""
    if name not in REGISTRY:
        raise ConfigError(f"solver: unknown solver {name!r} (known: {', '.join(REGISTRY)})"
                          + did_you_mean(name, REGISTRY))  # fmt: skip
    spec = REGISTRY[name]
    if not spec.available():
        raise ConfigError(f"solver: {name!r} needs {', '.join(spec.requires)}, not installed")
    return spec


def make_solver(name: str, problem: Problem, **options: Any) -> Solver:
    """Instantiate and set up the registered solver ``name`` (setup is not timed)."""
    spec = check_solver_name(name)
    module = importlib.import_module(spec.module)
    solver: Solver = getattr(module, spec.cls)(**{**spec.options, **options})
    solver.setup(problem)
    return solver


REPOSITORY = Path(__file__).resolve().parents[1]


def solver_class(spec: SolverSpec) -> type[Any]:
    """The class that ``spec`` names (its module imported)."""
    cls: type[Any] = getattr(importlib.import_module(spec.module), spec.cls)
    return cls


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


def _describe(hint: Any) -> str:
    if typing.get_origin(hint) is Literal:
        return "one of " + ", ".join(map(str, typing.get_args(hint)))
    if isinstance(hint, type):
        return "none" if hint is type(None) else hint.__name__
    if typing.get_origin(hint) in (Union, types.UnionType):
        return " or ".join(_describe(arg) for arg in typing.get_args(hint))
    return str(hint)


def check_solver_options(name: str, options: dict[str, Any], where: str = "") -> dict[str, Any]:
    """``options`` checked against the constructor fields of solver ``name``: every key a
    public field (the registered name excepted), every value of the field's type (an int
    where a float is expected becomes a float). Then the solver is constructed (not set up),
    which runs its own checks (e.g. the SQP's QP backend). ``where`` prefixes messages."""
    spec = check_solver_name(name)
    cls = solver_class(spec)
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
                              f"{_describe(hints[key])}, got {value!r}")  # fmt: skip
        is_float = hints[key] is float and isinstance(value, int)
        out[key] = float(value) if is_float else value
    try:
        cls(**{**spec.options, **out})  # its own checks (values, backends)
    except ConfigError as exc:
        raise ConfigError(f"{prefix}{exc}") from None
    return out


@cache
def _distributions() -> dict[str, list[str]]:
    return dict(importlib.metadata.packages_distributions())


def solver_source_stamp(spec: SolverSpec) -> str:
    """What stamps a solver's code in the run hash beyond the repository's commit and diff.

    ``repository`` for a module inside this repository (the commit and the diff cover it);
    for a plugin module outside it, ``DIST VERSION`` when it belongs to an installed
    distribution, else ``sha256:...`` of its source file. The one place where plugin
    solvers (``module:Class`` specs) get their code into the hash.
    """
    found = importlib.util.find_spec(spec.module)
    origin = Path(found.origin).resolve() if found is not None and found.origin else None
    if origin is None or not origin.is_file():
        return "unknown"
    if origin.is_relative_to(REPOSITORY):
        return "repository"
    dists = _distributions().get(spec.module.split(".")[0])
    if dists:
        return f"{dists[0]} {importlib.metadata.version(dists[0])}"
    return "sha256:" + hashlib.sha256(origin.read_bytes()).hexdigest()


def solver_identity(name: str, options: dict[str, Any]) -> dict[str, Any]:
    """What decides solver ``name`` with ``options``, as plain data for the run hash: its
    spec, the options given, its resolved ``settings()`` (constructed, not set up) and the
    stamp of its code."""
    spec = check_solver_name(name)
    solver = solver_class(spec)(**{**spec.options, **options})
    return {"name": name, "module": spec.module, "class": spec.cls,
            "registered_options": spec.options, "options": options,
            "settings": solver.settings(), "source": solver_source_stamp(spec)}  # fmt: skip
