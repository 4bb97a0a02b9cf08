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
    """Where a solver lives, what it needs and what it declares about itself.

    The harness, the command line and the report read these declarations; they never
    test a solver's name.

    Attributes
    ----------
    options : dict
        The constructor keywords that make this registered variant.
    peer : bool
        An outside method the suite's own solvers are measured against (the report's
        ratios "to the fastest peer"); False for the suite's own methods.
    qp_backends : str or None
        ``"module:function"`` that checks a QP backend name for the solver's ``qp_solver``
        option and returns it (raising ConfigError otherwise); None: the solver takes no QP
        backend.
    speed_target_ms : float or None
        The per-step median time (ms, paper scenario, N = 10, warm-started, one worker)
        the project holds this solver to; None: no target.
    reference : bool
        The solver whose closed loop the others are compared with for agreement (the
        report's "agreement with the reference"); one registered solver declares it.
    family : str
        The kind of method: ``"interior-point"``, ``"barrier-pmp"`` (the paper's
        Pontryagin method and its variants) or ``"sqp"``; the report groups and picks
        solvers by it, never by name.
    realtime : bool
        One iteration (one linearisation) per sampling instant, not solved to tolerance.
    """

    name: str
    module: str
    cls: str
    requires: tuple[str, ...]
    description: str
    options: dict[str, Any] = field(default_factory=dict)
    peer: bool = False
    qp_backends: str | None = None
    speed_target_ms: float | None = None
    reference: bool = False
    family: str = ""
    realtime: bool = False

    def available(self) -> bool:
        """True when every required package can be found (nothing is imported)."""
        return all(importlib.util.find_spec(pkg) is not None for pkg in self.requires)

    def check_qp_backend(self, backend: str) -> str:
        """``backend`` if this solver takes it as its ``qp_solver``, else a ConfigError."""
        if self.qp_backends is None:
            raise ConfigError(f"qp-solver: solver {self.name!r} solves no QP subproblem")
        module, function = self.qp_backends.split(":")
        checked: str = getattr(importlib.import_module(module), function)(backend)
        return checked


REGISTRY: dict[str, SolverSpec] = {}
SQP_BACKENDS = "solvers.qp_backends:check_backend_name"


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
        peer=True,
        speed_target_ms=4.0,
        reference=True,
        family="interior-point",
    )
)
register(
    SolverSpec(
        "pmp",
        "solvers.pmp_barrier",
        "PmpNewtonSolver",
        ("casadi", "scipy"),
        "barrier PMP (paper IV-A), Newton on H_w = 0 with the exact Jacobian, to tolerance",
        speed_target_ms=0.5,
        family="barrier-pmp",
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
        speed_target_ms=0.2,
        family="barrier-pmp",
        realtime=True,
    )
)
register(
    SolverSpec(
        "pmp-cgmres",
        "solvers.pmp_cgmres",
        "PmpCgmresSolver",
        ("casadi", "scipy"),
        "barrier PMP by Ohtsuka's continuation/GMRES (matrix-free, forward differences)",
        family="barrier-pmp",
        realtime=True,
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
        qp_backends=SQP_BACKENDS,
        speed_target_ms=1.5,
        family="sqp",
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
        qp_backends=SQP_BACKENDS,
        family="sqp",
    )
)
register(SolverSpec(
    "sqp-rti", "solvers.sqp_osqp", "SqpSolver", ("casadi", "osqp", "qpsolvers"),
    "Gauss-Newton SQP real-time iteration: one QP per sampling instant",
    {"rti": True, "hessian": "gauss-newton", "name": "sqp-rti", "reinit_defect": 1.0,
     "qp_max_iter": 4000},
    qp_backends=SQP_BACKENDS, speed_target_ms=0.5, family="sqp", realtime=True,
))  # fmt: skip


register(SolverSpec(
    "fatrop", "solvers.casadi_nlp", "FatropSolver", ("casadi",),
    "peer: CasADi/FATROP, structure-exploiting interior point on the stage-ordered NLP",
    peer=True, speed_target_ms=0.5, family="interior-point",
))  # fmt: skip
register(SolverSpec(
    "casadi-sqp", "solvers.casadi_nlp", "CasadiSqpSolver", ("casadi",),
    "peer: CasADi's sqpmethod, exact Hessian, qrqp QPs (qp=qpoases, osqp, hpipm)",
    peer=True, qp_backends="solvers.casadi_nlp:check_casadi_qp", family="sqp",
))  # fmt: skip
register(SolverSpec(
    "dompc", "solvers.dompc", "DoMpcSolver", ("casadi", "do_mpc"),
    "peer: do-mpc's MPC (discrete Euler model, IPOPT) on the same problem",
    peer=True, family="interior-point",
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
