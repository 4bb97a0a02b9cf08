"""The acados solver's generated code: the options that decide it
(:class:`AcadosConfig`) apart from those set on the created solver
(:class:`AcadosRuntime`), the AcadosOcp transcribed from the problem (the transcription:
:mod:`solvers.peers.acados_ocp`), and its library built with the step glue
``acados_step.c`` (beside it) into the suite's compile cache."""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from formulations.errors import ConfigError
from formulations.parameters import structure_key
from formulations.problem import Problem
from solvers.compile_cache import CACHE, recipe_library, remember_recipe
from solvers.gcc_compile import compile_c_source
from solvers.peers.acados_codegen import generate_unrendered
from solvers.peers.acados_install import LIBRARIES, environment, private_libraries, quiet, renamed

MODEL = "mompc_acados"
"""The model name of every generated solver (the glue calls its functions by it)."""
GLUE = Path(__file__).resolve().parent / "acados_step.c"
QP_SOLVERS = ("PARTIAL_CONDENSING_HPIPM", "FULL_CONDENSING_HPIPM", "FULL_CONDENSING_QPOASES")
REGULARIZATIONS = ("NO_REGULARIZE", "MIRROR", "PROJECT", "PROJECT_REDUC_HESS", "CONVEXIFY")
HPIPM_MODES = ("SPEED_ABS", "SPEED", "BALANCE", "ROBUST")
GLOBALIZATIONS = ("FIXED_STEP", "MERIT_BACKTRACKING")
STAT_TOL_FACTOR = 100.0
"""The stationarity tolerance in units of ``tol`` (absolute, like acados's, on gradient
entries up to 1e5, where ``tol`` itself stalls solves; docs/solvers.md, "acados-rti and
acados-sqp")."""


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
    environment()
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

    _set_solver_options(ocp.solver_options, config, folded, N)
    return ocp


def _set_solver_options(opts: Any, config: AcadosConfig, folded: AcadosRuntime,
                        N: int) -> None:  # fmt: skip
    """acados_template's solver options of ``config`` and ``folded`` on ``opts`` (an
    AcadosOcpOptions), for horizon ``N``."""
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
    :mod:`solvers.peers.acados_codegen`). The code
    depends on the problem's structure only (``problem.parametric``, horizon, bounds, the
    state's size), never on ``theta``; ``folded`` writes runtime options into it too (the
    tests' reference: the same solver with its options generated, not set)."""
    key = (repr(structure_key(problem.spec)), repr(config), repr(folded), str(CACHE))
    if key in _BUILT and _BUILT[key].is_file():
        return _BUILT[key]
    install = environment()
    libs = private_libraries()

    ocp = build_ocp(problem, config, folded)
    solver = "acados-rti" if config.rti else "acados-sqp"
    tag = f"acados_{solver[7:]}_N{problem.N}"
    defines = ("-DACADOS_WITH_QPOASES",) if "QPOASES" in config.qp_solver else ()
    links = tuple(str(libs / renamed(n)) for n in LIBRARIES)
    extra = (*defines, "-std=c99", *links, "-lm", f"-Wl,--disable-new-dtags,-rpath,{libs}")
    with tempfile.TemporaryDirectory(prefix="mompc-acados-") as tmp:
        ocp.code_export_directory = str(Path(tmp, "c_generated_code"))
        cwd = os.getcwd()
        try:
            with quiet():
                generated_from, render = generate_unrendered(ocp, Path(tmp, f"{MODEL}.json"))
            recipe = hashlib.sha256(
                (generated_from + " ".join(extra)).encode() + GLUE.read_bytes()
            ).hexdigest()[:16]
            known = recipe_library(tag, recipe)
            if known is not None:
                _BUILT[key] = known
                return known
            with quiet():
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
