"""Barrier-function Pontryagin solver of the paper (Shen, Shi, Buckham, section IV-A).

Log barriers with weight ``gamma`` on all eight input bounds turn the input-constrained OCP
into an unconstrained one whose discrete PMP conditions are, for this problem (a plain-sum
cost, DESIGN section 2)::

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

The forward sweep, the backward costate sweep, F and dF/dU are one compiled CasADi function
of ``(xi0, U, alpha)``; there is no Python loop over stages at solve time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg.lapack as lapack

from formulations.problem import Problem
from solvers.base import FloatArray, SolveResult, Status
from solvers.compiled import compile_functions
from solvers.numeric import BufferedFunction
from solvers.warmstart import cold_start, strictly_inside

FRACTION_TO_BOUNDARY = 0.995
"""Largest fraction of the distance to a bound that one step may cover (IPOPT's tau_min)."""
ARMIJO = 1e-4
"""Sufficient-decrease constant of the backtracking line search."""


@dataclass(frozen=True)
class BarrierSweep:
    """Compiled functions of the barrier PMP conditions of one problem.

    ``newton(xi0, U (4, N), alpha) -> (F (4N,), dF/dU (4N, 4N), Phi)``,
    ``residual(xi0, U, alpha) -> F``, ``merit(xi0, U, alpha) -> Phi``,
    ``states(xi0, U) -> X (7, N+1)``. ``F`` is stage-major: ``F[4k + j] = H_w,k[j]``.
    """

    newton: ca.Function
    residual: ca.Function
    merit: ca.Function
    states: ca.Function


def barrier(w: ca.SX, lb: FloatArray, ub: FloatArray) -> ca.SX:
    """``b(w) = sum_j log(w_j - lb_j) + log(ub_j - w_j)`` (paper's b_1 + b_2)."""
    return ca.sum1(ca.log(w - ca.DM(lb)) + ca.log(ca.DM(ub) - w))


def build_sweep(problem: Problem, gamma: float) -> BarrierSweep:
    """Transcribe ``problem`` into the PMP sweep functions (untimed, part of setup)."""
    N, nx, nu = problem.N, problem.nx, problem.nu
    xi, w, lam_next = ca.SX.sym("xi", nx), ca.SX.sym("w", nu), ca.SX.sym("lam", nx)
    sr, vsr, alpha = ca.SX.sym("s_r"), ca.SX.sym("v_sr"), ca.SX.sym("alpha")
    L1, L2 = problem.stage_costs(xi, w, sr, vsr)
    E1, E2 = problem.terminal_costs(xi, w, sr, vsr)
    ell = alpha * L1 + (1 - alpha) * L2
    E = alpha * E1 + (1 - alpha) * E2
    x_next = problem.step(xi, w)
    b = barrier(w, problem.lb, problem.ub)
    # Discrete Hamiltonian H_k = l_k + lam_{k+1}^T h_d(xi_k, w_k) - gamma b(w_k).
    H = ell + ca.dot(lam_next, x_next) - gamma * b
    stage = ca.Function("pmp_stage", [xi, w, sr, vsr, alpha, lam_next],
                        [ca.gradient(H, xi), ca.gradient(H, w)])  # fmt: skip
    terminal = ca.Function("pmp_terminal", [xi, w, sr, vsr, alpha],
                           [ca.gradient(E, xi), ca.gradient(E, w)])  # fmt: skip
    stage_phi = ca.Function("pmp_stage_phi", [xi, w, sr, vsr, alpha], [ell - gamma * b])
    terminal_phi = ca.Function("pmp_terminal_phi", [xi, w, sr, vsr, alpha], [E])

    xi0 = ca.SX.sym("xi0", nx)
    U = ca.SX.sym("U", nu, N)
    s_r, v_sr = problem.speed_reference(xi0[6])
    X = [xi0]
    for k in range(N):
        X.append(problem.step(X[k], U[:, k]))
    phi = terminal_phi(X[N], U[:, N - 1], s_r[N], v_sr[N], alpha)
    for k in range(N):
        phi += stage_phi(X[k], U[:, k], s_r[k], v_sr[k], alpha)
    lam, E_w = terminal(X[N], U[:, N - 1], s_r[N], v_sr[N], alpha)
    Hw: list[ca.SX] = [ca.SX()] * N
    for k in range(N - 1, -1, -1):
        lam, Hw[k] = stage(X[k], U[:, k], s_r[k], v_sr[k], alpha, lam)
    Hw[N - 1] = Hw[N - 1] + E_w
    F = ca.vertcat(*Hw)
    args, names = [xi0, U, alpha], ["xi0", "U", "alpha"]
    return BarrierSweep(
        newton=ca.Function("pmp_newton", args,
                           [F, ca.densify(ca.jacobian(F, ca.vec(U))), phi], names,
                           ["F", "dF", "phi"], {"cse": True}),
        residual=ca.Function("pmp_residual", args, [F], names, ["F"]),
        merit=ca.Function("pmp_merit", args, [phi], names, ["phi"]),
        states=ca.Function("pmp_states", [xi0, U], [ca.horzcat(*X)], ["xi0", "U"], ["X"]),
    )  # fmt: skip


def max_interior_step(U: FloatArray, d: FloatArray, lb: FloatArray, ub: FloatArray) -> float:
    """Largest t <= 1 with ``U + t d`` keeping ``FRACTION_TO_BOUNDARY`` of every bound gap."""
    with np.errstate(divide="ignore", invalid="ignore"):
        to_ub = np.where(d > 0, (ub - U) / d, np.inf)
        to_lb = np.where(d < 0, (lb - U) / d, np.inf)
    return float(min(1.0, FRACTION_TO_BOUNDARY * np.min(np.minimum(to_ub, to_lb))))


def newton_direction(H: FloatArray, F: FloatArray, width: FloatArray) -> tuple[FloatArray, float]:
    """Descent direction ``d`` from ``(D H D + mu I) D^-1 d = -D F``, D = diag(width).

    The inputs differ in scale by 10^3 (N against 1/s), so the Hessian is regularised in
    range-scaled variables: mu is the smallest of {0, 1e-10 s, 1e-9 s, ...} (s = max |diag|)
    for which the Cholesky factorisation exists. Returns (d, mu).
    """
    Hs = H * width[:, None] * width[None, :]
    rhs = -F * width
    scale = max(float(np.max(np.abs(np.diag(Hs)))), 1e-300)
    mu = 0.0
    eye = np.eye(Hs.shape[0])
    for _ in range(16):
        factor, info = lapack.dpotrf(Hs + mu * eye if mu else Hs, lower=0)
        if info == 0:
            d, _ = lapack.dpotrs(factor, rhs)
            return d * width, mu
        mu = 1e-10 * scale if mu == 0.0 else mu * 10.0
    raise np.linalg.LinAlgError("Newton matrix not positive definite after regularisation")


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
        Newton iterations per solve. With ``realtime`` the budget is the method: the solve
        returns after ``max_iter`` steps with status SUCCESS and ``info`` holds the residual
        measured before the last step (no extra evaluation is spent after it).
    realtime : bool
        The real-time variant ``pmp-rt``.
    """

    gamma: float = 1e-4
    step_tol: float = 1e-9
    max_iter: int = 50
    compiled: bool = True
    realtime: bool = False
    name: str = "pmp"
    _problem: Problem | None = field(default=None, repr=False)
    _sweep: BarrierSweep | None = field(default=None, repr=False)
    _evaluation: str = field(default="interpreted", repr=False)

    def settings(self) -> dict[str, Any]:
        return {"gamma": self.gamma, "step_tol": self.step_tol, "max_iter": self.max_iter,
                "evaluation": self._evaluation,
                "realtime": self.realtime, "jacobian": "exact",
                "fraction_to_boundary": FRACTION_TO_BOUNDARY}  # fmt: skip

    def setup(self, problem: Problem) -> None:
        self._problem = problem
        sweep = build_sweep(problem, self.gamma)
        if self.compiled:
            funcs, self._evaluation = compile_functions(
                f"pmp_N{problem.N}", [sweep.newton, sweep.residual, sweep.merit, sweep.states]
            )
            sweep = BarrierSweep(*funcs)
        self._sweep = sweep
        self._newton = BufferedFunction(sweep.newton)
        self._residual = BufferedFunction(sweep.residual)
        self._merit = BufferedFunction(sweep.merit)
        self._states = BufferedFunction(sweep.states)
        self._width = np.tile(problem.ub - problem.lb, problem.N)
        self._lb = np.tile(problem.lb, problem.N)
        self._ub = np.tile(problem.ub, problem.N)

    def reset(self) -> None:
        """Nothing is kept between solves."""

    def initial_guess(self, xi0: FloatArray, warm_start: SolveResult | None) -> FloatArray:
        """Shifted previous inputs (already interior), or the interior cold start; (N, 4)."""
        p = self._problem
        assert p is not None
        if warm_start is None:
            return strictly_inside(p, cold_start(p, xi0)[1])
        shifted = np.vstack([warm_start.x[1:], warm_start.x[-1:]])
        return strictly_inside(p, shifted, fraction=1e-9)

    def residual_norm(self, F: FloatArray, phi: float) -> float:
        """``max_i |F_i| (ub_i - lb_i) / max(1, |Phi|)``: the relative stopping measure."""
        return float(np.max(np.abs(F) * self._width)) / max(1.0, abs(phi))

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None
    ) -> SolveResult:
        p, sweep = self._problem, self._sweep
        if p is None or sweep is None:
            raise RuntimeError("PmpNewtonSolver.solve called before setup")
        xi0 = np.asarray(xi0, dtype=float)
        u = self.initial_guess(xi0, warm_start).ravel()
        status, message = Status.ITERATION_LIMIT, "iteration limit"
        res = step = phi = math.nan
        nit = 0
        while True:
            F, dF, phi_arr = self._newton(xi0, u, alpha)
            phi = float(phi_arr[0])
            res = self.residual_norm(F, phi)
            if not (math.isfinite(res) and math.isfinite(phi)):
                status, message = Status.NUMERICAL_ERROR, "non-finite residual"
                break
            try:
                d, _ = newton_direction(dF.reshape(F.size, F.size, order="F"), F, self._width)
            except np.linalg.LinAlgError as exc:
                status, message = Status.NUMERICAL_ERROR, str(exc)
                break
            step = float(np.max(np.abs(d) / self._width))
            if step <= self.step_tol:
                status, message = Status.SUCCESS, "converged"
                break
            if nit == self.max_iter:
                break
            t = max_interior_step(u, d, self._lb, self._ub)
            slope = float(F @ d)
            resolvable = -slope > 1e3 * np.finfo(float).eps * max(1.0, abs(phi))
            for _ in range(40):
                trial = u + t * d
                if not resolvable:
                    break  # the decrease is below the merit's round-off: take the step
                phi_trial = float(self._merit(xi0, trial, alpha)[0][0])
                if phi_trial <= phi + ARMIJO * t * slope:
                    break
                t *= 0.5
            else:
                status, message = Status.NUMERICAL_ERROR, "line search failed"
                break
            u = trial
            nit += 1
            if self.realtime and nit == self.max_iter:
                status, message = Status.SUCCESS, "step budget used (residual before last step)"
                break
        return self._result(xi0, u, phi, status, message, nit,
                            {"residual": res, "newton_step": step})  # fmt: skip

    def _result(self, xi0: FloatArray, u: FloatArray, phi: float, status: Status, message: str,
                nit: int, info: dict[str, float]) -> SolveResult:  # fmt: skip
        """Package ``u`` (flat, stage-major) with its predicted states."""
        assert self._problem is not None
        nx, nu = self._problem.nx, self._problem.nu
        X = self._states(xi0, u)[0].reshape(-1, nx)  # column-major (7, N+1) -> (N+1, 7)
        return SolveResult(x=u.reshape(-1, nu).copy(), states=X.copy(), fun=phi, status=status,
                           nit=nit, message=message, info=info)  # fmt: skip
