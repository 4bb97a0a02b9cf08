"""The barrier PMP's closed-loop rollouts: the line search's trial points and the warm start.

A Newton direction of the single-shooting objective moves the inputs open loop, and its
effect on the states grows along the horizon with the model's sensitivity. Its Riccati
gains (:func:`solvers.pmp.riccati.build_riccati_newton`, ``d_k = K_k dx_k + kff_k`` along
the linearised rollout) give the same first-order step as a feedback policy instead, as in
differential dynamic programming (D. Mayne, "A second-order gradient method for
determining optimal trajectories of non-linear discrete-time systems", Int. J. Control 3,
1966): the trial point at step length ``t`` is the nonlinear rollout

    x^_0 = xi_0,   w^_k = w_k + t kff_k + K_k (x^_k - x_k),   x^_{k+1} = h_d(x^_k, w^_k)

whose derivative in ``t`` at 0 is the direction ``d`` (so that the Armijo test on
``F^T d`` still applies) and whose states stay near the predicted ones. Each ``w^_k`` is
kept within :data:`FRACTION_TO_BOUNDARY` of its distance to the bounds, so every trial is
strictly inside.

The warm start at the next sampling instant is the same policy applied to the measured
state: the previous solution advanced by one stage, each input corrected by its stage's
gain for the deviation of the new rollout from the previous prediction, the last input
repeated; each correction keeps at least :data:`WARM_START_KEEP` of the distance to the
bounds.

Both take the runtime parameters ``theta`` (:mod:`formulations.parameters`) as their last
input, as every PMP function does.
"""

from __future__ import annotations

import math

import casadi as ca

from formulations.graph_memo import per_process
from solvers.pmp.barrier import BarrierModel, barrier_stage_cost, weighted_terminal_cost
from solvers.pmp.riccati import columns

FRACTION_TO_BOUNDARY = 0.995
"""Largest fraction of the distance to a bound that one step may cover (IPOPT's tau_min)."""
WARM_START_KEEP = 0.5
"""Fraction of each input's distance to its bounds that the warm start's correction keeps."""


def _within(w: ca.SX, centre: ca.SX, lb: ca.DM, ub: ca.DM, keep: float) -> ca.SX:
    """``w`` clipped to the box that keeps ``keep`` of ``centre``'s distance to the bounds."""
    low, high = centre - (1 - keep) * (centre - lb), centre + (1 - keep) * (ub - centre)
    return ca.fmin(ca.fmax(w, low), high)


@per_process
def build_trial(model: BarrierModel) -> ca.Function:
    """``(xi0, U (4, N), X (7, N+1), K (4, 7N), d (4, N), dX (7, N), t, alpha, gamma, theta)
    -> (U_trial (4, N), phi_trial, X_trial (7, N+1))``: the trial point of step length
    ``t`` from ``U`` (with its rollout ``X``) along the direction ``d`` (``dX``: its
    linearised state changes at stages 0 .. N-1), and its barrier objective.

    The rollout ``w^_k = w_k + t d_k + K_k (x^_k - x_k - t dx_k)`` is the closed-loop one
    of the module docstring (``t d_k - t K_k dx_k = t kff_k``); ``K = 0`` gives the plain
    trial point ``U + t d`` (within the same fraction to the bounds)."""
    N, nx, nu = model.N, model.nx, model.nu
    lb, ub = (ca.DM(b) for b in model.bounds())
    xh, x, w = ca.SX.sym("x_hat", nx), ca.SX.sym("x", nx), ca.SX.sym("w", nu)
    K, d, dx, t = ca.SX.sym("K", nu, nx), ca.SX.sym("d", nu), ca.SX.sym("dx", nx), ca.SX.sym("t")
    sr, vsr, alpha = ca.SX.sym("sr"), ca.SX.sym("vsr"), ca.SX.sym("alpha")
    gamma, theta = ca.SX.sym("gamma"), ca.SX.sym("theta", model.n_theta)
    wh = _within(w + t * d + K @ (xh - x - t * dx), w, lb, ub, 1 - FRACTION_TO_BOUNDARY)
    ell = barrier_stage_cost(model, xh, wh, sr, vsr, alpha, gamma, theta)
    kernel = ca.Function("pmp_trial_step",
                         [xh, x, w, K, d, dx, t, sr, vsr, alpha, gamma, theta],
                         [model.functions.step(xh, wh, theta), wh, ell])  # fmt: skip
    E = weighted_terminal_cost(model, xh, w, sr, vsr, alpha, theta)
    terminal = ca.Function("pmp_trial_terminal", [xh, w, sr, vsr, alpha, theta], [E])

    xi0, U, X = ca.MX.sym("xi0", nx), ca.MX.sym("U", nu, N), ca.MX.sym("X", nx, N + 1)
    Ks, ds, dXs = ca.MX.sym("K", nu, nx * N), ca.MX.sym("d", nu, N), ca.MX.sym("dX", nx, N)
    ts, a, g = ca.MX.sym("t"), ca.MX.sym("alpha"), ca.MX.sym("gamma")
    th = ca.MX.sym("theta", model.n_theta)
    s_r, v_sr = model.functions.speed_reference(xi0[6], th)
    X_hat, W_hat, ells = kernel.mapaccum("pmp_trial", N)(
        xi0, X[:, :N], U, Ks, ds, dXs, ca.repmat(ts, 1, N), s_r[:, :N], v_sr[:, :N],
        ca.repmat(a, 1, N), ca.repmat(g, 1, N), ca.repmat(th, 1, N),
    )  # fmt: skip
    phi = ca.sum2(ells) + terminal(X_hat[:, N - 1], W_hat[:, N - 1], s_r[N], v_sr[N], a, th)
    return ca.Function(
        "pmp_trial", [xi0, U, X, Ks, ds, dXs, ts, a, g, th],
        [W_hat, phi, ca.horzcat(xi0, X_hat)],
        ["xi0", "U", "X", "K", "d", "dX", "t", "alpha", "gamma", "theta"],
        ["U_trial", "phi_trial", "X_trial"],
    )  # fmt: skip


@per_process
def build_warm_start(model: BarrierModel) -> ca.Function:
    """``(xi0, U (4, N), X (7, N+1), K (4, 7N), theta) -> U0 (4, N)``: the feedback warm start
    (module docstring) from the previous solution ``U``, its predicted states ``X`` and its
    gains ``K``. The previous headings are shifted by the multiple of 2 pi that brings
    ``X[2, 1]`` nearest to the measured one (the measurement's re-wrapping)."""
    N, nx, nu = model.N, model.nx, model.nu
    lb, ub = (ca.DM(b) for b in model.bounds())
    x, w, x_ref = ca.SX.sym("x", nx), ca.SX.sym("w", nu), ca.SX.sym("x_ref", nx)
    K, theta = ca.SX.sym("K", nu, nx), ca.SX.sym("theta", model.n_theta)
    wc = _within(w + K @ (x - x_ref), w, lb, ub, WARM_START_KEEP)
    kernel = ca.Function("pmp_warm_start_step", [x, w, x_ref, K, theta],
                         [model.functions.step(x, wc, theta), wc])  # fmt: skip

    xi0, U, X = ca.MX.sym("xi0", nx), ca.MX.sym("U", nu, N), ca.MX.sym("X", nx, N + 1)
    Ks, th = ca.MX.sym("K", nu, nx * N), ca.MX.sym("theta", model.n_theta)
    two_pi = 2.0 * math.pi
    turn = two_pi * ca.floor((xi0[2] - X[2, 1]) / two_pi + 0.5)
    heading = ca.DM.zeros(nx)
    heading[2] = 1.0
    refs = X[:, 1:] + heading @ ca.repmat(turn, 1, N)
    order = [*range(1, N), N - 1]  # stage k starts from the previous stage k+1, the last repeated
    gains = ca.horzcat(columns(Ks, nx, list(range(1, N))), ca.MX.zeros(nu, nx))
    _, U0 = kernel.mapaccum("pmp_warm_start", N)(xi0, U[:, order], refs, gains,
                                                 ca.repmat(th, 1, N))  # fmt: skip
    return ca.Function("pmp_warm_start", [xi0, U, X, Ks, th], [U0],
                       ["xi0", "U", "X", "K", "theta"], ["U0"])  # fmt: skip
