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

The Newton step comes from one compiled CasADi function of ``(xi0, U, alpha, mu)``, with no
Python loop over stages at solve time. Two linear algebras are offered:
``riccati`` (default; :mod:`solvers.pmp_riccati`, O(N)) and ``dense`` (the 4N x 4N
Jacobian ``dF/dU`` by AD and a Cholesky solve, O(N^2) to build and O(N^3) to solve; its
SX graph grows as N^2 and takes minutes to compile beyond N = 20).

Where the exact Newton matrix is not positive definite (far from a solution: the residuals'
and the costates' curvature), the Riccati solver takes the Gauss-Newton step instead
(:func:`solvers.pmp_riccati.build_riccati_newton` with ``gauss_newton``), a descent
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
Riccati gains (:mod:`solvers.pmp_feedback`), which keep the states near the predicted
ones. ``lifted=False`` is the plain single-shooting Newton step (the rollout's costates,
trial points ``U + t d``, the shifted warm start).

Every function is built from the problem's parametric functions
(:class:`solvers.barrier.BarrierModel`) with the runtime parameters ``theta`` (the path's
and the vehicle's coefficients, the desired surge) as its last
input, and the solver passes ``problem.theta`` at every call: scenarios that differ only in
``theta`` share the graphs and the compiled library (docs/solvers.md, "Compiled code").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

import casadi as ca
import numpy as np
import scipy.linalg.lapack as lapack

from formulations.graph_memo import per_process
from formulations.numeric import BufferedFunction
from formulations.problem import Problem
from solvers.barrier import BarrierModel, barrier_model, barrier_stage_cost, weighted_terminal_cost
from solvers.base import FloatArray, SolveResult, Status, Stopwatch, check_time_budget
from solvers.compiled import compile_located
from solvers.exportable import NATIVE, NativeController
from solvers.pmp_feedback import FRACTION_TO_BOUNDARY, build_trial, build_warm_start
from solvers.pmp_riccati import build_riccati_newton
from solvers.warmstart import cold_start, initial_inputs, strictly_inside

ARMIJO = 1e-4
"""Sufficient-decrease constant of the backtracking line search."""
LINE_SEARCH_TRIALS = 40
"""Step lengths tried (halving) before the line search fails."""
COLD_START_FRACTION = 1e-3
"""The cold start's inputs are moved this fraction of each range inside the bounds."""
WARM_START_FRACTION = 1e-9
"""The shifted warm start's inputs are kept this fraction of each range inside the bounds."""
RICCATI_OPTIMISATION = "-O2"
"""gcc level of the Riccati step's functions (MX graphs over stage kernels at every N)."""
DENSE_OPTIMISATION = "-Og"
"""gcc level of the dense Newton step's functions (its Jacobian a flat SX graph): as fast
as -O1 for less gcc time (docs/solvers.md, pmp)."""


@dataclass(frozen=True)
class BarrierSweep:
    """Compiled functions of the barrier PMP conditions of one problem.

    ``residual(xi0, U (4, N), alpha, gamma, theta) -> F (4N,)`` (stage-major:
    ``F[4k + j] = H_w,k[j]``), ``merit(xi0, U, alpha, gamma, theta) -> Phi``,
    ``states(xi0, U, theta) -> X (7, N+1)`` and, when built, ``jacobian(xi0, U, alpha,
    gamma, theta) -> (F, dF/dU (4N, 4N), Phi)`` for the dense Newton step (``gamma`` the
    barrier weight, ``theta`` the runtime parameters).
    """

    residual: ca.Function
    merit: ca.Function
    states: ca.Function
    jacobian: ca.Function | None = None


@per_process
def build_sweep(model: BarrierModel, dense_jacobian: bool = False) -> BarrierSweep:
    """Transcribe ``model`` into the PMP sweep functions (untimed, part of setup): each
    pass a CasADi ``mapaccum``/``map`` over one stage kernel (the compiled code holds each
    kernel once), the dense Jacobian by AD of their flat SX expansion. The barrier weight
    ``gamma`` and the runtime parameters ``theta`` are the last inputs of the functions
    that need them."""
    N, nx, nu = model.N, model.nx, model.nu
    f = model.functions
    xi, w, lam_next = ca.SX.sym("xi", nx), ca.SX.sym("w", nu), ca.SX.sym("lam", nx)
    sr, vsr, alpha = ca.SX.sym("s_r"), ca.SX.sym("v_sr"), ca.SX.sym("alpha")
    gamma, theta = ca.SX.sym("gamma"), ca.SX.sym("theta", model.n_theta)
    ell = barrier_stage_cost(model, xi, w, sr, vsr, alpha, gamma, theta)  # l_k - gamma b(w_k)
    E = weighted_terminal_cost(model, xi, w, sr, vsr, alpha, theta)
    x_next = f.step(xi, w, theta)
    # Discrete Hamiltonian H_k = l_k - gamma b(w_k) + lam_{k+1}^T h_d(xi_k, w_k).
    H = ell + ca.dot(lam_next, x_next)
    stage = ca.Function("pmp_stage", [lam_next, xi, w, sr, vsr, alpha, gamma, theta],
                        [ca.gradient(H, xi), ca.gradient(H, w)])  # fmt: skip
    terminal = ca.Function("pmp_terminal", [xi, w, sr, vsr, alpha, theta],
                           [ca.gradient(E, xi), ca.gradient(E, w)])  # fmt: skip
    stage_phi = ca.Function("pmp_stage_phi", [xi, w, sr, vsr, alpha, gamma, theta], [ell])
    terminal_phi = ca.Function("pmp_terminal_phi", [xi, w, sr, vsr, alpha, theta], [E])

    xi0, U, a = ca.MX.sym("xi0", nx), ca.MX.sym("U", nu, N), ca.MX.sym("alpha")
    g, th = ca.MX.sym("gamma"), ca.MX.sym("theta", model.n_theta)
    s_r, v_sr = f.speed_reference(xi0[6], th)
    a_row, g_row, th_row = ca.repmat(a, 1, N), ca.repmat(g, 1, N), ca.repmat(th, 1, N)
    X = ca.horzcat(xi0, f.step.mapaccum("pmp_rollout", N)(xi0, U, th_row))
    phi = terminal_phi(X[:, N], U[:, N - 1], s_r[N], v_sr[N], a, th) + ca.sum2(
        stage_phi.map("pmp_phi", "serial", N, [], [])(
            X[:, :N], U, s_r[:, :N], v_sr[:, :N], a_row, g_row, th_row
        )
    )
    lam_N, E_w = terminal(X[:, N], U[:, N - 1], s_r[N], v_sr[N], a, th)
    rev = list(range(N - 1, -1, -1))
    _, Hw_rev = stage.mapaccum("pmp_costates", N)(
        lam_N, X[:, rev], U[:, rev], s_r[:, rev], v_sr[:, rev], a_row, g_row, th_row
    )
    Hw = Hw_rev[:, rev]
    F = ca.vec(ca.horzcat(Hw[:, : N - 1], Hw[:, N - 1] + E_w))
    args, names = [xi0, U, a, g, th], ["xi0", "U", "alpha", "gamma", "theta"]
    residual = ca.Function("pmp_residual", args, [F], names, ["F"])
    merit = ca.Function("pmp_merit", args, [phi], names, ["phi"])
    jacobian = None
    if dense_jacobian:
        xs, Us, As = ca.SX.sym("xi0", nx), ca.SX.sym("U", nu, N), ca.SX.sym("alpha")
        Gs, Ts = ca.SX.sym("gamma"), ca.SX.sym("theta", model.n_theta)
        F_sx = residual.expand()(xs, Us, As, Gs, Ts)
        phi_sx = merit.expand()(xs, Us, As, Gs, Ts)
        jacobian = ca.Function("pmp_dense_jacobian", [xs, Us, As, Gs, Ts],
                               [F_sx, ca.densify(ca.jacobian(F_sx, ca.vec(Us))), phi_sx],
                               names, ["F", "dF", "phi"], {"cse": True})  # fmt: skip
    return BarrierSweep(
        residual=residual, merit=merit,
        states=ca.Function("pmp_states", [xi0, U, th], [X], ["xi0", "U", "theta"], ["X"]),
        jacobian=jacobian,
    )  # fmt: skip


@per_process
def build_iteration(step: ca.Function, trial: ca.Function | None, sweep: BarrierSweep,
                    model: BarrierModel) -> ca.Function:  # fmt: skip
    """One Newton iteration's evaluations as one function: ``(xi0, U (4, N), alpha, mu,
    Lam_h (7, N-1), lifted, gamma, theta) -> (F, d, phi, min_pivot, t, phi_trial, X,
    X_trial, residual, step, slope, U_trial, K, dX, Lam, dLam)``.

    ``step`` is a Riccati Newton step (:func:`solvers.pmp_riccati.build_riccati_newton`,
    whose arguments ``Lam_h``, ``lifted`` and outputs ``K``, ``dX``, ``Lam``, ``dLam`` are
    passed through; ``theta`` the runtime parameters), ``trial`` the trial point
    (:func:`solvers.pmp_feedback.build_trial`: closed loop where ``lifted`` is 1,
    ``U + t d`` otherwise) or None for ``U + t d`` by the merit and states functions of
    ``sweep``; ``t`` is the
    fraction-to-boundary step length of ``d`` (:func:`max_interior_step`), ``U_trial``
    (4, N), ``phi_trial`` and ``X_trial`` (7, N+1) the trial point of step length ``t``, its
    barrier objective and states (the line search's first trial, accepted at almost every
    iteration), ``X`` the predicted states at ``U``: a converged or accepted iterate needs
    no further call. ``residual`` is :meth:`PmpNewtonSolver.residual_norm` of ``F``,
    ``step`` the largest ``|d|`` as a fraction of its input's range, ``slope`` ``F^T d``.
    """
    N, nx, nu = model.N, model.nx, model.nu
    lb_stage, ub_stage = model.bounds()
    xi0, U = ca.MX.sym("xi0", nx), ca.MX.sym("U", nu, N)
    a, m = ca.MX.sym("alpha"), ca.MX.sym("mu")
    Lam_h, lifted, g = ca.MX.sym("Lam_h", nx, N - 1), ca.MX.sym("lifted"), ca.MX.sym("gamma")
    th = ca.MX.sym("theta", model.n_theta)
    F, d, phi, pivot, X, K, _, dX, Lam, dLam = step(xi0, U, a, m, Lam_h, lifted, g, th)
    u = ca.vec(U)
    lb, ub = ca.DM(np.tile(lb_stage, N)), ca.DM(np.tile(ub_stage, N))
    safe = ca.if_else(d == 0, 1.0, d)
    to_bound = ca.if_else(d > 0, (ub - u) / safe, ca.if_else(d < 0, (lb - u) / safe, ca.inf))
    t = ca.fmin(1.0, FRACTION_TO_BOUNDARY * ca.mmin(to_bound))
    if trial is not None:
        # closed loop where lifted, U + t d otherwise
        U_trial, phi_trial, X_trial = trial(
            xi0, U, X, lifted * K, ca.reshape(d, nu, N), dX, t, a, g, th
        )
    else:
        U_trial = ca.reshape(u + t * d, nu, N)
        phi_trial = sweep.merit(xi0, U_trial, a, g, th)
        X_trial = sweep.states(xi0, U_trial, th)
    width = ca.DM(np.tile(ub_stage - lb_stage, N))
    residual = ca.mmax(ca.fabs(F) * width) / ca.fmax(1.0, ca.fabs(phi))
    return ca.Function(
        f"{step.name()}_iteration", [xi0, U, a, m, Lam_h, lifted, g, th],
        [F, d, phi, pivot, t, phi_trial, X, X_trial, residual, ca.mmax(ca.fabs(d) / width),
         ca.dot(F, d), U_trial, K, dX, Lam, dLam],
        ["xi0", "U", "alpha", "mu", "Lam_h", "lifted", "gamma", "theta"],
        ["F", "d", "phi", "min_pivot", "t", "phi_trial", "X", "X_trial", "residual", "step",
         "slope", "U_trial", "K", "dX", "Lam", "dLam"],
    )  # fmt: skip


def max_interior_step(U: FloatArray, d: FloatArray, lb: FloatArray, ub: FloatArray) -> float:
    """Largest t <= 1 with ``U + t d`` keeping ``FRACTION_TO_BOUNDARY`` of every bound gap."""
    with np.errstate(divide="ignore", invalid="ignore"):
        to_ub = np.where(d > 0, (ub - U) / d, np.inf)
        to_lb = np.where(d < 0, (lb - U) / d, np.inf)
    return float(min(1.0, FRACTION_TO_BOUNDARY * np.min(np.minimum(to_ub, to_lb))))


def dense_direction(
    H: FloatArray, F: FloatArray, width: FloatArray, mu: float
) -> FloatArray | None:
    """``d`` from ``(D H D + mu I) D^-1 d = -D F`` with D = diag(width), or None if the
    matrix is not positive definite (Cholesky fails)."""
    Hs = H * width[:, None] * width[None, :]
    if mu:
        Hs = Hs + mu * np.eye(Hs.shape[0])
    factor, info = lapack.dpotrf(Hs, lower=0)
    if info != 0:
        return None
    d, _ = lapack.dpotrs(factor, -F * width)
    step: FloatArray = np.asarray(d, dtype=float) * width
    return step


MU_FIRST, MU_GROWTH, MU_MAX = 1e-2, 8.0, 1e14
"""Inertia correction in range-scaled units (the scaled Hessian's diagonal is ~1e2-1e10
here): when the Newton matrix is not positive definite, mu is the smallest of
``mu_0 MU_GROWTH^j`` (j = 0, 1, ...; at most MU_MAX) that makes it positive definite, with
``mu_0`` a third of the last successful value or MU_FIRST (after IPOPT's rule)."""

GAUSS_NEWTON = -1.0
"""The ``mu`` that :meth:`PmpNewtonSolver.newton_step` reports for a Gauss-Newton direction."""


@dataclass
class NewtonIterate:
    """One Newton iteration's evaluations at the current inputs: residual ``F`` (4N,),
    direction ``d`` (None if no positive definite matrix was found), barrier objective
    ``phi``, the regularisation ``mu`` used, and (Riccati) the fraction-to-boundary step
    ``t``, the predicted states (flat, column-major (7, N+1)) at ``U``, the trial point of
    step length ``t`` (its inputs, flat stage-major, objective and states), the residual
    norm, step norm and slope ``F^T d``, the stage gains ``K`` (flat column-major (4, 7N)),
    the linearised state changes ``dX`` (flat column-major (7, N)), the costates ``Lam`` of
    the rollout and
    their predicted changes ``dLam`` (flat column-major (7, N-1)) (see
    :func:`build_iteration`); ``grid`` is the exponent j of a shift ``mu_0 MU_GROWTH^j``.
    With the Riccati step the arrays are views of a compiled function's output buffers:
    valid until the next-but-one evaluation of the same function."""

    F: FloatArray
    d: FloatArray | None
    phi: float
    mu: float
    t: float | None = None
    phi_trial: float | None = None
    X: FloatArray | None = None
    X_trial: FloatArray | None = None
    residual: float | None = None
    step: float | None = None
    slope: float | None = None
    U_trial: FloatArray | None = None
    K: FloatArray | None = None
    dX: FloatArray | None = None
    Lam: FloatArray | None = None
    dLam: FloatArray | None = None
    grid: int = -1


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
        Compile the functions to C (see :mod:`solvers.compiled`).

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

    def set_time_budget(self, seconds: float | None) -> None:
        """Wall time (s) a solve may take (None: no budget); see the class docstring."""
        self._budget = check_time_budget(seconds)

    @property
    def library(self) -> Path | None:
        """The compiled library that holds this solver's functions after :meth:`setup`, None
        when they are interpreted: one per linear algebra, option set and problem
        structure, whatever the runtime parameters ``theta``."""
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
        roles = self._functions(problem)
        funcs = list(roles.values())
        self._library = None
        if self.compiled:
            tag = f"pmp_{self.linear_solver}_N{problem.N}"
            level = DENSE_OPTIMISATION if self.linear_solver == "dense" else RICCATI_OPTIMISATION
            located = compile_located(tag, funcs, level)
            funcs, self._evaluation, self._library = (located.functions, located.note,
                                                      located.library)  # fmt: skip
        compiled = dict(zip(roles, funcs, strict=True))
        fn = {role: BufferedFunction(f) for role, f in compiled.items()}
        self._step_fn = fn["iteration"]
        self._residual, self._merit, self._states = fn["residual"], fn["merit"], fn["states"]
        self._trial = fn.get("trial")
        self._warm_fn = fn.get("warm_start")
        self._gn_fn = fn.get("gauss_newton_iteration")
        # a second buffer per iteration function: an iterate's arrays are views of the
        # buffer's outputs and stay valid while the other buffer is evaluated
        self._spare = {role: BufferedFunction(compiled[role]) for role in
                       ("iteration", "gauss_newton_iteration") if role in compiled}  # fmt: skip
        self._buffers: dict[str, list[BufferedFunction]] = {
            role: [fn[role], spare] for role, spare in self._spare.items()
        }
        self._width = np.tile(problem.ub - problem.lb, problem.N)
        self._lb = np.tile(problem.lb, problem.N)
        self._ub = np.tile(problem.ub, problem.N)
        self._no_costates = np.zeros(problem.nx * (problem.N - 1))
        self._no_gains = np.zeros(problem.nu * problem.nx * problem.N)

    def _functions(self, problem: Problem) -> dict[str, ca.Function]:
        """The CasADi graphs before compilation by role: ``iteration`` (Riccati:
        :func:`build_iteration`; dense: the dense Jacobian), ``residual``, ``merit`` and
        ``states`` (:func:`build_sweep`), with the lifted iteration ``trial``
        (:func:`solvers.pmp_feedback.build_trial`) and ``warm_start``
        (:func:`solvers.pmp_feedback.build_warm_start`), and where it is the fallback
        ``gauss_newton_iteration``; each with the runtime parameters ``theta`` as its last
        input (built from :func:`solvers.barrier.barrier_model`, shared by the problems
        that differ only in ``theta``)."""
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
        """This solver's step as C (:mod:`solvers.exportable`): the iteration, merit,
        states and (lifted) trial and warm-start functions as :meth:`setup` compiles them,
        the speed reference (cold start), each with the runtime parameters ``theta`` as its
        last input, ``problem.theta`` as the constant ``THETA`` the C passes them, and
        ``native/pmp_controller.c``, the logic of :meth:`solve` in C."""
        if self.linear_solver != "riccati":
            raise ValueError(f"{self.name}: only the Riccati linear algebra is exported, got "
                             f"linear_solver={self.linear_solver!r}")  # fmt: skip
        graphs = self._functions(problem)
        # the residual's norm comes with the iteration: no residual function
        wanted = ("iteration", "merit", "states", "trial", "warm_start", "gauss_newton_iteration")
        functions = {role: graphs[role] for role in wanted if role in graphs}
        functions["speed_reference"] = problem.parametric.speed_reference
        constants: dict[str, float | int | bool | tuple[float, ...]] = {
            "N_THETA": len(problem.theta), "THETA": tuple(float(v) for v in problem.theta),
            "GAMMA": self.gamma, "STEP_TOL": self.step_tol, "MAX_ITER": self.max_iter,
            "REALTIME": self.realtime, "LIFTED": self._lifting,
            "GAUSS_NEWTON_FALLBACK": "gauss_newton_iteration" in graphs,
            "ARMIJO": ARMIJO, "LINE_SEARCH_TRIALS": LINE_SEARCH_TRIALS,
            "FRACTION_TO_BOUNDARY": FRACTION_TO_BOUNDARY, "MU_FIRST": MU_FIRST,
            "MU_GROWTH": MU_GROWTH, "MU_MAX": MU_MAX, "GAUSS_NEWTON_MU": GAUSS_NEWTON,
            "COLD_START_FRACTION": COLD_START_FRACTION,
            "WARM_START_FRACTION": WARM_START_FRACTION,
        }  # fmt: skip
        return NativeController(NATIVE / "pmp_controller.c", functions, constants)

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

    def starting_inputs(self, xi0: FloatArray, warm_start: SolveResult | None,
                        shift: bool = True) -> FloatArray:  # fmt: skip
        """Where :meth:`solve` starts, flat stage-major (4N,): lifted and after a solve of
        this solver, the feedback warm start (:func:`solvers.pmp_feedback.build_warm_start`)
        from ``xi0``; otherwise :meth:`initial_guess`."""
        previous = self._previous(warm_start)
        if shift and previous is not None and self._warm_fn is not None:
            assert warm_start is not None
            U0: FloatArray = self._warm_fn(xi0, warm_start.x.T, warm_start.states.T, previous.K,
                                           self._theta)[0]  # fmt: skip
            return U0.copy()
        return self.initial_guess(xi0, warm_start, shift).ravel()

    def starting_costates(self, warm_start: SolveResult | None, shift: bool = True
                          ) -> FloatArray | None:  # fmt: skip
        """The Hessian's costate estimates (flat column-major (7, N-1)) at the first
        iteration: lifted and shifted from a solve of this solver, its estimates advanced by
        one stage (the last repeated); otherwise None (the rollout's, and the solve runs
        the plain iteration)."""
        previous = self._previous(warm_start)
        if previous is None or not self._lifting or not shift:
            return None
        assert self._problem is not None
        L = previous.costates.reshape(self._problem.nx, -1, order="F")
        return np.hstack([L[:, 1:], L[:, -1:]]).ravel(order="F")

    def residual_norm(self, F: FloatArray, phi: float) -> float:
        """``max_i |F_i| (ub_i - lb_i) / max(1, |Phi|)``: the relative stationarity measure."""
        return float(np.max(np.abs(F) * self._width)) / max(1.0, abs(phi))

    def _direction(
        self, xi0: FloatArray, u: FloatArray, alpha: float, mu: float, gauss_newton: bool = False,
        costates: FloatArray | None = None,
    ) -> NewtonIterate:  # fmt: skip
        """The iteration's evaluations at ``u`` with regularisation ``mu`` and (Riccati)
        the Hessian's costate estimates ``costates`` (None: the rollout's); its direction
        None if the Newton matrix is not positive definite."""
        if self.linear_solver == "dense":
            F, dF, phi_arr = self._step_fn(xi0, u, alpha, self.gamma, self._theta)
            d = dense_direction(dF.reshape(F.size, F.size, order="F"), F, self._width, mu)
            return NewtonIterate(F.copy(), d, float(phi_arr[0]), mu)
        role = "gauss_newton_iteration" if gauss_newton and self._gn_fn is not None else "iteration"
        pair = self._buffers[role]
        pair.reverse()  # alternate: the other buffer's iterate stays valid
        lam_h = self._no_costates if costates is None else costates
        (F, d, phi, pivot, t, phi_trial, X, X_trial, res, step, slope, U_trial, K, dX, Lam,
         dLam) = pair[0](xi0, u, alpha, mu, lam_h, float(costates is not None),
                         self.gamma, self._theta)  # fmt: skip
        ok = pivot[0] > 0.0 and math.isfinite(step[0])
        if not ok:
            return NewtonIterate(F, None, float(phi[0]), mu, X=X, Lam=Lam)
        return NewtonIterate(F, d, float(phi[0]), mu, float(t[0]), float(phi_trial[0]), X,
                             X_trial, float(res[0]), float(step[0]), float(slope[0]), U_trial,
                             K, dX, Lam, dLam)  # fmt: skip

    def newton_step(
        self, xi0: FloatArray, u: FloatArray, alpha: float, mu_last: float = 0.0,
        costates: FloatArray | None = None, grid: int = 0,
    ) -> NewtonIterate:  # fmt: skip
        """The Newton iteration at ``u`` with inertia correction: the exact direction (its
        Hessian with the costate estimates ``costates``; None: the rollout's), else the
        Gauss-Newton one (``mu`` reported as :data:`GAUSS_NEWTON`) or, failing that or with
        ``indefinite="shift"``, the exact matrix shifted by the smallest mu of
        :data:`MU_FIRST` (its search starts at the exponent ``grid``, which leaves the
        result unchanged: a larger shift of a positive definite matrix is positive
        definite)."""
        it = self._direction(xi0, u, alpha, 0.0, costates=costates)
        if it.d is not None:
            return it
        if self._gn_fn is not None:
            gn = self._direction(xi0, u, alpha, 0.0, gauss_newton=True)
            if gn.d is not None:
                gn.mu = GAUSS_NEWTON
                return gn
            it = gn
        if not np.all(np.isfinite(it.F)):
            return it
        mu0 = max(MU_FIRST, mu_last / 3.0)
        found: NewtonIterate | None = None
        descending: bool | None = None
        j = max(0, grid)
        while math.ldexp(mu0, 3 * j) <= MU_MAX:  # mu0 MU_GROWTH^j, exactly
            trial = self._direction(xi0, u, alpha, math.ldexp(mu0, 3 * j), costates=costates)
            if trial.d is not None:
                trial.grid, found = j, trial
                if j == 0 or descending is False:
                    break
                descending, j = True, j - 1  # a smaller shift may do
            elif descending:
                break  # the one above is the smallest
            else:
                descending, it, j = False, trial, j + 1
        return found if found is not None else it

    def _trial_point(
        self,
        xi0: FloatArray,
        u: FloatArray,
        it: NewtonIterate,
        t: float,
        alpha: float,
        lifted: bool,
    ) -> tuple[FloatArray, float, FloatArray | None]:
        """The line search's point of step length ``t`` along ``it``: its inputs (flat
        stage-major), barrier objective and predicted states (None where not evaluated).
        ``lifted``: the closed-loop rollout (:mod:`solvers.pmp_feedback`); otherwise
        ``u + t d``."""
        assert it.d is not None
        if t == it.t and it.U_trial is not None and it.phi_trial is not None:
            return it.U_trial, it.phi_trial, it.X_trial  # evaluated with the direction
        if self._trial is not None and it.X is not None and it.K is not None and it.dX is not None:
            K = it.K if lifted else self._no_gains
            U_t, phi_t, X_t = self._trial(xi0, u, it.X, K, it.d, it.dX, t, alpha, self.gamma,
                                          self._theta)  # fmt: skip
            return U_t.copy(), float(phi_t[0]), X_t.copy()
        trial = u + t * it.d
        return trial, float(self._merit(xi0, trial, alpha, self.gamma, self._theta)[0][0]), None

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        if self._problem is None:
            raise RuntimeError("PmpNewtonSolver.solve called before setup")
        xi0 = np.asarray(xi0, dtype=float)
        u = self.starting_inputs(xi0, warm_start, shift)
        costates = self.starting_costates(warm_start, shift)
        lifted = costates is not None  # the lifted iteration: a warm start of this solver
        previous = self._previous(warm_start)
        grid = previous.grid if previous is not None else 0  # where the first shift search starts
        first_grid = -1
        status, message = Status.ITERATION_LIMIT, "iteration limit"
        res = step = phi = math.nan
        nit = 0
        mu = 0.0
        gn_steps = 0
        states: FloatArray | None = None  # predicted states at the returned u, if known
        it: NewtonIterate | None = None
        watch = Stopwatch(self._budget)
        while True:
            if nit and not watch.another():
                status, message = Status.DEADLINE, "time budget: last accepted iterate"
                break
            it = self.newton_step(xi0, u, alpha, mu, costates, grid if nit == 0 else 0)
            if nit == 0:
                first_grid = it.grid
            phi, mu = it.phi, it.mu
            costates = it.Lam if lifted else None  # the rollout's, until a step is taken
            states = it.X
            gn_steps += mu == GAUSS_NEWTON
            res = self.residual_norm(it.F, phi) if it.residual is None else it.residual
            stop, scaled = self._stop(it, res)
            step = step if scaled is None else scaled  # a failed iteration keeps the last one's
            if stop is not None:
                status, message = stop
                break
            if nit == self.max_iter:
                break
            accepted = self._line_search(xi0, u, it, alpha, lifted)
            if accepted is None:
                status, message = Status.NUMERICAL_ERROR, "line search failed"
                break
            u, states, t = accepted
            if lifted and it.Lam is not None and it.dLam is not None:
                costates = it.Lam + t * it.dLam  # as the step's subproblem predicts them
            nit += 1
            watch.lap()
            if self.realtime and nit == self.max_iter:
                status, message = Status.SUCCESS, "step budget used (residual before last step)"
                break
        return self._result(xi0, u, phi, status, message, nit,
                            {"residual": res, "newton_step": step,
                             "gauss_newton_steps": float(gn_steps)}, states,
                            self._warm_start_after(it, costates, first_grid))  # fmt: skip

    def _stop(self, it: NewtonIterate, res: float
              ) -> tuple[tuple[Status, str] | None, float | None]:  # fmt: skip
        """Whether the iteration stops at ``it`` (residual ``res``): (status and message,
        or None to go on; the Newton step's scaled size, None without a direction)."""
        if not (math.isfinite(res) and math.isfinite(it.phi)):
            return (Status.NUMERICAL_ERROR, "non-finite residual"), None
        if it.d is None:
            return (Status.NUMERICAL_ERROR, "Newton matrix not positive definite"), None
        step = float(np.max(np.abs(it.d) / self._width)) if it.step is None else it.step
        if step <= self.step_tol:
            return (Status.SUCCESS, "converged"), step
        return None, step

    def _line_search(
        self, xi0: FloatArray, u: FloatArray, it: NewtonIterate, alpha: float, lifted: bool
    ) -> tuple[FloatArray, FloatArray | None, float] | None:
        """Backtracking along ``it``'s direction from its fraction-to-boundary step until
        the barrier objective decreases by the Armijo fraction of the slope (at once when
        the decrease would be below the objective's round-off): (the accepted inputs, a
        copy; their predicted states or None; the step length), or None after
        ``LINE_SEARCH_TRIALS`` halvings."""
        assert it.d is not None
        t = it.t if it.t is not None else max_interior_step(u, it.d, self._lb, self._ub)
        slope = float(it.F @ it.d) if it.slope is None else it.slope
        resolvable = -slope > 1e3 * np.finfo(float).eps * max(1.0, abs(it.phi))
        for _ in range(LINE_SEARCH_TRIALS):
            trial, phi_trial, trial_states = self._trial_point(xi0, u, it, t, alpha, lifted)
            if not resolvable or phi_trial <= it.phi + ARMIJO * t * slope:
                # a copy, not a view of an iteration buffer: the next call overwrites it
                return trial.copy(), trial_states, t
            t *= 0.5
        return None

    @staticmethod
    def _warm_start_after(it: NewtonIterate | None, costates: FloatArray | None,
                          first_grid: int) -> RiccatiWarmStart | None:  # fmt: skip
        """What the next solve starts from: the last iteration's feedback gains and the
        costates (``costates`` where known, else the iteration's), None if not finite."""
        if it is None or it.K is None or it.Lam is None:
            return None
        lam = costates if costates is not None else it.Lam
        if np.isfinite(it.K).all() and np.isfinite(lam).all():
            return RiccatiWarmStart(it.K.copy(), lam.copy(), first_grid)
        return None

    def _result(self, xi0: FloatArray, u: FloatArray, phi: float, status: Status, message: str,
                nit: int, info: dict[str, float], states: FloatArray | None = None,
                warm: RiccatiWarmStart | None = None) -> SolveResult:  # fmt: skip
        """Package ``u`` (flat, stage-major) with its predicted states (``states``, flat
        column-major (7, N+1), when the iteration already evaluated them at ``u``) and what
        the next solve starts from (``warm``)."""
        assert self._problem is not None
        nx, nu = self._problem.nx, self._problem.nu
        flat = self._states(xi0, u, self._theta)[0] if states is None else states
        X = flat.reshape(-1, nx)  # column-major (7, N+1) -> (N+1, 7)
        return SolveResult(x=u.reshape(-1, nu).copy(), states=X.copy(), fun=phi, status=status,
                           nit=nit, message=message, info=info, warm=warm)  # fmt: skip
