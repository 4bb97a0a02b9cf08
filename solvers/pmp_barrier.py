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

The Newton step comes from one compiled CasADi function of ``(xi0, U, alpha, mu, gamma)``, no
Python loop over stages at solve time. Two equivalent linear algebras are offered:
``riccati`` (default; :mod:`solvers.pmp_riccati`, O(N)) and ``dense`` (the 4N x 4N
Jacobian ``dF/dU`` by AD and a Cholesky solve, O(N^2) to build and O(N^3) to solve; its
SX graph grows as N^2 and takes minutes to compile beyond N = 20).

Where the exact Newton matrix is not positive definite (far from a solution: the residuals'
and the costates' curvature), the Riccati solver takes the Gauss-Newton step instead
(:func:`solvers.pmp_riccati.build_riccati_newton` with ``gauss_newton``), a descent
direction of ``Phi`` by construction; the dense one, and ``indefinite="shift"``, shift the
exact matrix by ``mu`` until it is positive definite (IPOPT's inertia correction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import casadi as ca
import numpy as np
import scipy.linalg.lapack as lapack

from formulations.numeric import BufferedFunction
from formulations.problem import Problem
from solvers.barrier import barrier
from solvers.base import FloatArray, SolveResult, Status, Stopwatch, check_time_budget
from solvers.compiled import compile_functions, compile_stagewise, stagewise_graphs
from solvers.exportable import NATIVE, NativeController
from solvers.pmp_riccati import build_riccati_newton
from solvers.warmstart import cold_start, initial_inputs, strictly_inside

FRACTION_TO_BOUNDARY = 0.995
"""Largest fraction of the distance to a bound that one step may cover (IPOPT's tau_min)."""
ARMIJO = 1e-4
"""Sufficient-decrease constant of the backtracking line search."""
LINE_SEARCH_TRIALS = 40
"""Step lengths tried (halving) before the line search fails."""
COLD_START_FRACTION = 1e-3
"""The cold start's inputs are moved this fraction of each range inside the bounds."""
WARM_START_FRACTION = 1e-9
"""The shifted warm start's inputs are kept this fraction of each range inside the bounds."""


@dataclass(frozen=True)
class BarrierSweep:
    """Compiled functions of the barrier PMP conditions of one problem.

    ``residual(xi0, U (4, N), alpha, gamma) -> F (4N,)`` (stage-major:
    ``F[4k + j] = H_w,k[j]``), ``merit(xi0, U, alpha, gamma) -> Phi``,
    ``states(xi0, U) -> X (7, N+1)`` and, when built,
    ``jacobian(xi0, U, alpha, gamma) -> (F, dF/dU (4N, 4N), Phi)`` for the dense Newton
    step. The barrier weight ``gamma`` is an input, not a constant of the graph: one
    compiled library serves every gamma (the precision sweep's five among them).
    """

    residual: ca.Function
    merit: ca.Function
    states: ca.Function
    jacobian: ca.Function | None = None


def build_sweep(problem: Problem, dense_jacobian: bool = False) -> BarrierSweep:
    """Transcribe ``problem`` into the PMP sweep functions (untimed, part of setup)."""
    N, nx, nu = problem.N, problem.nx, problem.nu
    xi, w, lam_next = ca.SX.sym("xi", nx), ca.SX.sym("w", nu), ca.SX.sym("lam", nx)
    sr, vsr, alpha = ca.SX.sym("s_r"), ca.SX.sym("v_sr"), ca.SX.sym("alpha")
    gamma = ca.SX.sym("gamma")
    L1, L2 = problem.stage_costs(xi, w, sr, vsr)
    E1, E2 = problem.terminal_costs(xi, w, sr, vsr)
    ell = alpha * L1 + (1 - alpha) * L2
    E = alpha * E1 + (1 - alpha) * E2
    x_next = problem.step(xi, w)
    b = barrier(w, problem.lb, problem.ub)
    # Discrete Hamiltonian H_k = l_k + lam_{k+1}^T h_d(xi_k, w_k) - gamma b(w_k).
    H = ell + ca.dot(lam_next, x_next) - gamma * b
    stage = ca.Function("pmp_stage", [xi, w, sr, vsr, alpha, lam_next, gamma],
                        [ca.gradient(H, xi), ca.gradient(H, w)])  # fmt: skip
    terminal = ca.Function("pmp_terminal", [xi, w, sr, vsr, alpha],
                           [ca.gradient(E, xi), ca.gradient(E, w)])  # fmt: skip
    stage_phi = ca.Function("pmp_stage_phi", [xi, w, sr, vsr, alpha, gamma], [ell - gamma * b])
    terminal_phi = ca.Function("pmp_terminal_phi", [xi, w, sr, vsr, alpha], [E])

    xi0 = ca.SX.sym("xi0", nx)
    U = ca.SX.sym("U", nu, N)
    g = ca.SX.sym("gamma")
    s_r, v_sr = problem.speed_reference(xi0[6])
    X = [xi0]
    for k in range(N):
        X.append(problem.step(X[k], U[:, k]))
    phi = terminal_phi(X[N], U[:, N - 1], s_r[N], v_sr[N], alpha)
    for k in range(N):
        phi += stage_phi(X[k], U[:, k], s_r[k], v_sr[k], alpha, g)
    lam, E_w = terminal(X[N], U[:, N - 1], s_r[N], v_sr[N], alpha)
    Hw: list[ca.SX] = [ca.SX()] * N
    for k in range(N - 1, -1, -1):
        lam, Hw[k] = stage(X[k], U[:, k], s_r[k], v_sr[k], alpha, lam, g)
    Hw[N - 1] = Hw[N - 1] + E_w
    F = ca.vertcat(*Hw)
    args, names = [xi0, U, alpha, g], ["xi0", "U", "alpha", "gamma"]
    jacobian = None
    if dense_jacobian:
        jacobian = ca.Function("pmp_dense_jacobian", args,
                               [F, ca.densify(ca.jacobian(F, ca.vec(U))), phi], names,
                               ["F", "dF", "phi"], {"cse": True})  # fmt: skip
    return BarrierSweep(
        residual=ca.Function("pmp_residual", args, [F], names, ["F"]),
        merit=ca.Function("pmp_merit", args, [phi], names, ["phi"]),
        states=ca.Function("pmp_states", [xi0, U], [ca.horzcat(*X)], ["xi0", "U"], ["X"]),
        jacobian=jacobian,
    )  # fmt: skip


def build_iteration(step: ca.Function, sweep: BarrierSweep, problem: Problem) -> ca.Function:
    """One Newton iteration's evaluations as one function: ``(xi0, U (4, N), alpha, mu,
    gamma) -> (F, d, phi, min_pivot, t, phi_trial, X, X_trial, residual, step, slope)``.

    ``step`` is a Riccati Newton step (:func:`solvers.pmp_riccati.build_riccati_newton`);
    ``t`` the fraction-to-boundary step length of ``d`` (:func:`max_interior_step`),
    ``phi_trial`` the barrier objective at ``U + t d`` (the line search's first trial,
    accepted at almost every iteration), ``X`` and ``X_trial`` the predicted states
    (7, N+1) at ``U`` and at the trial point: a converged or accepted iterate needs no
    further call. ``residual`` is :meth:`PmpNewtonSolver.residual_norm` of ``F``, ``step``
    the largest ``|d|`` as a fraction of its input's range, ``slope`` ``F^T d``.
    """
    N, nu = problem.N, problem.nu
    xi0, U = ca.MX.sym("xi0", problem.nx), ca.MX.sym("U", nu, N)
    a, m, g = ca.MX.sym("alpha"), ca.MX.sym("mu"), ca.MX.sym("gamma")
    F, d, phi, pivot = step(xi0, U, a, m, g)
    u = ca.vec(U)
    lb, ub = ca.DM(np.tile(problem.lb, N)), ca.DM(np.tile(problem.ub, N))
    safe = ca.if_else(d == 0, 1.0, d)
    to_bound = ca.if_else(d > 0, (ub - u) / safe, ca.if_else(d < 0, (lb - u) / safe, ca.inf))
    t = ca.fmin(1.0, FRACTION_TO_BOUNDARY * ca.mmin(to_bound))
    trial = ca.reshape(u + t * d, nu, N)
    width = ca.DM(np.tile(problem.ub - problem.lb, N))
    residual = ca.mmax(ca.fabs(F) * width) / ca.fmax(1.0, ca.fabs(phi))
    return ca.Function(
        f"{step.name()}_iteration", [xi0, U, a, m, g],
        [F, d, phi, pivot, t, sweep.merit(xi0, trial, a, g), sweep.states(xi0, U),
         sweep.states(xi0, trial), residual, ca.mmax(ca.fabs(d) / width), ca.dot(F, d)],
        ["xi0", "U", "alpha", "mu", "gamma"],
        ["F", "d", "phi", "min_pivot", "t", "phi_trial", "X", "X_trial", "residual", "step",
         "slope"],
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
    return np.asarray(d) * width


MU_FIRST, MU_GROWTH, MU_MAX = 1e-2, 8.0, 1e14
"""Inertia correction in range-scaled units (the scaled Hessian's diagonal is ~1e2-1e10
here): when the Newton matrix is not positive definite, mu starts at a third of the last
successful value (or MU_FIRST) and grows by MU_GROWTH until it is (after IPOPT's rule)."""

GAUSS_NEWTON = -1.0
"""The ``mu`` that :meth:`PmpNewtonSolver.newton_step` reports for a Gauss-Newton direction."""


@dataclass
class NewtonIterate:
    """One Newton iteration's evaluations at the current inputs: residual ``F`` (4N,),
    direction ``d`` (None if no positive definite matrix was found), barrier objective
    ``phi``, the regularisation ``mu`` used, and (Riccati) the fraction-to-boundary step
    ``t``, the objective at ``U + t d``, the predicted states (flat, column-major
    (7, N+1)) at ``U`` and at ``U + t d``, and the residual norm, step norm and slope
    ``F^T d`` (see :func:`build_iteration`)."""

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
        Newton iterations per solve (cold solves took 7-34 at N = 10 and 77 at N = 40 from
        the paper's start; from the Monte-Carlo starts, 3 m off with any heading, 102-112,
        80-99 of them Gauss-Newton steps: with a cap of 100 the first solve failed in 34 of
        100 such runs over five scenarios; 300 leaves room and costs nothing where it
        converges sooner).
        With ``realtime`` the budget is the method: the solve returns after ``max_iter``
        steps with status SUCCESS and ``info`` holds the residual measured before the last
        step (no extra evaluation is spent after it).
    realtime : bool
        The real-time variant ``pmp-rt``.
    linear_solver : {"riccati", "dense"}
        How the Newton system is solved (see the module docstring).
    indefinite : {"gauss-newton", "shift"}
        What replaces a Newton matrix that is not positive definite (Riccati only). Measured
        from the paper's initial state: at N = 80 the shift (mu up to 1e8-1e12, gradient-like
        steps) hit the 100-iteration cap at 1.7x IPOPT's cost and every closed-loop step of
        the horizon study did too (15 of 15 failed); the Gauss-Newton step converges to
        IPOPT's optimum in 36 iterations, and the horizon study's N = 80 steps in a median
        of 16 with no failure. At N = 10 the two give identical closed-loop scores and
        times (Gauss-Newton steps only in the first solves: 11 over a 200-step run), and
        over 10 seeded far starts per scenario 4 failed solves instead of 10 (circle-centre)
        and 14 instead of 15 (figure-eight). ``pmp-rt`` keeps the shift: its one step per
        instant, taken in full from where the exact matrix is indefinite, ran its thrusts
        onto their bounds (margin 0.18 -> 5e-7) and slowed convergence at beta = 10
        (1.0 -> 1.6 s, paper; 2.4 s, paper-ff).
    compiled : bool
        Compile the functions to C (see :mod:`solvers.compiled`).

    Under a time budget (:meth:`set_time_budget`) a solve starts another Newton iteration
    only while the time so far plus its longest iteration fits in the budget; otherwise it
    returns the last accepted iterate (strictly inside the bounds, as every iterate) with
    status DEADLINE. ``realtime`` takes its one step regardless.
    """

    gamma: float = 1e-4
    step_tol: float = 1e-9
    max_iter: int = 300
    realtime: bool = False
    linear_solver: LinearSolver = "riccati"
    indefinite: Indefinite = "gauss-newton"
    compiled: bool = True
    name: str = "pmp"
    _problem: Problem | None = field(default=None, repr=False)
    _evaluation: str = field(default="interpreted", repr=False)
    _budget: float | None = field(default=None, repr=False)

    def set_time_budget(self, seconds: float | None) -> None:
        """Wall time (s) a solve may take (None: no budget); see the class docstring."""
        self._budget = check_time_budget(seconds)

    def settings(self) -> dict[str, Any]:
        return {
            "gamma": self.gamma, "step_tol": self.step_tol, "max_iter": self.max_iter,
            "realtime": self.realtime, "linear_solver": self.linear_solver,
            "indefinite": self.indefinite if self.linear_solver == "riccati" else "shift",
            "evaluation": self._evaluation, "jacobian": "exact",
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
        dense = self.linear_solver == "dense"
        funcs = self._functions(problem)
        if self.compiled:
            tag = f"pmp_{self.linear_solver}_N{problem.N}"
            if dense:
                funcs, self._evaluation = compile_functions(tag, funcs)
            else:
                # -O1: as fast as -O2 for the Newton iteration, a quarter less gcc time
                funcs, self._evaluation = compile_stagewise(tag, funcs, problem.N)
        self._step_fn = BufferedFunction(funcs[0])
        self._residual = BufferedFunction(funcs[1])
        self._merit = BufferedFunction(funcs[2])
        self._states = BufferedFunction(funcs[3])
        self._gn_fn = BufferedFunction(funcs[4]) if self._gauss_newton_fallback else None
        self._width = np.tile(problem.ub - problem.lb, problem.N)
        self._lb = np.tile(problem.lb, problem.N)
        self._ub = np.tile(problem.ub, problem.N)

    @property
    def _gauss_newton_fallback(self) -> bool:
        """The Gauss-Newton iteration is the fallback where the exact matrix is indefinite."""
        return self.linear_solver == "riccati" and self.indefinite == "gauss-newton"

    def _functions(self, problem: Problem) -> list[ca.Function]:
        """``[iteration, residual, merit, states]`` plus, with the Riccati step, the
        Gauss-Newton iteration (with the dense linear solver the first is the dense
        Jacobian), as CasADi graphs before compilation. The Gauss-Newton iteration is
        built whether or not it is the fallback, so that every Riccati variant of one
        problem (``pmp``, ``pmp-rt``, ``pmp-cgmres``) compiles the same library once."""
        dense = self.linear_solver == "dense"
        sweep = build_sweep(problem, dense_jacobian=dense)
        if dense:
            assert sweep.jacobian is not None
            step_fn = sweep.jacobian
        else:
            step_fn = build_iteration(build_riccati_newton(problem), sweep, problem)
        funcs = [step_fn, sweep.residual, sweep.merit, sweep.states]
        if not dense:
            gn = build_riccati_newton(problem, gauss_newton=True)
            funcs.append(build_iteration(gn, sweep, problem))
        return funcs

    def native_controller(self, problem: Problem) -> NativeController:
        """This solver's step as C (:mod:`solvers.exportable`): the iteration, merit and
        states functions as :meth:`setup` compiles them, the speed reference (cold start),
        and ``native/pmp_controller.c``, the logic of :meth:`solve` in C."""
        if self.linear_solver != "riccati":
            raise ValueError(f"{self.name}: only the Riccati linear algebra is exported, got "
                             f"linear_solver={self.linear_solver!r}")  # fmt: skip
        # the residual's norm comes with the iteration: no residual function
        iteration, _, merit, states, *rest = stagewise_graphs(self._functions(problem), problem.N)
        gauss_newton = rest if self._gauss_newton_fallback else []
        functions = {"iteration": iteration, "merit": merit, "states": states,
                     "speed_reference": problem.speed_reference}  # fmt: skip
        if gauss_newton:
            functions["gauss_newton_iteration"] = gauss_newton[0]
        constants: dict[str, float | int | bool] = {
            "GAMMA": self.gamma, "STEP_TOL": self.step_tol, "MAX_ITER": self.max_iter,
            "REALTIME": self.realtime, "GAUSS_NEWTON_FALLBACK": bool(gauss_newton),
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

    def residual_norm(self, F: FloatArray, phi: float) -> float:
        """``max_i |F_i| (ub_i - lb_i) / max(1, |Phi|)``: the relative stationarity measure."""
        return float(np.max(np.abs(F) * self._width)) / max(1.0, abs(phi))

    def _direction(
        self, xi0: FloatArray, u: FloatArray, alpha: float, mu: float, gauss_newton: bool = False
    ) -> NewtonIterate:
        """The iteration's evaluations at ``u`` with regularisation ``mu`` (its direction
        None if the Newton matrix is not positive definite)."""
        if self.linear_solver == "dense":
            F, dF, phi_arr = self._step_fn(xi0, u, alpha, self.gamma)
            d = dense_direction(dF.reshape(F.size, F.size, order="F"), F, self._width, mu)
            return NewtonIterate(F.copy(), d, float(phi_arr[0]), mu)
        fn = self._gn_fn if gauss_newton and self._gn_fn is not None else self._step_fn
        F, d, phi, pivot, t, phi_trial, X, X_trial, res, step, slope = fn(
            xi0, u, alpha, mu, self.gamma
        )
        ok = pivot[0] > 0.0 and math.isfinite(step[0])
        if not ok:
            return NewtonIterate(F.copy(), None, float(phi[0]), mu, X=X.copy())
        return NewtonIterate(F.copy(), d.copy(), float(phi[0]), mu, float(t[0]),
                             float(phi_trial[0]), X.copy(), X_trial.copy(), float(res[0]),
                             float(step[0]), float(slope[0]))  # fmt: skip

    def newton_step(
        self, xi0: FloatArray, u: FloatArray, alpha: float, mu_last: float = 0.0
    ) -> NewtonIterate:
        """The Newton iteration at ``u`` with inertia correction: the exact direction, else
        the Gauss-Newton one (``mu`` reported as :data:`GAUSS_NEWTON`) or, failing that or
        with ``indefinite="shift"``, the exact matrix shifted by mu."""
        it = self._direction(xi0, u, alpha, 0.0)
        if it.d is not None:
            return it
        if self._gn_fn is not None:
            it = self._direction(xi0, u, alpha, 0.0, gauss_newton=True)
            if it.d is not None:
                it.mu = GAUSS_NEWTON
                return it
        mu = max(MU_FIRST, mu_last / 3.0)
        while mu <= MU_MAX and np.all(np.isfinite(it.F)):
            it = self._direction(xi0, u, alpha, mu)
            if it.d is not None:
                return it
            mu *= MU_GROWTH
        return it

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        if self._problem is None:
            raise RuntimeError("PmpNewtonSolver.solve called before setup")
        xi0 = np.asarray(xi0, dtype=float)
        u = self.initial_guess(xi0, warm_start, shift).ravel()
        status, message = Status.ITERATION_LIMIT, "iteration limit"
        res = step = phi = math.nan
        nit = 0
        mu = 0.0
        gn_steps = 0
        states: FloatArray | None = None  # predicted states at the returned u, if known
        watch = Stopwatch(self._budget)
        while True:
            if nit and not watch.another():
                status, message = Status.DEADLINE, "time budget: last accepted iterate"
                break
            it = self.newton_step(xi0, u, alpha, mu)
            F, d, phi, mu = it.F, it.d, it.phi, it.mu
            states = it.X
            gn_steps += mu == GAUSS_NEWTON
            res = self.residual_norm(F, phi) if it.residual is None else it.residual
            if not (math.isfinite(res) and math.isfinite(phi)):
                status, message = Status.NUMERICAL_ERROR, "non-finite residual"
                break
            if d is None:
                status, message = Status.NUMERICAL_ERROR, "Newton matrix not positive definite"
                break
            step = float(np.max(np.abs(d) / self._width)) if it.step is None else it.step
            if step <= self.step_tol:
                status, message = Status.SUCCESS, "converged"
                break
            if nit == self.max_iter:
                break
            t_first = it.t if it.t is not None else max_interior_step(u, d, self._lb, self._ub)
            t = t_first
            slope = float(F @ d) if it.slope is None else it.slope
            resolvable = -slope > 1e3 * np.finfo(float).eps * max(1.0, abs(phi))
            for _ in range(LINE_SEARCH_TRIALS):
                trial = u + t * d
                if not resolvable:
                    break  # the decrease is below the merit's round-off: take the step
                if t == t_first and it.phi_trial is not None:
                    phi_trial = it.phi_trial  # evaluated with the direction
                else:
                    phi_trial = float(self._merit(xi0, trial, alpha, self.gamma)[0][0])
                if phi_trial <= phi + ARMIJO * t * slope:
                    break
                t *= 0.5
            else:
                status, message = Status.NUMERICAL_ERROR, "line search failed"
                break
            states = it.X_trial if t == t_first else None
            u = trial
            nit += 1
            watch.lap()
            if self.realtime and nit == self.max_iter:
                status, message = Status.SUCCESS, "step budget used (residual before last step)"
                break
        return self._result(xi0, u, phi, status, message, nit,
                            {"residual": res, "newton_step": step,
                             "gauss_newton_steps": float(gn_steps)}, states)  # fmt: skip

    def _result(self, xi0: FloatArray, u: FloatArray, phi: float, status: Status, message: str,
                nit: int, info: dict[str, float], states: FloatArray | None = None
                ) -> SolveResult:  # fmt: skip
        """Package ``u`` (flat, stage-major) with its predicted states (``states``, flat
        column-major (7, N+1), when the iteration already evaluated them at ``u``)."""
        assert self._problem is not None
        nx, nu = self._problem.nx, self._problem.nu
        flat = self._states(xi0, u)[0] if states is None else states
        X = flat.reshape(-1, nx)  # column-major (7, N+1) -> (N+1, 7)
        return SolveResult(x=u.reshape(-1, nu).copy(), states=X.copy(), fun=phi, status=status,
                           nit=nit, message=message, info=info)  # fmt: skip
