"""Barrier-function Pontryagin solver of the paper (Shen, Shi, Buckham, section IV-A).

Log barriers with weight ``gamma`` on all eight input bounds turn the input-constrained OCP
into an unconstrained one whose discrete PMP conditions are, for this problem (a plain-sum
cost, docs/solvers.md)::

    xi_{k+1} = h_d(xi_k, w_k),                      xi_0 = measured state
    lam_N    = dE/dxi_N
    lam_k    = dl_k/dxi_k + (dh_d/dxi_k)^T lam_{k+1}
    H_w,k    = dl_k/dw_k + (dh_d/dw_k)^T lam_{k+1} - gamma db/dw_k  (+ dE/dw_{N-1} at k = N-1)

with ``l_k = alpha L_1 + (1 - alpha) L_2`` and ``E = alpha E_1 + (1 - alpha) E_2`` (E_1 also
depends on the last stage's v_s). ``F(U) = [H_w,0; ...; H_w,N-1] = 0`` is solved for the
whole input sequence by Newton's method with the exact Jacobian ``dF/dU`` (the Hessian of the
reduced barrier objective), a fraction-to-boundary rule that keeps every iterate strictly
inside the bounds, and an Armijo line search on the barrier objective

    Phi(U) = alpha J_1 + (1 - alpha) J_2 - gamma sum_k b(w_k).

The iteration's evaluations are compiled CasADi functions of ``(xi0, U, alpha, mu)``
(:mod:`solvers.pmp.graphs`); the loop around them (the warm or cold start, the inertia
correction, the line search, the time budget and the status) is the C controller
``pmp_controller.c``, built per problem and called once per solve
(:mod:`solvers.pmp.native`), the same file the standalone export ships. Two linear
algebras are offered:
``riccati`` (default; :mod:`solvers.pmp.riccati`, O(N)) and ``dense`` (the 4N x 4N
Jacobian ``dF/dU`` by AD and a Cholesky solve by scipy's LAPACK, whose routines the C is
handed, O(N^2) to build and O(N^3) to solve; its SX graph grows as N^2 and takes minutes
to compile beyond N = 20).

Where the exact Newton matrix is not positive definite (far from a solution: the residuals'
and the costates' curvature), the Riccati solver takes the Gauss-Newton step instead
(:func:`solvers.pmp.riccati.build_riccati_newton` with ``gauss_newton``), a descent
direction of ``Phi`` by construction; the dense one, and ``indefinite="shift"``, shift the
exact matrix by ``mu`` until it is positive definite (IPOPT's inertia correction).

The lifted iteration (``lifted``, the default with the Riccati step; in the solves
warm-started from the previous sampling instant's, a cold solve runs the plain iteration:
from far starts the two reach different local minima). The single-shooting
costates of an iterate carry its rollout's errors back through the dynamics, and over a
long horizon they are far from the optimal ones, so that the exact Newton matrix built
with them is indefinite and the solve crawls by Gauss-Newton steps (docs/solvers.md,
"pmp"). The costate curvature ``lam^T d^2 h_d`` of the Newton matrix takes instead the
costates that the previous step's subproblem predicts (``lam + t dlam``, the multipliers
a multiple-shooting SQP carries), and at a warm start the previous solve's, advanced by
one stage, which are much nearer the optimal ones. The residual ``F`` stays the exact gradient of
``Phi``: the solution and the convergence test are those of the plain iteration. The line
search's trial points and the warm start are closed-loop rollouts under the step's
Riccati gains (:mod:`solvers.pmp.feedback`), which keep the states near the predicted
ones. ``lifted=False`` is the plain single-shooting Newton step (the rollout's costates,
trial points ``U + t d``, the shifted warm start).

Every function is built from the problem's parametric functions
(:class:`solvers.pmp.barrier.BarrierModel`) with the runtime parameters ``theta`` (the path's
and the vehicle's coefficients, the desired surge) as its last
input, and the controller is given ``problem.theta`` at set-up: scenarios that differ only in
``theta`` share the graphs and the compiled library (docs/solvers.md, "Compiled code").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

import casadi as ca
import numpy as np

from formulations.numeric import BufferedFunction
from formulations.problem import Problem
from solvers.base import BUDGET_USE, CORE_TIME, FloatArray, SolveResult, Status, check_time_budget
from solvers.compiled import compile_located
from solvers.exportable import NativeController
from solvers.pmp.barrier import barrier_model
from solvers.pmp.feedback import FRACTION_TO_BOUNDARY, build_trial, build_warm_start
from solvers.pmp.graphs import (
    ARMIJO,
    COLD_START_FRACTION,
    DENSE_OPTIMISATION,
    GAUSS_NEWTON,
    LINE_SEARCH_TRIALS,
    MU_FIRST,
    MU_GROWTH,
    MU_MAX,
    RICCATI_OPTIMISATION,
    WARM_START_FRACTION,
    build_iteration,
    build_sweep,
)
from solvers.pmp.native import CONTROLLER_SOURCE, NativePmp, Outcome, build_controller
from solvers.pmp.riccati import build_riccati_newton
from solvers.warmstart import cold_start, initial_inputs, strictly_inside

REASONS: tuple[tuple[Status, str], ...] = (
    (Status.SUCCESS, "converged"),
    (Status.SUCCESS, "step budget used (residual before last step)"),
    (Status.ITERATION_LIMIT, "iteration limit"),
    (Status.DEADLINE, "time budget: last accepted iterate"),
    (Status.NUMERICAL_ERROR, "non-finite residual"),
    (Status.NUMERICAL_ERROR, "Newton matrix not positive definite"),
    (Status.NUMERICAL_ERROR, "line search failed"),
)
"""Status and message by the controller's ``enum mompc_reason`` (pmp_controller.h)."""


@dataclass(frozen=True)
class RiccatiWarmStart:
    """What a Riccati solve leaves for the next one (:attr:`SolveResult.warm`): the stage
    gains ``K`` (flat column-major (4, 7N)) of its last direction, the costate estimates
    ``costates`` (flat column-major (7, N-1), ``lam_1 .. lam_{N-1}``) at the returned
    inputs, and the exponent ``grid`` of its first iteration's shift (-1: none), where the
    next solve's search for it starts."""

    K: FloatArray
    costates: FloatArray
    grid: int


LinearSolver = Literal["riccati", "dense"]
Indefinite = Literal["gauss-newton", "shift"]


@dataclass
class PmpNewtonSolver:
    """Barrier PMP solved by damped Newton on ``H_w(U) = 0``.

    Parameters
    ----------
    gamma : float
        Barrier weight (paper: 1e-4).
    step_tol : float
        Converged when the Newton step is below ``step_tol`` of every input's range: near the
        solution the step is the distance to it (quadratic convergence), and it remains
        resolvable where the residual has reached its round-off floor (~1e-10 relative).
    max_iter : int
        Newton iterations per solve: room for the cold solves from far starts, at no cost
        where a solve converges sooner (docs/solvers.md, "pmp").
        With ``realtime`` the budget is the method: the solve returns after ``max_iter``
        steps with status SUCCESS and ``info`` holds the residual measured before the last
        step (no extra evaluation is spent after it).
    realtime : bool
        The real-time variant ``pmp-rt``.
    linear_solver : {"riccati", "dense"}
        How the Newton system is solved (see the module docstring).
    indefinite : {"gauss-newton", "shift"}
        What replaces a Newton matrix that is not positive definite (Riccati only): the
        Gauss-Newton step, a descent direction that converges over long horizons where the
        shift's gradient-like steps stall, or the shift. ``pmp-rt`` keeps the shift: its
        one step per instant, taken in full from where the exact matrix is indefinite,
        runs its thrusts onto their bounds with the Gauss-Newton step (docs/solvers.md,
        "pmp").
    lifted : bool
        Riccati only: the lifted Newton iteration of the module docstring (the Hessian's
        costates carried over, closed-loop trial points and warm start) in the solves
        warm-started from the previous sampling instant's solve of this solver; a cold
        solve, or one from another starting point, runs the plain iteration. False: the
        plain single-shooting Newton step throughout (the rollout's costates, trial points
        ``U + t d``, the shifted warm start). ``pmp-rt`` is plain: its one step per instant
        is the plain Newton step of the paper.
    compiled : bool
        Compile the functions that Python evaluates (those of the C/GMRES subclass) to C
        (see :mod:`solvers.compiled`); the Newton loop is the C controller either way.

    Under a time budget (:meth:`set_time_budget`) a solve starts another Newton iteration
    only while the time so far plus its longest iteration fits in the budget; otherwise it
    returns the last accepted iterate (strictly inside the bounds, as every iterate) with
    status DEADLINE. ``realtime`` takes its one step regardless.
    """

    option_units: ClassVar[dict[str, str]] = {
        "gamma": "cost",
        "step_tol": "fraction of each input's range",
        "max_iter": "Newton iterations",
        "realtime": "-",
        "linear_solver": "-",
        "indefinite": "-",
        "lifted": "-",
        "compiled": "-",
    }
    """Each option's unit (solvers.describe)."""

    gamma: float = 1e-4
    step_tol: float = 1e-9
    max_iter: int = 300
    realtime: bool = False
    linear_solver: LinearSolver = "riccati"
    indefinite: Indefinite = "gauss-newton"
    lifted: bool = True
    compiled: bool = True
    name: str = "pmp"
    _problem: Problem | None = field(default=None, repr=False)
    _evaluation: str = field(default="interpreted", repr=False)
    _library: Path | None = field(default=None, repr=False)
    _budget: float | None = field(default=None, repr=False)

    python_functions: ClassVar[bool] = False
    """Whether :meth:`setup` also loads the functions Python evaluates (``residual``,
    ``merit``, ``states``: the C/GMRES subclass's)."""

    def set_time_budget(self, seconds: float | None) -> None:
        """Wall time (s) a solve may take (None: no budget); see the class docstring."""
        self._budget = check_time_budget(seconds)

    @property
    def library(self) -> Path | None:
        """The C controller's library after :meth:`setup`: one per linear algebra, option
        set and problem structure, whatever the runtime parameters ``theta``."""
        return self._library

    @property
    def _lifting(self) -> bool:
        """The lifted iteration is in use (Riccati with ``lifted``)."""
        return self.lifted and self.linear_solver == "riccati"

    def settings(self) -> dict[str, Any]:
        return {
            "gamma": self.gamma, "step_tol": self.step_tol, "max_iter": self.max_iter,
            "realtime": self.realtime, "linear_solver": self.linear_solver,
            "indefinite": self.indefinite if self.linear_solver == "riccati" else "shift",
            "lifted": self._lifting, "evaluation": self._evaluation, "jacobian": "exact",
            "fraction_to_boundary": FRACTION_TO_BOUNDARY,
        }  # fmt: skip

    def setup(self, problem: Problem) -> None:
        if self.linear_solver not in ("riccati", "dense"):
            raise ValueError(
                f"linear_solver: expected riccati or dense, got {self.linear_solver!r}"
            )
        if self.indefinite not in ("gauss-newton", "shift"):
            raise ValueError(f"indefinite: expected gauss-newton or shift, got {self.indefinite!r}")
        self._problem = problem
        self._theta = np.array(problem.theta, dtype=float)
        self._width = np.tile(problem.ub - problem.lb, problem.N)
        self._lb = np.tile(problem.lb, problem.N)
        self._ub = np.tile(problem.ub, problem.N)
        graphs = self._functions(problem)
        tag = f"pmp_{self.linear_solver}_N{problem.N}"
        self._library = build_controller(f"{tag}_controller", self._native(problem, graphs),
                                         problem)  # fmt: skip
        self._controller = NativePmp(self._library, problem,
                                     dense=self.linear_solver == "dense")  # fmt: skip
        self._evaluation = "C controller, gcc -O2"
        if self.python_functions:
            self._load_python_functions(tag, graphs)

    def _load_python_functions(self, tag: str, graphs: dict[str, ca.Function]) -> None:
        """The functions Python evaluates, compiled where ``compiled`` (their library the
        one of the same tag and graphs as ever)."""
        roles = {role: graphs[role] for role in ("residual", "merit", "states")}
        funcs = list(roles.values())
        if self.compiled:
            level = DENSE_OPTIMISATION if self.linear_solver == "dense" else RICCATI_OPTIMISATION
            funcs = compile_located(tag, funcs, level).functions
        fn = {role: BufferedFunction(f) for role, f in zip(roles, funcs, strict=True)}
        self._residual, self._merit, self._states = fn["residual"], fn["merit"], fn["states"]

    def _functions(self, problem: Problem) -> dict[str, ca.Function]:
        """The CasADi graphs by role: ``iteration`` (Riccati:
        :func:`solvers.pmp.graphs.build_iteration`; dense: the dense Jacobian),
        ``residual``, ``merit`` and ``states`` (:func:`solvers.pmp.graphs.build_sweep`),
        with the lifted iteration ``trial`` (:func:`solvers.pmp.feedback.build_trial`) and
        ``warm_start`` (:func:`solvers.pmp.feedback.build_warm_start`), and where it is
        the fallback ``gauss_newton_iteration``; each with the runtime parameters
        ``theta`` as its last input (built from :func:`solvers.pmp.barrier.barrier_model`,
        shared by the problems that differ only in ``theta``)."""
        model = barrier_model(problem)
        dense = self.linear_solver == "dense"
        sweep = build_sweep(model, dense_jacobian=dense)
        funcs: dict[str, ca.Function] = {}
        trial = build_trial(model) if self._lifting else None
        if dense:
            assert sweep.jacobian is not None
            funcs["iteration"] = sweep.jacobian
        else:
            newton = build_riccati_newton(model)
            funcs["iteration"] = build_iteration(newton, trial, sweep, model)
        funcs.update(residual=sweep.residual, merit=sweep.merit, states=sweep.states)
        if trial is not None:
            funcs["trial"] = trial
            funcs["warm_start"] = build_warm_start(model)
        if not dense and self.indefinite == "gauss-newton":
            gn = build_riccati_newton(model, gauss_newton=True)
            funcs["gauss_newton_iteration"] = build_iteration(gn, trial, sweep, model)
        return funcs

    def native_controller(self, problem: Problem) -> NativeController:
        """This solver's step as standalone C (:mod:`solvers.exportable`): the iteration,
        merit, states and (lifted) trial and warm-start functions as :meth:`setup` builds
        them, the speed reference (cold start), each with the runtime parameters ``theta``
        as its last input, ``problem.theta`` as the constant ``THETA``, and
        ``pmp_controller.c``, the solve's loop."""
        if self.linear_solver != "riccati":
            raise ValueError(f"{self.name}: only the Riccati linear algebra is exported, got "
                             f"linear_solver={self.linear_solver!r}")  # fmt: skip
        return self._native(problem, self._functions(problem))

    def _native(self, problem: Problem, graphs: dict[str, ca.Function]) -> NativeController:
        """The controller of ``graphs``: the functions the C calls and its constants."""
        # the residual's norm comes with the iteration: no residual function
        wanted = ("iteration", "merit", "states", "trial", "warm_start", "gauss_newton_iteration")
        functions = {role: graphs[role] for role in wanted if role in graphs}
        functions["speed_reference"] = problem.parametric.speed_reference
        constants: dict[str, float | int | bool | tuple[float, ...]] = {
            "N_THETA": len(problem.theta), "THETA": tuple(float(v) for v in problem.theta),
            "GAMMA": self.gamma, "STEP_TOL": self.step_tol, "MAX_ITER": self.max_iter,
            "REALTIME": self.realtime, "LIFTED": self._lifting,
            "DENSE": self.linear_solver == "dense",
            "GAUSS_NEWTON_FALLBACK": "gauss_newton_iteration" in graphs,
            "ARMIJO": ARMIJO, "LINE_SEARCH_TRIALS": LINE_SEARCH_TRIALS,
            "FRACTION_TO_BOUNDARY": FRACTION_TO_BOUNDARY, "MU_FIRST": MU_FIRST,
            "MU_GROWTH": MU_GROWTH, "MU_MAX": MU_MAX, "GAUSS_NEWTON_MU": GAUSS_NEWTON,
            "COLD_START_FRACTION": COLD_START_FRACTION,
            "WARM_START_FRACTION": WARM_START_FRACTION, "BUDGET_USE": BUDGET_USE,
        }  # fmt: skip
        return NativeController(CONTROLLER_SOURCE, functions, constants)

    def reset(self) -> None:
        """Nothing is kept between solves."""

    def initial_guess(self, xi0: FloatArray, warm_start: SolveResult | None,
                      shift: bool = True) -> FloatArray:  # fmt: skip
        """The warm start's inputs (shifted by one stage if ``shift``; already interior),
        or the interior cold start; (N, 4)."""
        p = self._problem
        assert p is not None
        if warm_start is None:
            return strictly_inside(p, cold_start(p, xi0)[1], fraction=COLD_START_FRACTION)
        return strictly_inside(p, initial_inputs(warm_start, shift), fraction=WARM_START_FRACTION)

    def _previous(self, warm_start: SolveResult | None) -> RiccatiWarmStart | None:
        """What the previous solve of this solver left, if ``warm_start`` is one."""
        previous = warm_start.warm if warm_start is not None else None
        return previous if isinstance(previous, RiccatiWarmStart) else None

    def residual_norm(self, F: FloatArray, phi: float) -> float:
        """``max_i |F_i| (ub_i - lb_i) / max(1, |Phi|)``: the relative stationarity measure."""
        return float(np.max(np.abs(F) * self._width)) / max(1.0, abs(phi))

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        """One call of the C controller (``mompc_solve``) from ``xi0``: warm-started from
        ``warm_start`` (its inputs and states; its gains, costates and shift exponent where
        it is a solve of this solver), shifted by one stage where ``shift``."""
        if self._problem is None:
            raise RuntimeError("PmpNewtonSolver.solve called before setup")
        previous = self._previous(warm_start)
        warm = None if warm_start is None else (warm_start.x, warm_start.states)
        carried = None if previous is None else (previous.K, previous.costates, previous.grid)
        out = self._controller.solve(np.asarray(xi0, dtype=float), alpha, warm, carried,
                                     shift, self._budget)  # fmt: skip
        return self._from_controller(out)

    @staticmethod
    def _from_controller(out: Outcome) -> SolveResult:
        """The SolveResult of one controller call."""
        status, message = REASONS[out.reason]
        warm = None if out.carried is None else RiccatiWarmStart(*out.carried)
        info = {"residual": out.residual, "newton_step": out.newton_step,
                "gauss_newton_steps": float(out.gauss_newton_steps),
                CORE_TIME: out.seconds}  # fmt: skip
        return SolveResult(x=out.inputs, states=out.states, fun=out.objective, status=status,
                           nit=out.iterations, message=message, info=info, warm=warm)  # fmt: skip

    def _result(self, xi0: FloatArray, u: FloatArray, phi: float, status: Status, message: str,
                nit: int, info: dict[str, float], states: FloatArray | None = None,
                warm: RiccatiWarmStart | None = None) -> SolveResult:  # fmt: skip
        """Package ``u`` (flat, stage-major) with its predicted states (``states``, flat
        column-major (7, N+1), when already evaluated at ``u``; else by the states
        function) and what the next solve starts from (``warm``)."""
        assert self._problem is not None
        nx, nu = self._problem.nx, self._problem.nu
        flat = self._states(xi0, u, self._theta)[0] if states is None else states
        X = flat.reshape(-1, nx)  # column-major (7, N+1) -> (N+1, 7)
        return SolveResult(x=u.reshape(-1, nu).copy(), states=X.copy(), fun=phi, status=status,
                           nit=nit, message=message, info=info, warm=warm)  # fmt: skip
