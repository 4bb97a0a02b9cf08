"""Registry of solvers by stable name; availability is checked without importing backends.

Wherever a registered name is accepted, so is a plugin (``package.module:ClassName`` or
``path/to/file.py:ClassName``, see :mod:`solvers.plugins`): :func:`check_solver_name` and
:func:`make_solver` take both. What each solver declares about its known failures is data
(:data:`DECLARED_FAILURES`); its options' types are checked by :mod:`solvers.option_types`
and its identity for the run hash is :mod:`solvers.provenance`'s.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, TypedDict

from formulations.errors import ConfigError, did_you_mean
from formulations.problem import Problem
from formulations.toml_files import read_toml
from solvers import plugins
from solvers.base import Solver

CONTRACTS = ("converged", "barrier", "real-time")
"""What one cold ``solve`` promises (the tolerance classes of
:mod:`benchmarks.studies.solver_contracts`)."""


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
    solves its method explains on any scenario, which the report prints where such
    failures occur ("": none declared); ``failure_reason_on`` the measured reasons that
    hold for one scenario each (by its name), printed only where that scenario's runs
    failed solves. ``counters`` maps a summary column to the per-step ``info`` key whose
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
    failure_reason_on: dict[str, str] = field(default_factory=dict)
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


DECLARED_FAILURES = Path(__file__).with_name("declared_failures.toml")
"""Each solver's declared ``failure_reason`` and ``nonconformance`` (data, by solver name)."""


class Declared(TypedDict, total=False):
    """A solver's entry of :data:`DECLARED_FAILURES` (the :class:`SolverSpec` fields)."""

    failure_reason: str
    failure_reason_on: dict[str, str]
    nonconformance: str


def _declaration_ok(entry: object) -> bool:
    """Whether ``entry`` is a table of :class:`Declared`'s keys, each a string but
    ``failure_reason_on``, a table of strings by scenario."""
    if not isinstance(entry, dict) or set(entry) - set(Declared.__annotations__):
        return False
    on = entry.get("failure_reason_on", {})
    texts = [v for k, v in entry.items() if k != "failure_reason_on"]
    return (isinstance(on, dict) and all(isinstance(v, str) for v in on.values())
            and all(isinstance(v, str) for v in texts))  # fmt: skip


def read_declared_failures(path: Path) -> dict[str, Declared]:
    """The declarations of the file ``path`` by solver name, each checked: a table of
    ``failure_reason`` and ``nonconformance`` strings and a ``failure_reason_on`` table of
    strings by scenario (a ConfigError otherwise)."""
    doc = read_toml(path, "solvers", path.name)
    for name, entry in doc.items():
        if not _declaration_ok(entry):
            raise ConfigError(f"solvers: {path.name}: [{name}] takes only failure_reason "
                              "and nonconformance strings and a failure_reason_on table of "
                              "strings by scenario")  # fmt: skip
    return doc


@cache
def _declared_failures() -> dict[str, Declared]:
    return read_declared_failures(DECLARED_FAILURES)


def declared(name: str) -> Declared:
    """The ``failure_reason``, ``failure_reason_on`` and ``nonconformance`` that
    :data:`DECLARED_FAILURES` holds for solver ``name`` (empty: it declares none)."""
    entry = _declared_failures().get(name, Declared())
    out = Declared(**entry)
    if "failure_reason_on" in out:
        out["failure_reason_on"] = dict(out["failure_reason_on"])
    return out


def register(spec: SolverSpec) -> None:
    """Add ``spec`` under its name (tests register test doubles this way)."""
    REGISTRY[spec.name] = spec


register(
    SolverSpec(
        "ipopt",
        "solvers.peers.ipopt_casadi",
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
        "solvers.pmp.newton",
        "PmpNewtonSolver",
        ("casadi", "scipy"),
        "barrier PMP (paper IV-A), Newton on H_w = 0 with the exact Jacobian, to tolerance",
        speed_target_ms=0.5,
        family="barrier-pmp",
        exportable=True,
        contract="barrier",
        **declared("pmp"),
        accuracy_option="gamma",
        accuracy_sweep=BARRIER_SWEEP,
    )
)
register(
    SolverSpec(
        "pmp-rt",
        "solvers.pmp.newton",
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
        "solvers.pmp.cgmres",
        "PmpCgmresSolver",
        ("casadi", "scipy"),
        "barrier PMP by Ohtsuka's continuation/GMRES (matrix-free, forward differences)",
        family="barrier-pmp",
        realtime=True,
        contract="barrier",  # a cold solve is the PMP's Newton solve
        **declared("pmp-cgmres"),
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
        **declared("sqp"),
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
        **declared("sqp-gn"),
    )
)
register(SolverSpec(
    "sqp-rti", "solvers.sqp.solver", "SqpSolver", ("casadi", "osqp", "qpsolvers"),
    "Gauss-Newton SQP real-time iteration: one QP per sampling instant",
    {"rti": True, "hessian": "gauss-newton", "name": "sqp-rti", "reinit_defect": 1.0,
     "qp_max_iter": 4000},
    qp_backends=SQP_BACKENDS, qp_backend_names=SQP_BACKEND_NAMES, speed_target_ms=0.5,
    contract="real-time", family="sqp", realtime=True, **declared("sqp-rti"),
))  # fmt: skip


register(SolverSpec(
    "fatrop", "solvers.peers.casadi_nlp", "FatropSolver", ("casadi",),
    "peer: CasADi/FATROP, structure-exploiting interior point on the stage-ordered NLP",
    peer=True, speed_target_ms=0.5, family="interior-point", accuracy_option="tol",
    accuracy_sweep=(1e-2, 1e-4, 1e-6, 1e-8, 1e-10),
))  # fmt: skip
register(SolverSpec(
    "casadi-sqp", "solvers.peers.casadi_nlp", "CasadiSqpSolver", ("casadi",),
    "peer: CasADi's sqpmethod, exact Hessian, qrqp QPs (qp=qpoases, osqp, hpipm)",
    peer=True, qp_backends="solvers.peers.casadi_nlp:check_casadi_qp",
    qp_backend_names="solvers.peers.casadi_nlp:describe_casadi_qps", family="sqp",
    accuracy_option="tol_du",
    accuracy_sweep=(1e-2, 1e-4, 1e-6, 1e-8, 1e-10),
    **declared("casadi-sqp"),
))  # fmt: skip
register(SolverSpec(
    "acados-rti", "solvers.peers.acados_ocp", "AcadosSolver", ("casadi", "acados_template"),
    "peer: acados SQP-RTI, Gauss-Newton (NONLINEAR_LS), partial condensing HPIPM",
    {"rti": True, "hessian": "gauss-newton", "name": "acados-rti"},
    peer=True, family="sqp", realtime=True, contract="real-time",
    **declared("acados-rti"),
))  # fmt: skip
register(SolverSpec(
    "acados-sqp", "solvers.peers.acados_ocp", "AcadosSolver", ("casadi", "acados_template"),
    "peer: acados SQP, exact Hessian (qpOASES on the condensed QP up to N = 10, HPIPM beyond); "
    "cold and failed solves start with PROJECT",
    {"hessian": "exact", "name": "acados-sqp"},
    peer=True, family="sqp", accuracy_option="tol",
    accuracy_sweep=(1e-2, 1e-4, 1e-6, 1e-8, 1e-10),
    **declared("acados-sqp"),
))  # fmt: skip
register(SolverSpec(
    "dompc", "solvers.peers.dompc", "DoMpcSolver", ("casadi", "do_mpc"),
    "peer: do-mpc's MPC (discrete Euler model, IPOPT) on the same problem",
    peer=True, family="interior-point",
    accuracy_option="tol", accuracy_sweep=(1e-2, 1e-4, 1e-6, 1e-8, 1e-10),
))  # fmt: skip


def reference_solver() -> str:
    """The name of the registered solver that declares itself the ``reference`` (the one
    the others are compared with); a ConfigError unless exactly one does."""
    names = [name for name, spec in REGISTRY.items() if spec.reference]
    if len(names) != 1:
        raise ConfigError(f"solvers: one registered solver must declare reference, got {names}")
    return names[0]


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


PLAIN_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
"""What a registered name is spelt with, and a plugin's declared name must be to label it."""


def display_name(name: str) -> str:
    """The name solver ``name`` is labelled by in run keys, results.csv and the report: a
    registered name as it is; a plugin (``where:Class``) by the ``name`` its class declares
    (a class attribute, e.g. ``name = "my-sqp"``) when that is a plain name (letters,
    digits, ``-``, ``_``) that no registered solver has, else by ``where:Class``. Two plugins
    of one config that declare one name would label runs alike: the config is refused. The
    run's identity (its hash) holds ``where:Class``, never this label."""
    if not plugins.is_plugin(name):
        return name
    declared = getattr(plugins.load_plugin(name), "name", None)
    if isinstance(declared, str) and PLAIN_NAME.match(declared) and declared not in REGISTRY:
        return declared
    return name


def solver_class(spec: SolverSpec) -> type:
    """The class a spec names (registered or plugin), imported."""
    if spec.plugin:
        return plugins.load_plugin(spec.name)
    cls: type = getattr(importlib.import_module(spec.module), spec.cls)
    return cls


def check_solver_name(name: str, where: str = "solver") -> SolverSpec:
    """The spec of ``name`` (registered, or a plugin ``module:Class``/``file.py:Class``),
    or a ConfigError with a did-you-mean hint; ``where`` begins its message (the config
    key or the command-line option that gave the name)."""
    if plugins.is_plugin(name):
        return plugin_spec(name)
    if name not in REGISTRY:
        raise ConfigError(f"{where}: unknown solver {name!r} (known: {', '.join(REGISTRY)})"
                          + did_you_mean(name, REGISTRY))  # fmt: skip
    spec = REGISTRY[name]
    if not spec.available():
        raise ConfigError(f"{where}: {name!r} needs {', '.join(spec.requires)}, not installed")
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


def solver_instance(name: str | SolverSpec, **options: Any) -> Any:
    """The solver ``name`` (registered, with its registered options, or a plugin; or its
    entry, already looked up) with the given options, not set up."""
    spec = name if isinstance(name, SolverSpec) else check_solver_name(name)
    name = spec.name
    check_options(spec, options)
    if not spec.plugin:
        return solver_class(spec)(**{**spec.options, **options})
    try:
        solver = solver_class(spec)(**options)
    except (TypeError, ValueError) as exc:  # the plugin's own check of its options
        raise ConfigError(f"solver: {name!r} rejects its options {options!r}: {exc}") from None
    plugins.check_instance(solver, name)
    return solver


def make_solver(name: str | SolverSpec, problem: Problem, **options: Any) -> Solver:
    """Instantiate and set up the solver ``name`` (registered, or a plugin; or its entry,
    already looked up; setup is not timed). Plugin authors may call it to wrap a
    registered solver."""
    from solvers.gcc_compile import compiling_for

    solver: Solver = solver_instance(name, **options)
    label = name.name if isinstance(name, SolverSpec) else name
    with compiling_for(f"{label} on scenario {problem.spec.name}"):
        solver.setup(problem)
    return solver
