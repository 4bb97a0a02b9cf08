"""The compiled CasADi graphs of the barrier PMP's Newton iteration (the paper's section
IV-A; the conditions and the method: :mod:`solvers.pmp.newton`), and the constants of its
loop, which the C controller (``pmp_controller.c``) is compiled with.

Every function is built from the problem's parametric functions
(:class:`solvers.pmp.barrier.BarrierModel`) with the runtime parameters ``theta`` (the path's
and the vehicle's coefficients, the desired surge) as its last input: scenarios that differ
only in ``theta`` share the graphs and the compiled library (docs/solvers.md, "Compiled
code").
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from formulations.graph_memo import per_process
from solvers.base import FloatArray
from solvers.pmp.barrier import (
    BarrierModel,
    barrier_stage_cost,
    weighted_terminal_cost,
)
from solvers.pmp.feedback import FRACTION_TO_BOUNDARY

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


MU_FIRST, MU_GROWTH, MU_MAX = 1e-2, 8.0, 1e14
"""Inertia correction in range-scaled units (the scaled Hessian's diagonal is ~1e2-1e10
here): when the Newton matrix is not positive definite, mu is the smallest of
``mu_0 MU_GROWTH^j`` (j = 0, 1, ...; at most MU_MAX) that makes it positive definite, with
``mu_0`` a third of the last successful value or MU_FIRST (after IPOPT's rule)."""

GAUSS_NEWTON = -1.0
"""The ``mu`` that :meth:`PmpNewtonSolver.newton_step` reports for a Gauss-Newton direction."""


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

    ``step`` is a Riccati Newton step (:func:`solvers.pmp.riccati.build_riccati_newton`,
    whose arguments ``Lam_h``, ``lifted`` and outputs ``K``, ``dX``, ``Lam``, ``dLam`` are
    passed through; ``theta`` the runtime parameters), ``trial`` the trial point
    (:func:`solvers.pmp.feedback.build_trial`: closed loop where ``lifted`` is 1,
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
