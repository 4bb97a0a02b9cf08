"""Registry of solvers by stable name; availability is checked without importing backends."""

from __future__ import annotations

import difflib
import importlib
import importlib.util
from dataclasses import dataclass, field
from typing import Any

from formulations.errors import ConfigError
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
        hint = difflib.get_close_matches(name, REGISTRY, n=1)
        extra = f"; did you mean {hint[0]!r}?" if hint else ""
        raise ConfigError(f"solver: unknown solver {name!r} (known: {', '.join(REGISTRY)}){extra}")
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
