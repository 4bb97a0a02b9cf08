"""Registry of solvers by stable name; availability is checked without importing backends.

Wherever a registered name is accepted, so is a plugin (``package.module:ClassName`` or
``path/to/file.py:ClassName``, see :mod:`solvers.plugins`): :func:`check_solver_name` and
:func:`make_solver` take both.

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
from solvers import plugins
from solvers.base import Solver

CONTRACTS = ("converged", "barrier", "real-time")
"""What one cold ``solve`` promises (the tolerance classes of
:mod:`benchmarks.studies.contracts`)."""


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
    qp_backend_names : str or None
        ``"module:function"`` that lists the QP backends this machine has for the solver, as
        ``(name, what it reads and takes)`` pairs, the default first (``solvers`` prints
        them).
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
    exportable : bool
        The solver's controller step can be exported as a standalone C library
        (``python -m benchmarks export``): its class implements
        :class:`solvers.exportable.ExportableSolver`.

    ``contract`` is what one cold solve promises, judged by ``conformance``: ``converged``
    (the constrained optimum to a tight tolerance), ``barrier`` (the optimum of a
    log-barrier problem: a bias of about ``gamma`` per active bound, ``gamma`` read from
    ``settings()["gamma"]``) or ``real-time`` (a fixed budget per sampling instant: judged
    on feasibility and in closed loop, not on the open-loop optimum).
    ``accuracy_option`` is the constructor keyword of the solver's accuracy knob and
    ``accuracy_sweep`` its values for ``precision``, loosest first (a dict entry sets
    several keywords at once, e.g. the barrier weight with a step tolerance to match).
    ``nonconformance`` declares, with the measured reason, that the solver is known not
    to conform ("": it conforms). ``failure_reason`` is the measured reason for the failed
    solves its method explains, which the report prints where such failures occur ("":
    none declared). ``counters`` maps a summary column to the per-step ``info`` key whose
    sum over a run the harness stores there (a count the solver reports, e.g. its stalled
    steps). ``plugin_source`` is set for plugins only (a digest of their file, part of a
    run's identity).
    """

    name: str
    module: str
    cls: str
    requires: tuple[str, ...]
    description: str
    options: dict[str, Any] = field(default_factory=dict)
    peer: bool = False
    qp_backends: str | None = None
    qp_backend_names: str | None = None
    speed_target_ms: float | None = None
    reference: bool = False
    family: str = ""
    realtime: bool = False
    exportable: bool = False
    contract: str = "converged"
    accuracy_option: str | None = None
    accuracy_sweep: tuple[float | dict[str, float], ...] = ()
    nonconformance: str = ""
    failure_reason: str = ""
    counters: dict[str, str] = field(default_factory=dict)
    plugin_source: str = ""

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

    def qp_backend_choices(self) -> list[tuple[str, str]]:
        """The QP backends of ``qp_backend_names`` with what each reads and takes (empty for
        a solver that declares none)."""
        if self.qp_backend_names is None:
            return []
        module, function = self.qp_backend_names.split(":")
        listed: list[tuple[str, str]] = getattr(importlib.import_module(module), function)()
        return listed

    @property
    def plugin(self) -> bool:
        """True for a solver named by where it lives (``module:Class``, ``file.py:Class``)."""
        return plugins.is_plugin(self.name)

    def accuracy_points(self) -> list[dict[str, float]]:
        """``accuracy_sweep`` as constructor options, one dict per point."""
        if self.accuracy_option is None:
            return []
        return [dict(v) if isinstance(v, dict) else {self.accuracy_option: float(v)}
                for v in self.accuracy_sweep]  # fmt: skip


REGISTRY: dict[str, SolverSpec] = {}
SQP_BACKENDS = "solvers.sqp.backends:check_backend_name"
SQP_BACKEND_NAMES = "solvers.sqp.backends:describe_backends"

BARRIER_SWEEP: tuple[float | dict[str, float], ...] = tuple(
    {"gamma": g, "step_tol": s} for g, s in ((1e-1, 1e-6), (1e-2, 1e-7), (1e-3, 1e-8),
                                             (1e-4, 1e-9), (1e-5, 1e-10))
)  # fmt: skip
"""The barrier weight sets the error floor (about gamma per active bound); the Newton step
tolerance follows it down so that convergence never hides the bias."""
KKT_SWEEP: tuple[float | dict[str, float], ...] = (1e-2, 1e-4, 1e-6, 1e-8, 1e-10)


SQP_GN_FAILURES = (
    "the Gauss-Newton Hessian ignores the dynamics' curvature weighted by the multipliers "
    "(which carry the 1e5 position weights), so the SQP converges linearly: measured on "
    "paper, alpha = 0.5, the KKT residual contracts by 0.94-0.97 per iteration at the "
    "solves that fail, about 270 iterations from 1e-2 to the 1e-8 tolerance against the "
    "cap of 100 (45 of 200 solves at the cap, KKT residual there 6e-5 median); a method "
    "limit, not a defect (sqp with the exact Hessian needs 2-4). On vehicle-otter (no "
    "sway input; logistic beta = 1, 240 steps) OSQP adds to it: 90 of 240 solves fail and "
    "the loop converges only at 26.8 s; with qp=hpipm 7 fail (6 at the iteration cap, 1 "
    "numerical error) and it follows as sqp does (path RMS 18.6 mm against IPOPT's 18.1)"
)
PMP_FAILURES = (
    "measured over 440 Monte-Carlo runs from 3 m off the path, any heading (a larger "
    "sweep than make bench's): "
    "once the exact and the Gauss-Newton Newton matrices were both not positive "
    "definite at a far state and the shift reached its cap (circle-centre, residual "
    "1.6e3), once a Gauss-Newton phase of 285 steps met the 300-iteration cap (current, "
    "uncompensated); the shifted previous plan was applied and both runs went on"
)
SQP_RTI_FAILURES = (
    "the real-time iteration takes one full Gauss-Newton QP step per instant without "
    "globalisation; from the Monte-Carlo starts (3 m off, any heading) its first plans "
    "predict yaw rates beyond the Euler model's stability limit (3.8 rad/s), the QP's "
    "gradient reaches 1e9-1e20 and OSQP stops at its 4000-iteration cap or declares the "
    "scaled QP non-convex (measured on circle-centre, seed 2 of the robustness sweep; the "
    "1-2 failed solves of current, spline and turning-current at seed 1 were not "
    "examined); the shifted previous plan is applied. On vehicle-supply (logistic beta = "
    "1) OSQP ends 'solved inaccurate' at the 4000-iteration cap at step 2 of 20 (primal "
    "feasibility 0.25 at return), over its full 600 s 87 of 300 solves (the vehicles "
    "study); sqp, whose OSQP runs to its tolerance, has no failed solve there. On "
    "vehicle-otter (no sway input; "
    "logistic beta = 1) OSQP does not converge on the first QPs (835 to 8000 iterations, "
    "the cap reached): 20 of 240 solves fail, all in the first 5 s, and the loop settles "
    "at the path's start with v_s = 0 (mean surge -0.001 m/s); with qp=hpipm or "
    "qp=riccati every solve succeeds and it follows the path (path RMS 16.7 mm, speed RMS "
    "0.114 m/s; IPOPT 18.1 mm, 0.141 m/s; path RMS after convergence within 5 cm)"
)
CGMRES_STALLS = (
    "C/GMRES continues the input sequence instead of iterating to convergence; its "
    "instants count as stalls where the fraction-to-boundary rule cuts the update at "
    "an active bound (docs/solvers.md)"
)
"""The measured reasons for failed solves that the methods explain (``failure_reason``)."""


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
        accuracy_option="tol",
        accuracy_sweep=(1e-2, 1e-4, 1e-6, 1e-8, 1e-10),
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
        exportable=True,
        contract="barrier",
        failure_reason=PMP_FAILURES,
        accuracy_option="gamma",
        accuracy_sweep=BARRIER_SWEEP,
    )
)
register(
    SolverSpec(
        "pmp-rt",
        "solvers.pmp_barrier",
        "PmpNewtonSolver",
        ("casadi", "scipy"),
        "barrier PMP, real-time: one Newton step per sampling instant",
        # one step an instant: the plain shifted exact step, not the Gauss-Newton one nor the
        # lifted iteration (see PmpNewtonSolver.indefinite and .lifted)
        {"realtime": True, "max_iter": 1, "name": "pmp-rt", "indefinite": "shift", "lifted": False},
        speed_target_ms=0.2,
        family="barrier-pmp",
        realtime=True,
        exportable=True,
        contract="real-time",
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
        contract="barrier",  # a cold solve is the PMP's Newton solve
        failure_reason=CGMRES_STALLS,
        counters={"stalls": "stalled"},
        accuracy_option="gamma",
        accuracy_sweep=BARRIER_SWEEP,
    )
)
register(
    SolverSpec(
        "sqp",
        "solvers.sqp.solver",
        "SqpSolver",
        ("casadi", "osqp", "qpsolvers"),
        "SQP, multiple shooting, exact Hessian (sparsity-preserving convexification), OSQP",
        {"hessian": "exact"},
        qp_backends=SQP_BACKENDS,
        qp_backend_names=SQP_BACKEND_NAMES,
        speed_target_ms=0.8,
        family="sqp",
        accuracy_option="kkt_tol",
        accuracy_sweep=KKT_SWEEP,
    )
)
register(
    SolverSpec(
        "sqp-gn",
        "solvers.sqp.solver",
        "SqpSolver",
        ("casadi", "osqp", "qpsolvers"),
        "SQP, multiple shooting, Gauss-Newton Hessian, OSQP, l1 merit (converges linearly here)",
        {"hessian": "gauss-newton", "name": "sqp-gn"},
        qp_backends=SQP_BACKENDS,
        qp_backend_names=SQP_BACKEND_NAMES,
        family="sqp",
        accuracy_option="kkt_tol",
        accuracy_sweep=KKT_SWEEP,
        nonconformance="Gauss-Newton converges linearly here: 16 of the 80 certified cold "
        "solves of the Falcon stop at the 100-iteration limit, one off the optimum (cost "
        "2.5e-6 above); closed loop paper: 45 failed solves, mean surge 0.785 against 0.795 "
        "m/s; of the vehicles' 32, two of the Otter (fixed 0.5 k05, logistic 1 k00) end "
        "'failed' 0.40 and 0.03 (relative) above the certified cost",
        failure_reason=SQP_GN_FAILURES,
    )
)
register(SolverSpec(
    "sqp-rti", "solvers.sqp.solver", "SqpSolver", ("casadi", "osqp", "qpsolvers"),
    "Gauss-Newton SQP real-time iteration: one QP per sampling instant",
    {"rti": True, "hessian": "gauss-newton", "name": "sqp-rti", "reinit_defect": 1.0,
     "qp_max_iter": 4000},
    qp_backends=SQP_BACKENDS, qp_backend_names=SQP_BACKEND_NAMES, speed_target_ms=0.5,
    contract="real-time", family="sqp", realtime=True, failure_reason=SQP_RTI_FAILURES,
))  # fmt: skip


register(SolverSpec(
    "fatrop", "solvers.casadi_nlp", "FatropSolver", ("casadi",),
    "peer: CasADi/FATROP, structure-exploiting interior point on the stage-ordered NLP",
    peer=True, speed_target_ms=0.5, family="interior-point", accuracy_option="tol",
    accuracy_sweep=(1e-2, 1e-4, 1e-6, 1e-8, 1e-10),
))  # fmt: skip
register(SolverSpec(
    "casadi-sqp", "solvers.casadi_nlp", "CasadiSqpSolver", ("casadi",),
    "peer: CasADi's sqpmethod, exact Hessian, qrqp QPs (qp=qpoases, osqp, hpipm)",
    peer=True, qp_backends="solvers.casadi_nlp:check_casadi_qp",
    qp_backend_names="solvers.casadi_nlp:describe_casadi_qps", family="sqp",
    accuracy_option="tol_du",
    accuracy_sweep=(1e-2, 1e-4, 1e-6, 1e-8, 1e-10),
    nonconformance="from cold starts far from the optimum sqpmethod (exact, indefinite "
    "Hessian, no convexification) leaves the certified minimum: measured on 20 certified "
    "instances (one per class), paper-ff and current at alpha 0.99 end 'failed' with inputs "
    "4e3 ranges outside their bounds, alpha 0.5 5 % above the certified cost, and "
    "circle-centre 28 % above; warm-started in closed loop it matches IPOPT (0 failures); "
    "on vehicle-otter (no sway input, logistic beta = 1) 26 of 240 warm-started solves "
    "fail (19 at the iteration cap, 7 'failed', the first at 2.5 s) and the loop "
    "converges at 54.8 s against IPOPT's 2.5 s; on vehicle-supply every solve fails "
    "(1500 of 1500 over the five weightings, Search_Direction_Becomes_Too_Small from the "
    "cold start half a ship length off the path, and the loop never gets moving: mean surge "
    "about 0 m/s over the second half); of the vehicles' 32 certified instances 20 fail: 17 "
    "'failed' or at the iteration cap with inputs outside their bounds (5 of the supply "
    "ship's 16, 12 of the Otter's), 2 of the Otter's at the cap off the optimum, and at "
    "vehicle-otter/logistic 1/k00 'success' at a saddle point (reduced Hessian eigenvalue "
    "-6.2e4, cost 16 % above the certified minimum)",
    failure_reason="on vehicle-supply every solve fails (1500 of 1500 over the five "
    "weightings of the vehicles study): from the cold start half a ship length off the "
    "path sqpmethod ends Search_Direction_Becomes_Too_Small, and each later warm start is "
    "the shifted failed plan",
))  # fmt: skip
register(SolverSpec(
    "acados-rti", "solvers.acados_ocp", "AcadosSolver", ("casadi", "acados_template"),
    "peer: acados SQP-RTI, Gauss-Newton (NONLINEAR_LS), partial condensing HPIPM",
    {"rti": True, "hessian": "gauss-newton", "name": "acados-rti"},
    peer=True, family="sqp", realtime=True, contract="real-time",
    failure_reason="measured on circle-centre (logistic beta = 1, 200 steps): HPIPM fails "
    "the Gauss-Newton QPs of steps 7-9 of the transient (acados status 4; no "
    "globalisation in a real-time iteration); the shifted previous plan is applied",
))  # fmt: skip
register(SolverSpec(
    "acados-sqp", "solvers.acados_ocp", "AcadosSolver", ("casadi", "acados_template"),
    "peer: acados SQP, exact Hessian (qpOASES on the condensed QP up to N = 10, HPIPM beyond); "
    "cold and failed solves start with PROJECT",
    {"hessian": "exact", "name": "acados-sqp"},
    peer=True, family="sqp", accuracy_option="tol",
    accuracy_sweep=(1e-2, 1e-4, 1e-6, 1e-8, 1e-10),
    failure_reason="measured on circle-centre (logistic beta = 1, 200 steps): at steps 1 "
    "and 13 the exact Hessian's QP fails on qpOASES and the PROJECT fallback stops at its "
    "100-iteration cap (it converges linearly); the shifted previous plan is applied",
    nonconformance="measured on the certified set's cold starts: 1 of the 80 instances of "
    "the Falcon (circle-centre, fixed 0.99, k05, the vehicle 3 m off the path) fails, status "
    "failed, at a cost 3.1e-3 (relative) above the certified optimum: qpOASES on the "
    "condensed exact-Hessian QP fails there and the PROJECT first phase stops at its "
    "iteration cap; 2 of the supply ship's 16 (fixed 0.9 and 0.99, k40, the ship on the "
    "path; N = 20: HPIPM) fail at iteration 2, acados status 4 (the QP solver failed), "
    "returning zero thrusts (cost 2e5-9e5 relative above the optimum)",
))  # fmt: skip
register(SolverSpec(
    "dompc", "solvers.dompc", "DoMpcSolver", ("casadi", "do_mpc"),
    "peer: do-mpc's MPC (discrete Euler model, IPOPT) on the same problem",
    peer=True, family="interior-point",
    accuracy_option="tol", accuracy_sweep=(1e-2, 1e-4, 1e-6, 1e-8, 1e-10),
))  # fmt: skip


def plugin_spec(target: str) -> SolverSpec:
    """A spec for the plugin class named by ``target`` (imported and checked; its class
    attributes ``contract``, ``accuracy_option``, ``accuracy_sweep``, ``family`` and
    ``realtime`` as declared)."""
    cls = plugins.load_plugin(target)
    where, name = plugins.split_target(target)
    doc = (cls.__doc__ or "").strip().splitlines()
    contract = getattr(cls, "contract", "converged")
    if contract not in CONTRACTS:
        raise ConfigError(f"solver: {target!r}: contract must be one of "
                          f"{', '.join(CONTRACTS)}, got {contract!r}")  # fmt: skip
    option = getattr(cls, "accuracy_option", None)
    sweep = tuple(getattr(cls, "accuracy_sweep", ()))
    if option is not None and not isinstance(option, str):
        raise ConfigError(f"solver: {target!r}: accuracy_option must be a keyword name")
    return SolverSpec(target, where, name, (), doc[0] if doc else "plugin", contract=contract,
                      accuracy_option=option, accuracy_sweep=sweep,
                      family=str(getattr(cls, "family", "")),
                      realtime=bool(getattr(cls, "realtime", False)),
                      plugin_source=plugins.source_digest(cls))  # fmt: skip


def solver_class(spec: SolverSpec) -> type:
    """The class a spec names (registered or plugin), imported."""
    if spec.plugin:
        return plugins.load_plugin(spec.name)
    cls: type = getattr(importlib.import_module(spec.module), spec.cls)
    return cls


def check_solver_name(name: str) -> SolverSpec:
    """The spec of ``name`` (registered, or a plugin ``module:Class``/``file.py:Class``),
    or a ConfigError with a did-you-mean hint."""
    if plugins.is_plugin(name):
        return plugin_spec(name)
    if name not in REGISTRY:
        raise ConfigError(f"solver: unknown solver {name!r} (known: {', '.join(REGISTRY)})"
                          + did_you_mean(name, REGISTRY))  # fmt: skip
    spec = REGISTRY[name]
    if not spec.available():
        raise ConfigError(f"solver: {name!r} needs {', '.join(spec.requires)}, not installed")
    return spec


def check_options(spec: SolverSpec, options: dict[str, Any]) -> None:
    """A ConfigError naming the first of ``options`` that the solver's constructor does
    not take."""
    known = plugins.constructor_options(solver_class(spec))
    if known is None:
        return
    for key in options:
        if key not in known:
            raise ConfigError(f"solver: {spec.name!r} takes no option {key!r} "
                              f"(known: {', '.join(sorted(known)) or 'none'})")  # fmt: skip


def solver_instance(name: str, **options: Any) -> Any:
    """The solver ``name`` (registered, with its registered options, or a plugin) with the
    given options, not set up."""
    spec = check_solver_name(name)
    check_options(spec, options)
    if not spec.plugin:
        return solver_class(spec)(**{**spec.options, **options})
    try:
        solver = solver_class(spec)(**options)
    except (TypeError, ValueError) as exc:  # the plugin's own check of its options
        raise ConfigError(f"solver: {name!r} rejects its options {options!r}: {exc}") from None
    plugins.check_instance(solver, name)
    return solver


def make_solver(name: str, problem: Problem, **options: Any) -> Solver:
    """Instantiate and set up the solver ``name`` (registered, or a plugin; setup is not
    timed). Plugin authors may call it to wrap a registered solver."""
    from solvers.compiled import compiling_for

    solver: Solver = solver_instance(name, **options)
    with compiling_for(f"{name} on scenario {problem.scenario.name}"):
        solver.setup(problem)
    return solver


REPOSITORY = Path(__file__).resolve().parents[1]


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
    which runs its own checks (e.g. the SQP's QP backend). ``where`` prefixes messages."""
    spec = check_solver_name(name)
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
    if spec.plugin:  # its digest was taken when it was loaded
        return f"sha256:{spec.plugin_source}"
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
