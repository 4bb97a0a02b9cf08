"""acados (Verschueren et al., "acados - a modular open-source framework for fast embedded
optimal control", Math. Prog. Comp. 2022) on the suite's problem: the peers ``acados-rti``
(SQP real-time iteration) and ``acados-sqp`` (SQP to tolerance).

The OCP is transcribed from :mod:`formulations.problem`'s CasADi functions, never re-derived:

- the state is the problem's ``xi`` with one more entry ``z``, ``z+ = v_s`` (the last path
  speed, which the terminal cost depends on: the HPIPM backend of the suite's SQP augments its
  last stage the same way); ``z`` enters no stage cost;
- the dynamics are DISCRETE: ``[problem.step(xi, w); w[3]]``, the Euler step as the problem
  writes it;
- the stage parameters are ``p_k = [s_r,k, v_sr,k, alpha, theta]`` (``problem.speed_reference``
  from the measured ``s0``, stages 0..N; ``theta``, the problem's runtime parameters, the same
  at every stage);
- the functions are ``problem.parametric``'s (``theta`` an input), so scenarios that differ
  only in ``theta`` (paper and paper-ff, another vehicle or sinusoid) generate the same C and
  share one library;
- the costs are the problem's residuals ``stage_residual`` and ``terminal_residual`` (with
  ``w_last = [0, 0, 0, z]``): a NONLINEAR_LS cost with weight ``2 I`` (acados's least squares
  carry a factor 1/2) for the Gauss-Newton Hessian, an EXTERNAL cost ``|R|^2`` for the exact
  one. acados multiplies each stage cost by its time step ``tf / N``: ``tf = N`` keeps the
  problem's plain sum (the dynamics are discrete, so ``tf`` enters nothing else);
- the input boxes are the problem's; the initial state (``z_0`` included, set to the first
  input's ``v_s`` guess: it enters nothing) is fixed by a bound.

The code that acados_template generates, with ``native/acados_step.c`` (one controller step
in one C call), is built with gcc into the suite's compile cache (:mod:`solvers.compiled`).
The options that acados reads at every solve (:class:`AcadosRuntime`: the tolerances, the
line search, the Levenberg-Marquardt term, the QP warm start) and the partial condensing
horizon (the solver is made again for it) are set on the created solver, not generated: one
library per problem structure, horizon and :class:`AcadosConfig` serves every value.
The wheel's shared libraries are loaded by full path from a private copy in the cache in
which HPIPM's library name is changed (``libhpipm.so`` -> ``libhpipa.so``): the casadi wheel
ships an HPIPM of the same name (another build), which the dynamic linker would otherwise
hand to whichever of the two loads second.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import hashlib
import importlib.util
import io
import os
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar, Literal

import casadi as ca
import numpy as np

from formulations.errors import ConfigError
from formulations.numeric import BufferedFunction
from formulations.parameters import structure_key
from formulations.problem import Problem
from solvers.acados_codegen import generate_unrendered
from solvers.base import FloatArray, SolveResult, Status
from solvers.compiled import CACHE, compile_c_source, recipe_library, remember_recipe
from solvers.exportable import NATIVE
from solvers.warmstart import initial_trajectory, within_bounds

MODEL = "mompc_acados"
"""The model name of every generated solver (the glue calls its functions by it)."""
GLUE = NATIVE / "acados_step.c"
NSTATS = 8
LIBRARIES = ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so")
"""The wheel's libraries, in load order (each needs only those before it)."""
RENAMED = {b"libhpipm.so\0": b"libhpipa.so\0"}
"""Library names changed in the private copy (same length: the ELF string tables keep their
layout)."""
QP_SOLVERS = ("PARTIAL_CONDENSING_HPIPM", "FULL_CONDENSING_HPIPM", "FULL_CONDENSING_QPOASES")
REGULARIZATIONS = ("NO_REGULARIZE", "MIRROR", "PROJECT", "PROJECT_REDUC_HESS", "CONVEXIFY")
HPIPM_MODES = ("SPEED_ABS", "SPEED", "BALANCE", "ROBUST")
GLOBALIZATIONS = ("FIXED_STEP", "MERIT_BACKTRACKING")
STAT_TOL_FACTOR = 100.0
"""The stationarity tolerance in units of ``tol`` (absolute, like acados's, on gradient
entries up to 1e5, where ``tol`` itself stalls solves; docs/solvers.md, "acados-rti and
acados-sqp")."""
QPOASES_MAX_N = 10
"""The longest horizon at which ``acados-sqp`` takes qpOASES on the fully condensed exact
Hessian: it converges at N = 10 and fails from N = 20 (docs/solvers.md)."""
REDUCED_PROJECTION_MAX_N = 40
"""The longest horizon at which ``acados-sqp`` projects the reduced Hessian
(PROJECT_REDUC_HESS); beyond it, the stage blocks (PROJECT): at N = 80 the first QP from the
paper's initial state fails with PROJECT_REDUC_HESS (docs/solvers.md)."""


def acados_folder() -> Path:
    """The folder that holds ``acados_template`` and the wheel's ``install/`` (ConfigError
    when acados_template cannot be found)."""
    found = importlib.util.find_spec("acados_template")
    if found is None or found.origin is None:
        raise ConfigError("acados: acados_template not found (make installs it, see README)")
    return Path(found.origin).resolve().parents[1]


def _environment() -> Path:
    """Point acados_template at the wheel's install folder (lib/, include/, bin/t_renderer)
    and at itself; returns the install folder."""
    root = acados_folder()
    install = root / "install"
    os.environ["ACADOS_SOURCE_DIR"] = str(install)
    os.environ["ACADOS_PYTHON_INTERFACE_PATH"] = str(root / "acados_template")
    os.environ["TERA_PATH"] = str(install / "bin" / "t_renderer")
    return install


def acados_include() -> Path:
    """The wheel's header folder (acados, HPIPM, BLASFEO, qpOASES_e)."""
    return _environment() / "include"


_PRIVATE: list[ctypes.CDLL] = []


def private_libraries() -> Path:
    """The wheel's libraries copied into the cache with the names of :data:`RENAMED`
    changed, and loaded (by full path, in :data:`LIBRARIES` order); returns their folder."""
    source = _environment() / "lib"
    digest = hashlib.sha256()
    for name in LIBRARIES:
        digest.update((source / name).read_bytes())
    folder = CACHE / f"acados-lib-{digest.hexdigest()[:16]}"
    if not all((folder / _renamed(n)).is_file() for n in LIBRARIES):
        folder.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix=".acados-lib-tmp-", dir=folder.parent) as tmp:
            for name in LIBRARIES:
                data = (source / name).read_bytes()
                for old, new in RENAMED.items():
                    data = data.replace(old, new)
                Path(tmp, _renamed(name)).write_bytes(data)
            with contextlib.suppress(OSError):  # another process published it first
                Path(tmp).rename(folder)
                Path(tmp).mkdir()  # for the context manager's clean-up
    if not _PRIVATE:
        _PRIVATE.extend(ctypes.CDLL(str(folder / _renamed(n))) for n in LIBRARIES)
    return folder


def _renamed(name: str) -> str:
    data = (name + "\0").encode()
    for old, new in RENAMED.items():
        data = data.replace(old, new)
    return data[:-1].decode()


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Standard output and error pointed at /dev/null: Python's (acados_template prints)
    and the process's file descriptors (C code and child processes, t_renderer)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    sink = io.StringIO()
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


@dataclass(frozen=True)
class AcadosConfig:
    """What decides the generated solver's code (see :class:`AcadosSolver` for the
    meanings): acados's plan (the NLP and QP solvers, the regularisation, the cost module),
    the Hessian's functions, HPIPM's preset and Riccati recursion (set before the solver's
    memory is sized) and the iteration caps (acados's SQP and HPIPM size their per-iteration
    statistics by them when the solver is made)."""

    rti: bool
    hessian: str
    qp_solver: str
    regularize: str
    hpipm_mode: str
    max_iter: int
    qp_iter_max: int
    ric_alg: int
    cost: str


@dataclass(frozen=True)
class AcadosRuntime:
    """The options set on the created solver (``ocp_nlp_solver_opts_set``, and for
    ``cond_n`` acados's ``update_qp_solver_cond_N``), so that they are no part of the
    generated code; see :class:`AcadosSolver` for the meanings. ``cond_n`` is the partial
    condensing horizon (stages), ``tol`` and ``tol_stat`` the SQP's tolerances (the RTI takes
    none)."""

    cond_n: int
    tol: float
    tol_stat: float
    qp_warm_start: int
    globalization: str
    levenberg_marquardt: float


GENERATED = AcadosRuntime(cond_n=0, tol=1e-8, tol_stat=STAT_TOL_FACTOR * 1e-8, qp_warm_start=0,
                          globalization=GLOBALIZATIONS[0], levenberg_marquardt=0.0)  # fmt: skip
"""The runtime options' values written into every generated solver (``cond_n`` 0: the
horizon), which :class:`AcadosRuntime` then overrides."""

LINE_SEARCH: tuple[tuple[str, type[int] | type[float]], ...] = (
    ("alpha_min", float), ("alpha_reduction", float),
    ("line_search_use_sufficient_descent", int), ("globalization_use_SOC", int),
    ("eps_sufficient_descent", float))  # fmt: skip
"""The merit line search's settings that acados_template writes with MERIT_BACKTRACKING
(its defaults, in its order) and their C types, set with it at run time."""


def build_ocp(problem: Problem, config: AcadosConfig, folded: AcadosRuntime = GENERATED) -> Any:
    """The AcadosOcp of ``problem`` (module docstring) with ``config``'s options and
    ``folded``'s runtime options written in (:data:`GENERATED`: the same code for all)."""
    _environment()
    from acados_template import AcadosModel, AcadosOcp

    fn = problem.parametric
    nx, N, ntheta = problem.nx, problem.N, len(fn.theta_names)
    xi = ca.SX.sym("xi", nx)
    z = ca.SX.sym("z")
    w = ca.SX.sym("w", problem.nu)
    p = ca.SX.sym("p", 3 + ntheta)
    s_r, v_sr, alpha, theta = p[0], p[1], p[2], p[3:]
    residual = fn.stage_residual(xi, w, s_r, v_sr, alpha, theta)
    k = problem.nu - 1
    terminal = fn.terminal_residual(xi, ca.vertcat(ca.SX.zeros(k), z), s_r, v_sr, alpha, theta)
    if ca.depends_on(fn.terminal_residual(xi, w, s_r, v_sr, alpha, theta), w[:k]):
        raise ConfigError("acados: the terminal cost depends on inputs other than v_s")

    model = AcadosModel()
    model.name = MODEL
    model.x = ca.vertcat(xi, z)
    model.u = w
    model.p = p
    model.disc_dyn_expr = ca.vertcat(fn.step(xi, w, theta), w[k])
    ocp = AcadosOcp()
    ocp.model = model
    ocp.dims.N = N
    ocp.parameter_values = np.zeros(3 + ntheta)
    if config.cost == "NONLINEAR_LS":
        ocp.cost.cost_type = ocp.cost.cost_type_e = "NONLINEAR_LS"
        model.cost_y_expr, model.cost_y_expr_e = residual, terminal
        ocp.cost.W = 2.0 * np.eye(residual.shape[0])
        ocp.cost.W_e = 2.0 * np.eye(terminal.shape[0])
        ocp.cost.yref = np.zeros(residual.shape[0])
        ocp.cost.yref_e = np.zeros(terminal.shape[0])
    else:
        ocp.cost.cost_type = ocp.cost.cost_type_e = "EXTERNAL"
        model.cost_expr_ext_cost = ca.sumsqr(residual)
        model.cost_expr_ext_cost_e = ca.sumsqr(terminal)
    ocp.constraints.idxbu = np.arange(problem.nu)
    ocp.constraints.lbu = np.asarray(problem.lb, float)
    ocp.constraints.ubu = np.asarray(problem.ub, float)
    ocp.constraints.x0 = np.zeros(nx + 1)

    opts = ocp.solver_options
    opts.tf = float(N)  # unit time steps: acados's stage costs times tf / N = 1
    opts.integrator_type = "DISCRETE"
    opts.nlp_solver_type = "SQP_RTI" if config.rti else "SQP"
    opts.hessian_approx = "GAUSS_NEWTON" if config.hessian == "gauss-newton" else "EXACT"
    opts.qp_solver = config.qp_solver
    if config.qp_solver.startswith("PARTIAL"):
        opts.qp_solver_cond_N = N if folded.cond_n <= 0 else min(folded.cond_n, N)
    opts.regularize_method = config.regularize
    opts.hpipm_mode = config.hpipm_mode
    opts.nlp_solver_max_iter = config.max_iter
    opts.tol = folded.tol
    opts.nlp_solver_tol_stat = folded.tol_stat
    opts.qp_solver_warm_start = folded.qp_warm_start
    opts.qp_solver_iter_max = config.qp_iter_max
    opts.globalization = folded.globalization
    opts.levenberg_marquardt = folded.levenberg_marquardt
    opts.qp_solver_ric_alg = opts.qp_solver_cond_ric_alg = config.ric_alg
    opts.print_level = 0
    return ocp


def _generated_units(folder: Path) -> list[Path]:
    """The generated C and header files that make the solver (not the examples' mains nor
    the simulator)."""
    files = [f for f in sorted(folder.rglob("*")) if f.suffix in (".c", ".h")]
    return [f for f in files if not f.name.startswith(("main_", "acados_sim_solver"))]


_BUILT: dict[tuple[str, ...], Path] = {}
"""Libraries built or found in this process, by the problem's structure and configuration."""


def build_library(problem: Problem, config: AcadosConfig, folded: AcadosRuntime = GENERATED
                  ) -> Path:  # fmt: skip
    """The generated solver with the step glue as a shared library (cached; one built
    before is found by its recipe, without rendering acados's templates again:
    :mod:`solvers.acados_codegen`). The code
    depends on the problem's structure only (``problem.parametric``, horizon, bounds, the
    state's size), never on ``theta``; ``folded`` writes runtime options into it too (the
    tests' reference: the same solver with its options generated, not set)."""
    key = (repr(structure_key(problem.spec)), repr(config), repr(folded), str(CACHE))
    if key in _BUILT and _BUILT[key].is_file():
        return _BUILT[key]
    install = _environment()
    libs = private_libraries()

    ocp = build_ocp(problem, config, folded)
    solver = "acados-rti" if config.rti else "acados-sqp"
    tag = f"acados_{solver[7:]}_N{problem.N}"
    defines = ("-DACADOS_WITH_QPOASES",) if "QPOASES" in config.qp_solver else ()
    links = tuple(str(libs / _renamed(n)) for n in LIBRARIES)
    extra = (*defines, "-std=c99", *links, "-lm", f"-Wl,--disable-new-dtags,-rpath,{libs}")
    with tempfile.TemporaryDirectory(prefix="mompc-acados-") as tmp:
        ocp.code_export_directory = str(Path(tmp, "c_generated_code"))
        cwd = os.getcwd()
        try:
            with _quiet():
                generated_from, render = generate_unrendered(ocp, Path(tmp, f"{MODEL}.json"))
            recipe = hashlib.sha256(
                (generated_from + " ".join(extra)).encode() + GLUE.read_bytes()
            ).hexdigest()[:16]
            known = recipe_library(tag, recipe)
            if known is not None:
                _BUILT[key] = known
                return known
            with _quiet():
                render()
        finally:
            os.chdir(cwd)
        generated = Path(ocp.code_export_directory)
        inc = install / "include"
        includes = (generated, inc, inc / "acados", inc / "blasfeo" / "include",
                    inc / "hpipm" / "include", inc / "qpOASES_e")  # fmt: skip
        what = f"the {solver} solver generated by acados"
        library = compile_c_source(tag, GLUE, extra, tuple(_generated_units(generated)),
                                   includes, what=what)  # fmt: skip
        remember_recipe(tag, recipe, library)
    _BUILT[key] = library
    return library


@dataclass
class AcadosSolver:
    """acados's SQP on the transcribed OCP (module docstring), one C call per solve. The
    options of :class:`AcadosRuntime` (``cond_n``, ``tol``, ``tol_stat``, ``qp_warm_start``,
    ``globalization``, ``levenberg_marquardt``) are set on the created solver and share one
    generated library; the others generate their own (:class:`AcadosConfig`).

    Parameters
    ----------
    rti : bool
        SQP_RTI: one QP per sampling instant (preparation and feedback in one call), reported
        as converged (the real-time contract); False: SQP to ``tol``.
    hessian : str
        ``"gauss-newton"`` (NONLINEAR_LS cost of the problem's residuals) or ``"exact"``
        (EXTERNAL cost, the Hessian of the Lagrangian with the dynamics' curvature).
    qp_solver : str
        One of :data:`QP_SOLVERS`, or ``auto`` (:meth:`config`).
    cond_n : int
        The horizon after HPIPM's partial condensing (``qp_solver_cond_N``); 0: the problem's
        horizon (no condensing). Ignored by the full-condensing solvers.
    regularize : str
        acados's ``regularize_method``, one of :data:`REGULARIZATIONS`, or ``auto``.
    hpipm_mode : str
        HPIPM's preset, one of :data:`HPIPM_MODES`.
    max_iter, tol : int, float
        SQP iterations and acados's ``tol`` (equality, inequality, complementarity); the
        RTI takes one iteration.
    tol_stat : float or None
        acados's stationarity tolerance, on the max-norm of the Lagrangian's gradient
        (absolute: its entries reach 1e5 here, the position weights); None:
        :data:`STAT_TOL_FACTOR` times ``tol``.
    qp_warm_start : int
        acados's ``qp_solver_warm_start`` (0 cold, 1 warm primal, 2 warm primal-dual).
    globalization : str
        ``FIXED_STEP``, ``MERIT_BACKTRACKING`` or ``auto``.
    levenberg_marquardt : float
        A multiple of the identity added to the Hessian.
    qp_iter_max : int
        Iterations a QP may take.
    ric_alg : int
        HPIPM's Riccati recursion (``qp_solver_ric_alg``, also for the partial condensing):
        1 the square-root form, which factorises the cost-to-go and needs it positive
        definite; 0 the classical form, which needs only the reduced Hessians positive
        definite; -1: 0 for the exact Hessian, 1 for Gauss-Newton.
    cost : str
        ``NONLINEAR_LS`` (the residuals, weight 2 I) or ``EXTERNAL`` (``|R|^2``, its exact
        Hessian; with the Gauss-Newton option acados then leaves out the dynamics'
        curvature only); "": NONLINEAR_LS for the Gauss-Newton Hessian, EXTERNAL for the
        exact one.
    cold_phase : str
        A cold solve (no warm start), and a warm one that fails, run a second generated
        solver first, at most ``cold_phase_iter`` iterations, on partial condensing HPIPM
        with this regularisation (one of :data:`REGULARIZATIONS`), from the initial guess;
        the solver above continues from where it stopped unless it converged (after a
        failed warm solve: only if it stopped at its iteration cap). "auto": PROJECT for
        the SQP (robust from far, converges linearly), none for the RTI; "none": no first
        phase.
    cold_phase_iter : int
        The first phase's iteration cap.
    """

    option_units: ClassVar[dict[str, str]] = {
        "rti": "-", "hessian": "-", "qp_solver": "-", "cond_n": "stages",
        "regularize": "-", "hpipm_mode": "-", "max_iter": "SQP iterations",
        "tol": "dimensionless (acados's residuals)",
        "tol_stat": "cost per unit of the variables (gradient max-norm)",
        "qp_warm_start": "-", "globalization": "-", "levenberg_marquardt": "cost",
        "qp_iter_max": "QP iterations", "ric_alg": "-", "cost": "-", "cold_phase": "-",
        "cold_phase_iter": "SQP iterations",
    }  # fmt: skip
    """Each option's unit (solvers.describe)."""

    rti: bool = False
    hessian: Literal["gauss-newton", "exact"] = "exact"
    qp_solver: str = "auto"
    cond_n: int = 0
    regularize: str = "auto"
    hpipm_mode: str = "SPEED"
    max_iter: int = 100
    tol: float = 1e-8
    tol_stat: float | None = None
    qp_warm_start: int = 0
    globalization: str = "auto"
    levenberg_marquardt: float = 0.0
    qp_iter_max: int = 50
    ric_alg: int = -1
    cost: str = ""
    cold_phase: str = "auto"
    cold_phase_iter: int = 100
    name: str = "acados-sqp"
    _problem: Problem | None = field(default=None, repr=False)
    _main: _Generated | None = field(default=None, repr=False)
    _cold: _Generated | None = field(default=None, repr=False)
    _config: AcadosConfig | None = field(default=None, repr=False)
    _runtime: AcadosRuntime | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        checks = (("hessian", self.hessian, ("gauss-newton", "exact")),
                  ("qp_solver", self.qp_solver, ("auto", *QP_SOLVERS)),
                  ("regularize", self.regularize, ("auto", *REGULARIZATIONS)),
                  ("hpipm_mode", self.hpipm_mode, HPIPM_MODES),
                  ("globalization", self.globalization, ("auto", *GLOBALIZATIONS)),
                  ("cost", self.cost, ("", "NONLINEAR_LS", "EXTERNAL")),
                  ("ric_alg", self.ric_alg, (-1, 0, 1)),
                  ("cold_phase", self.cold_phase, ("auto", "none", *REGULARIZATIONS)),
                  ("qp_warm_start", self.qp_warm_start, (0, 1, 2)))  # fmt: skip
        for option, value, allowed in checks:
            if value not in allowed:
                raise ConfigError(f"acados: {option} must be one of "
                                  f"{', '.join(map(repr, allowed))}, got {value!r}")  # fmt: skip

    def config(self, N: int) -> AcadosConfig:
        """The generated solver's options at horizon ``N``, "auto" resolved (docs/solvers.md,
        "acados-rti and acados-sqp"): the exact Hessian on qpOASES (full condensing, no
        regularisation) up to :data:`QPOASES_MAX_N` stages, beyond that on HPIPM (partial
        condensing) with PROJECT_REDUC_HESS and the classical Riccati recursion, and beyond
        :data:`REDUCED_PROJECTION_MAX_N` with PROJECT; the Gauss-Newton Hessian on HPIPM
        without regularisation."""
        exact = self.hessian == "exact"
        qp = self.qp_solver
        if qp == "auto":
            qp = QP_SOLVERS[2] if exact and N <= QPOASES_MAX_N else QP_SOLVERS[0]
        regularize = self.regularize
        if regularize == "auto" and exact and "HPIPM" in qp:
            regularize = "PROJECT_REDUC_HESS" if N <= REDUCED_PROJECTION_MAX_N else "PROJECT"
        elif regularize == "auto":
            regularize = "NO_REGULARIZE"
        ric_alg = self.ric_alg if self.ric_alg >= 0 else (0 if exact else 1)
        return AcadosConfig(self.rti, self.hessian, qp, regularize, self.hpipm_mode,
                            1 if self.rti else self.max_iter, self.qp_iter_max, ric_alg,
                            self.cost_type())  # fmt: skip

    def runtime(self, N: int) -> AcadosRuntime:
        """The options set on the created solver at horizon ``N``, "auto" resolved: a merit
        line search with PROJECT_REDUC_HESS (:meth:`config`), the fixed step otherwise."""
        globalization = self.globalization
        if globalization == "auto":
            merit = self.config(N).regularize == "PROJECT_REDUC_HESS"
            globalization = GLOBALIZATIONS[1] if merit else GLOBALIZATIONS[0]
        cond_n = N if self.cond_n <= 0 else min(self.cond_n, N)
        tol_stat = STAT_TOL_FACTOR * self.tol if self.tol_stat is None else self.tol_stat
        return AcadosRuntime(cond_n, self.tol, tol_stat, self.qp_warm_start, globalization,
                             self.levenberg_marquardt)  # fmt: skip

    def cost_type(self) -> str:
        """acados's cost module: :attr:`cost`, or by default NONLINEAR_LS for the
        Gauss-Newton Hessian and EXTERNAL for the exact one."""
        if self.cost:
            return self.cost
        return "NONLINEAR_LS" if self.hessian == "gauss-newton" else "EXTERNAL"

    def settings(self) -> dict[str, Any]:
        own = {f.name: getattr(self, f.name) for f in fields(self)
               if not f.name.startswith("_") and f.name != "name"}  # fmt: skip
        if self._config is not None and self._runtime is not None:  # set up: "auto" resolved
            own.update({"qp_solver": self._config.qp_solver, "cond_n": self._runtime.cond_n,
                        "regularize": self._config.regularize, "ric_alg": self._config.ric_alg,
                        "globalization": self._runtime.globalization})  # fmt: skip
        own["cost"] = self.cost_type()
        return {**own, "transcription": "multiple shooting (acados), discrete Euler dynamics, "
                "last state augmented with the last v_s", "tf": "N (unit stage weights)",
                "interface": "generated C API, one ctypes call per solve",
                "warm_start": "shifted previous solution (x, u, dynamics multipliers)"}  # fmt: skip

    def cold_config(self, N: int) -> AcadosConfig | None:
        """The first phase of a cold solve at horizon ``N`` (:attr:`cold_phase`), or None;
        its runtime options are :meth:`runtime`'s with the fixed step."""
        if self.cold_phase == "none" or (self.cold_phase == "auto" and self.rti):
            return None
        regularize = "PROJECT" if self.cold_phase == "auto" else self.cold_phase
        main = self.config(N)
        return dataclasses.replace(main, qp_solver=QP_SOLVERS[0], regularize=regularize,
                                   ric_alg=1, max_iter=self.cold_phase_iter)  # fmt: skip

    def setup(self, problem: Problem) -> None:
        self._close()
        self._problem = problem
        self._config = self.config(problem.N)
        self._runtime = self.runtime(problem.N)
        self._main = _Generated(build_library(problem, self._config), self.name,
                                self._config, self._runtime, problem.N)  # fmt: skip
        cold = self.cold_config(problem.N)
        if cold is not None:
            fixed = dataclasses.replace(self._runtime, globalization=GLOBALIZATIONS[0])
            self._cold = _Generated(build_library(problem, cold), self.name, cold, fixed,
                                    problem.N)  # fmt: skip
        N, nx, ntheta = problem.N, problem.nx + 1, len(problem.theta)
        self._buf = {"x0": np.zeros(nx), "p": np.zeros((N + 1, 3 + ntheta)),
                     "x": np.zeros((N + 1, nx)), "u": np.zeros((N, problem.nu)),
                     "pi": np.zeros((N, nx)), "stats": np.zeros(NSTATS)}  # fmt: skip
        self._buf["p"][:, 3:] = problem.theta  # constant over a run
        double_p = ctypes.POINTER(ctypes.c_double)
        self._ptr = [self._buf[k].ctypes.data_as(double_p) for k in ("x0", "p", "x", "u", "pi")]
        for generated in (self._main, self._cold):
            if generated is not None:
                generated.set_parameters(self._ptr[1])
        self._stats = self._buf["stats"].ctypes.data_as(double_p)
        self._reference = BufferedFunction(problem.speed_reference)

    def _close(self) -> None:
        self._main = self._cold = None

    def reset(self) -> None:
        """Nothing is kept between solves but the QP solver's memory, which a cold solve
        resets."""

    def _step(self, solver: _Generated) -> tuple[int, float, float, int]:
        """One call of ``solver`` on the buffers: (acados status, time_tot s, the C call's
        time s, iterations)."""
        status = solver.step(self._ptr, self._stats)
        stats = self._buf["stats"]
        return status, float(stats[0]), float(stats[7]), int(stats[1])

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        problem, main = self._problem, self._main
        if problem is None or main is None:
            raise RuntimeError(f"{self.name}: solve called before setup")
        buf, nx = self._buf, problem.nx
        xi0 = np.asarray(xi0, dtype=float)
        states, inputs = initial_trajectory(problem, xi0, warm_start, shift)
        sr, vsr = self._reference(xi0[6:7])
        buf["p"][:, 0], buf["p"][:, 1], buf["p"][:, 2] = sr.ravel(), vsr.ravel(), alpha
        x = buf["x"]
        x[:, :nx] = states
        x[0, nx] = inputs[0, -1]
        x[1:, nx] = inputs[:, -1]
        buf["u"][:] = inputs
        buf["x0"][:] = x[0]
        warm = warm_start is not None and isinstance(warm_start.warm, np.ndarray)
        if warm_start is not None and isinstance(warm_start.warm, np.ndarray):
            pi = warm_start.warm
            buf["pi"][:] = np.concatenate((pi[1:], pi[-1:])) if shift else pi
        else:
            buf["pi"][:] = 0.0
            main.reset()
        status, core, call, iterations = -1, 0.0, 0.0, 0
        if warm or self._cold is None:
            status, core, call, iterations = self._step(main)
        if status != 0 and self._cold is not None:  # cold, or the warm solve failed
            if warm:
                x[:, :nx], buf["u"][:], buf["pi"][:] = states, inputs, 0.0
            self._cold.reset()
            first = self._step(self._cold)
            status, core, call = first[0], core + first[1], call + first[2]
            iterations += first[3]
            if status not in (0, 2) and not warm:  # failed: the exact one from the guess
                x[:, :nx], buf["u"][:], buf["pi"][:] = states, inputs, 0.0
            if status != 0 and not (warm and status != 2):
                main.reset()
                second = self._step(main)
                status, core, call = second[0], core + second[1], call + second[2]
                iterations += second[3]
        stats = buf["stats"]
        out_x = x[:, :nx].copy()
        out_u = within_bounds(problem, buf["u"].copy())
        ours = _status(status)
        finite = bool(np.all(np.isfinite(out_u)) and np.all(np.isfinite(out_x)))
        if ours is Status.SUCCESS and not finite:
            ours = Status.NUMERICAL_ERROR
        return SolveResult(
            x=out_u, states=out_x, fun=float(stats[2]), status=ours, nit=iterations,
            message=f"acados status {status}",
            info={"core_time_s": core, "c_call_s": call, "res_stat": float(stats[3]),
                  "res_eq": float(stats[4]), "res_ineq": float(stats[5]),
                  "res_comp": float(stats[6])},
            warm=buf["pi"].copy() if ours is Status.SUCCESS else None,
        )  # fmt: skip


class _Generated:
    """One generated solver library and its acados solver, made and freed with it, and
    ``runtime``'s options set on it (``config`` is the library's, ``N`` its horizon; None:
    the options as generated)."""

    def __init__(self, library: Path, name: str, config: AcadosConfig,
                 runtime: AcadosRuntime | None, N: int) -> None:  # fmt: skip
        lib = ctypes.CDLL(str(library))
        double_p = ctypes.POINTER(ctypes.c_double)
        lib.mompc_acados_open.restype = ctypes.c_void_p
        lib.mompc_acados_open.argtypes = [ctypes.c_int]
        lib.mompc_acados_close.argtypes = [ctypes.c_void_p]
        lib.mompc_acados_reset.argtypes = [ctypes.c_void_p]
        lib.mompc_acados_set_cond_n.restype = ctypes.c_int
        lib.mompc_acados_set_cond_n.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
        lib.mompc_acados_set_option.argtypes = [ctypes.c_void_p, ctypes.c_char_p,
                                                ctypes.c_void_p]  # fmt: skip
        lib.mompc_acados_set_parameters.argtypes = [ctypes.c_void_p, double_p]
        lib.mompc_acados_step.restype = ctypes.c_int
        lib.mompc_acados_step.argtypes = [ctypes.c_void_p, *[double_p] * 5, ctypes.c_int,
                                          double_p]  # fmt: skip
        self._lib = lib
        self.library = library
        self._handle = lib.mompc_acados_open(1)
        if not self._handle:
            raise RuntimeError(f"{name}: acados could not create the solver")
        if runtime is None:
            return
        cond_n = N if runtime.cond_n <= 0 else min(runtime.cond_n, N)
        partial = config.qp_solver.startswith("PARTIAL") and cond_n != N
        if partial and lib.mompc_acados_set_cond_n(self._handle, cond_n, 1) != 0:
            raise RuntimeError(f"{name}: acados could not condense to {cond_n} stages")
        for option, value in runtime_options(config, runtime):
            self.set_option(option, value)

    def set_option(self, option: str, value: int | float | str) -> None:
        """Set one of acados's solver options (``ocp_nlp_solver_opts_set``); an int, a float
        (C double) or a string, as acados takes ``option``."""
        if isinstance(value, str):
            ref: Any = ctypes.c_char_p(value.encode())
            pointer = ctypes.cast(ref, ctypes.c_void_p)
        else:
            ref = ctypes.c_int(value) if isinstance(value, int) else ctypes.c_double(value)
            pointer = ctypes.cast(ctypes.byref(ref), ctypes.c_void_p)
        self._lib.mompc_acados_set_option(self._handle, option.encode(), pointer)

    def set_parameters(self, p: Any) -> None:
        """Set every stage's whole parameter vector from ``p`` ((N+1) x np doubles, theta
        included); a step updates only ``[s_r,k, v_sr,k, alpha]``."""
        self._lib.mompc_acados_set_parameters(self._handle, p)

    def step(self, buffers: list[Any], stats: Any) -> int:
        """acados's status of one step on ``buffers`` (x0, p, x, u, pi), stats in ``stats``;
        its C output is pointed at /dev/null."""
        status: int = self._lib.mompc_acados_step(self._handle, *buffers, 1, stats)
        return status

    def reset(self) -> None:
        """Forget the QP solver's memory."""
        self._lib.mompc_acados_reset(self._handle)

    def __del__(self) -> None:
        handle, self._handle = getattr(self, "_handle", None), None
        if handle:
            self._lib.mompc_acados_close(handle)


def runtime_options(config: AcadosConfig, runtime: AcadosRuntime
                    ) -> list[tuple[str, int | float | str]]:  # fmt: skip
    """The (option, value) pairs that give a solver generated with :data:`GENERATED` the
    options ``runtime``, in the order acados_template's generated code sets them: the
    globalisation (with the merit line search's acados_template defaults), the
    Levenberg-Marquardt term, the SQP's tolerances (each also sets the QP solver's, as at
    creation; the RTI has none) and a nonzero QP warm start."""
    from acados_template.acados_ocp import AcadosOcpOptions

    Option = tuple[str, int | float | str]
    options: list[Option] = [("globalization", runtime.globalization.lower())]
    if runtime.globalization == "MERIT_BACKTRACKING":
        defaults = AcadosOcpOptions()
        options += [(n, kind(getattr(defaults, n))) for n, kind in LINE_SEARCH]
    options.append(("levenberg_marquardt", float(runtime.levenberg_marquardt)))
    if not config.rti:
        options.append(("tol_stat", float(runtime.tol_stat)))
        options += [(n, float(runtime.tol)) for n in ("tol_eq", "tol_ineq", "tol_comp")]
    if runtime.qp_warm_start:
        options.append(("qp_warm_start", int(runtime.qp_warm_start)))
    return options


ACADOS_STATUS = {0: Status.SUCCESS, 1: Status.NUMERICAL_ERROR, 2: Status.ITERATION_LIMIT,
                 3: Status.NUMERICAL_ERROR, 4: Status.FAILED}  # fmt: skip
"""acados's return codes (ACADOS_SUCCESS, ACADOS_NAN_DETECTED, ACADOS_MAXITER,
ACADOS_MINSTEP, ACADOS_QP_FAILURE) as the suite's statuses."""


def _status(code: int) -> Status:
    return ACADOS_STATUS.get(code, Status.FAILED)
