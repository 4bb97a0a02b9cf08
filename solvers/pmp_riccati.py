"""O(N) Newton step of the barrier PMP by a Riccati recursion over the stages.

The Newton step of the reduced barrier objective ``Phi(U)`` is the solution of a
linear-quadratic subproblem in the stage deviations (D. Dunn and D. Bertsekas, "Efficient
dynamic programming implementations of Newton's method for unconstrained optimal control
problems", JOTA 63, 1989)::

    min  sum_k 1/2 [dx; dw]^T [Qxx Qxw; Qwx Qww]_k [dx; dw] + H_w,k^T dw_k + 1/2 dx_N^T E_xx dx_N
    s.t. dx_{k+1} = A_k dx_k + B_k dw_k,  dx_0 = 0

with ``Q = d^2 H_k`` (the discrete Hamiltonian with the costate ``lam_{k+1}``, barrier
included), ``A, B`` the Euler Jacobians, and the terminal cost's dependence on
``w_{N-1}`` folded into stage N-1. A backward Riccati recursion and a forward pass solve
it in O(N (nx^3 + nu^3)); when the reduced Hessian is positive definite the step equals the
dense Newton step. Every stage pivot block ``G_ww`` is factorised by an explicit Cholesky,
whose smallest pivot is returned so that the caller can regularise (``mu``, added in
range-scaled inputs as in the dense solver) when it is not positive.

All passes are CasADi ``mapaccum``/``map`` over compiled stage kernels, so the function's
size does not grow with N.
"""

from __future__ import annotations

import casadi as ca

from formulations.problem import Problem
from solvers.barrier import barrier


def _cholesky_solve(G: ca.SX, R: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``G^-1 R`` for a small symmetric ``G`` by an unrolled Cholesky; also the min pivot."""
    n = G.shape[0]
    L = ca.SX.zeros(n, n)
    pivots = []
    for j in range(n):
        d = G[j, j] - sum((L[j, k] ** 2 for k in range(j)), ca.SX(0))
        pivots.append(d)
        L[j, j] = ca.sqrt(d)
        for i in range(j + 1, n):
            L[i, j] = (G[i, j] - sum((L[i, k] * L[j, k] for k in range(j)), ca.SX(0))) / L[j, j]
    Y = ca.SX.zeros(*R.shape)  # forward substitution L Y = R
    for i in range(n):
        Y[i, :] = (
            R[i, :] - sum((L[i, k] * Y[k, :] for k in range(i)), ca.SX.zeros(1, R.shape[1]))
        ) / L[i, i]
    Z = ca.SX.zeros(*R.shape)  # back substitution L^T Z = Y
    for i in range(n - 1, -1, -1):
        Z[i, :] = (
            Y[i, :] - sum((L[k, i] * Z[k, :] for k in range(i + 1, n)), ca.SX.zeros(1, R.shape[1]))
        ) / L[i, i]
    return Z, ca.mmin(ca.vertcat(*pivots))


def build_riccati_newton(problem: Problem, gauss_newton: bool = False) -> ca.Function:
    """``(xi0, U (4, N), alpha, mu, gamma) -> (F (4N), d (4N), phi, min_pivot)``.

    ``F`` is the PMP residual ``H_w`` (stage-major), ``d`` the Newton direction of the
    barrier objective ``phi`` with ``mu`` (range-scaled) added to every ``G_ww`` block.
    With ``gauss_newton`` the stage blocks are ``2 J_r^T J_r`` of the weighted residuals
    plus the barrier's Hessian (the costate's curvature ``lam^T d^2 h_d`` and the
    residuals' own curvature dropped, as iLQR drops them from DDP): the subproblem is then
    convex and ``d`` a descent direction of ``phi`` wherever the exact one is not. The
    barrier weight ``gamma`` is an input (one compiled library for every gamma).
    """
    N, nx, nu = problem.N, problem.nx, problem.nu
    width = ca.DM(problem.ub - problem.lb)
    x, w, lam = ca.SX.sym("x", nx), ca.SX.sym("w", nu), ca.SX.sym("lam", nx)
    sr, vsr, alpha, mu = ca.SX.sym("sr"), ca.SX.sym("vsr"), ca.SX.sym("alpha"), ca.SX.sym("mu")
    gamma = ca.SX.sym("gamma")
    L1, L2 = problem.stage_costs(x, w, sr, vsr)
    E1, E2 = problem.terminal_costs(x, w, sr, vsr)
    x_next = problem.step(x, w)
    b = barrier(w, problem.lb, problem.ub)
    ell = alpha * L1 + (1 - alpha) * L2 - gamma * b
    E = alpha * E1 + (1 - alpha) * E2
    H = ell + ca.dot(lam, x_next)
    H_x, H_w = ca.gradient(H, x), ca.gradient(H, w)
    if gauss_newton:
        R = problem.stage_residual(x, w, sr, vsr, alpha)
        Jx, Jw = ca.jacobian(R, x), ca.jacobian(R, w)
        Hxx, Hxw = 2 * Jx.T @ Jx, 2 * Jx.T @ Jw
        Hww = 2 * Jw.T @ Jw + ca.hessian(-gamma * b, w)[0]
    else:
        Hxx = ca.jacobian(H_x, x)
        Hxw = ca.jacobian(H_x, w)
        Hww = ca.jacobian(H_w, w)
    A, B = ca.jacobian(x_next, x), ca.jacobian(x_next, w)
    dense = ca.densify
    costate = ca.Function("pmp_costate_step", [lam, x, w, sr, vsr, alpha, gamma], [H_x, H_w])
    blocks = ca.Function("pmp_stage_blocks", [x, w, sr, vsr, alpha, lam, gamma],
                         [dense(A), dense(B), dense(Hxx), dense(Hxw), dense(Hww)])  # fmt: skip
    E_x, E_w = ca.gradient(E, x), ca.gradient(E, w)
    if gauss_newton:
        RT = problem.terminal_residual(x, w, sr, vsr, alpha)
        JTx, JTw = ca.jacobian(RT, x), ca.jacobian(RT, w)
        Txx, Txw, Tww = 2 * JTx.T @ JTx, 2 * JTx.T @ JTw, 2 * JTw.T @ JTw
    else:
        Txx, Txw, Tww = ca.jacobian(E_x, x), ca.jacobian(E_x, w), ca.jacobian(E_w, w)
    terminal = ca.Function(
        "pmp_terminal_blocks", [x, w, sr, vsr, alpha],
        [E_x, E_w, dense(Txx), dense(Txw), dense(Tww)],
    )  # fmt: skip
    stage_phi = ca.Function("pmp_stage_phi", [x, w, sr, vsr, alpha, gamma], [ell])
    step = ca.Function("pmp_step", [x, w], [x_next])

    # Riccati kernel: accumulators (P, p), per stage the blocks and H_w.
    P, p = ca.SX.sym("P", nx, nx), ca.SX.sym("p", nx)
    As, Bs = ca.SX.sym("A", nx, nx), ca.SX.sym("B", nx, nu)
    Qxx, Qxw, Qww = ca.SX.sym("Qxx", nx, nx), ca.SX.sym("Qxw", nx, nu), ca.SX.sym("Qww", nu, nu)
    hw = ca.SX.sym("hw", nu)
    Guu = Qww + ca.diag(mu / width**2) + Bs.T @ P @ Bs
    Gux = Qxw.T + Bs.T @ P @ As
    Gxx = Qxx + As.T @ P @ As
    sol, pivot = _cholesky_solve(Guu, ca.horzcat(Gux, hw + Bs.T @ p))
    K, kff = -sol[:, :nx], -sol[:, nx]
    P_prev = Gxx + Gux.T @ K
    riccati = ca.Function(
        "pmp_riccati_step", [P, p, As, Bs, Qxx, Qxw, Qww, hw, mu],
        [0.5 * (P_prev + P_prev.T), As.T @ p + Gux.T @ kff, K, kff, pivot],
    )  # fmt: skip
    dx = ca.SX.sym("dx", nx)
    Ks, kffs = ca.SX.sym("K", nu, nx), ca.SX.sym("kff", nu)
    dw = Ks @ dx + kffs
    forward = ca.Function("pmp_forward_step", [dx, Ks, kffs, As, Bs], [As @ dx + Bs @ dw, dw])

    # Horizon function in MX: every pass is a mapaccum/map over the kernels above.
    xi0, U = ca.MX.sym("xi0", nx), ca.MX.sym("U", nu, N)
    a, m, g = ca.MX.sym("alpha"), ca.MX.sym("mu"), ca.MX.sym("gamma")
    s_r, v_sr = problem.speed_reference(xi0[6])
    X_next = step.mapaccum("pmp_rollout", N)(xi0, U)
    X = ca.horzcat(xi0, X_next)
    rev = list(range(N - 1, -1, -1))
    lam_N, E_w_N, E_xx, E_xw, E_ww = terminal(X[:, N], U[:, N - 1], s_r[N], v_sr[N], a)
    a_row, g_row = ca.repmat(a, 1, N), ca.repmat(g, 1, N)
    lam_rev, Hw_rev = costate.mapaccum("pmp_costates", N)(
        lam_N, X[:, rev], U[:, rev], s_r[:, rev], v_sr[:, rev], a_row[:, rev], g_row
    )
    lam_seq = ca.horzcat(lam_rev[:, rev[1:]], lam_N) if N > 1 else lam_N  # lam_1 .. lam_N
    Hw = Hw_rev[:, rev]
    Hw = ca.horzcat(Hw[:, : N - 1], Hw[:, N - 1] + E_w_N)
    A_all, B_all, Qxx_all, Qxw_all, Qww_all = blocks.map("pmp_blocks", "serial", N, [], [])(
        X[:, :N], U, s_r[:, :N], v_sr[:, :N], a_row, lam_seq, g_row
    )
    # Fold the terminal cost's dependence on w_{N-1} into stage N-1.
    A_l, B_l = A_all[:, -nx:], B_all[:, -nu:]
    Qxw_all = ca.horzcat(Qxw_all[:, : (N - 1) * nu], Qxw_all[:, -nu:] + A_l.T @ E_xw)
    Qww_l = Qww_all[:, -nu:] + B_l.T @ E_xw + E_xw.T @ B_l + E_ww
    Qww_all = ca.horzcat(Qww_all[:, : (N - 1) * nu], Qww_l)

    def cols(M: ca.MX, size: int, order: list[int]) -> ca.MX:
        return ca.horzcat(*[M[:, k * size : (k + 1) * size] for k in order])

    _, _, K_rev, kff_rev, piv = riccati.mapaccum("pmp_riccati", N, 2, {})(
        E_xx, ca.MX.zeros(nx), cols(A_all, nx, rev), cols(B_all, nu, rev),
        cols(Qxx_all, nx, rev), cols(Qxw_all, nu, rev), cols(Qww_all, nu, rev), Hw[:, rev],
        ca.repmat(m, 1, N),
    )  # fmt: skip
    _, dW = forward.mapaccum("pmp_forward", N)(
        ca.MX.zeros(nx), cols(K_rev, nx, rev), kff_rev[:, rev], A_all, B_all
    )
    terminal_phi = ca.Function("pmp_terminal_phi", [x, w, sr, vsr, alpha], [E])(
        X[:, N], U[:, N - 1], s_r[N], v_sr[N], a
    )
    phi = terminal_phi + ca.sum2(
        stage_phi.map("pmp_phi", "serial", N, [], [])(
            X[:, :N], U, s_r[:, :N], v_sr[:, :N], a_row, g_row
        )
    )
    name = "pmp_riccati_gauss_newton" if gauss_newton else "pmp_riccati_newton"
    return ca.Function(
        name, [xi0, U, a, m, g], [ca.vec(Hw), ca.vec(dW), phi, ca.mmin(piv)],
        ["xi0", "U", "alpha", "mu", "gamma"], ["F", "d", "phi", "min_pivot"],
    )  # fmt: skip
