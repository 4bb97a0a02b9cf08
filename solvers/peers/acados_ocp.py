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

The code that acados_template generates, with ``acados_step.c`` beside this module (one
controller step in one C call), is built with gcc into the suite's compile cache
(:mod:`solvers.peers.acados_build`).
The options that acados reads at every solve (:class:`AcadosRuntime`: the tolerances, the
line search, the Levenberg-Marquardt term, the QP warm start) and the partial condensing
horizon (the solver is made again for it) are set on the created solver, not generated: one
library per problem structure, horizon and :class:`AcadosConfig` serves every value.
The wheel's shared libraries are loaded from a private copy (:mod:`solvers.peers.acados_install`).
"""

from __future__ import annotations

import ctypes
import dataclasses
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from formulations.errors import ConfigError
from formulations.numeric import BufferedFunction
from formulations.problem import Problem
from solvers.base import FloatArray, SolveResult, Status
from solvers.peers.acados_build import (
    GLOBALIZATIONS,
    HPIPM_MODES,
    QP_SOLVERS,
    REGULARIZATIONS,
    STAT_TOL_FACTOR,
    AcadosConfig,
    AcadosRuntime,
    build_library,
    runtime_options,
)
from solvers.warmstart import initial_trajectory, within_bounds

NSTATS = 8
QPOASES_MAX_N = 10
"""The longest horizon at which ``acados-sqp`` takes qpOASES on the fully condensed exact
Hessian; beyond it the condensed QP fails and HPIPM takes over (docs/solvers.md, "acados-rti
and acados-sqp")."""
REDUCED_PROJECTION_MAX_N = 40
"""The longest horizon at which ``acados-sqp`` projects the reduced Hessian
(PROJECT_REDUC_HESS); beyond it, the stage blocks (PROJECT), on which the first QP from the
paper's initial state does not fail (docs/solvers.md, "acados-rti and acados-sqp")."""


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


ACADOS_STATUS = {0: Status.SUCCESS, 1: Status.NUMERICAL_ERROR, 2: Status.ITERATION_LIMIT,
                 3: Status.NUMERICAL_ERROR, 4: Status.FAILED}  # fmt: skip
"""acados's return codes (ACADOS_SUCCESS, ACADOS_NAN_DETECTED, ACADOS_MAXITER,
ACADOS_MINSTEP, ACADOS_QP_FAILURE) as the suite's statuses."""


def _status(code: int) -> Status:
    return ACADOS_STATUS.get(code, Status.FAILED)
