"""O(N) Newton step of the barrier PMP by a Riccati recursion over the stages.

The Newton step of the reduced barrier objective ``Phi(U)`` is the solution of a
linear-quadratic subproblem in the stage deviations (D. Dunn and D. Bertsekas, "Efficient
dynamic programming implementations of Newton's method for unconstrained optimal control
problems", JOTA 63, 1989)::

    min  sum_k 1/2 [dx; dw]^T [Qxx Qxw; Qwx Qww]_k [dx; dw] + H_w,k^T dw_k
    s.t. dx_{k+1} = A_k dx_k + B_k dw_k,  dx_0 = 0

with ``Q = d^2 H_k`` (the discrete Hamiltonian with the costate ``lam_{k+1}``, barrier
included) and ``A, B`` the Euler Jacobians. The last stage carries the terminal cost:
its blocks are the second derivatives of ``l_{N-1}(x, w) + E(h_d(x, w), w)`` in
``(x, w)``. A backward Riccati recursion and a forward pass solve the subproblem in
O(N (nx^3 + nu^3)); when the reduced Hessian is positive definite the step equals the
dense Newton step. Every stage pivot block ``G_ww`` is factorised by an explicit Cholesky,
whose smallest pivot is returned so that the caller can regularise (``mu``, added in
range-scaled inputs as in the dense solver) when it is not positive.

One backward kernel per stage computes the costate, the Hamiltonian's gradient and
second derivatives and the Riccati step together, from the model's expressions, so that
CasADi keeps the structural zeros of ``A`` and ``B`` (``B`` is a constant diagonal here)
and of the Hessian blocks; the cost-to-go matrix travels as its lower triangle. The
passes are CasADi ``mapaccum`` over these kernels: the generated C holds each kernel once
(its size grows with N only by the calls' argument set-up; docs/solvers.md, "Compiled
code") and gcc compiles it in seconds at any N. The runtime parameters ``theta`` (the
path's and the vehicle's coefficients, the desired surge) are an
input of every kernel and of the step, never constants of the graph. Besides the direction
``d = dW`` the step returns the stage gains ``dw_k = K_k dx_k + kff_k``
(:mod:`solvers.pmp.feedback` uses them) and the costates with the changes the subproblem
predicts for them (the lifted iteration of :mod:`solvers.pmp.newton`).
"""

from __future__ import annotations

import casadi as ca

from formulations.graph_memo import per_process
from solvers.pmp.barrier import BarrierModel, barrier, barrier_stage_cost, weighted_terminal_cost
from solvers.symbolic_linalg import cholesky_solve


def lower_triangle(M: ca.SX) -> ca.SX:
    """The lower triangle of the square ``M`` as a column-major vector (n (n+1) / 2,)."""
    n = M.shape[0]
    return ca.vertcat(*[M[i, j] for j in range(n) for i in range(j, n)])


def symmetric(v: ca.SX, n: int) -> ca.SX:
    """The symmetric n x n matrix whose lower triangle is ``v`` (:func:`lower_triangle`)."""
    M = ca.SX(n, n)
    index = 0
    for j in range(n):
        for i in range(j, n):
            M[i, j] = v[index]
            M[j, i] = v[index]
            index += 1
    return M


class _Stage:
    """Symbols and expressions of one stage: state ``x``, input ``w``, speed reference
    ``(sr, vsr)`` of this stage and ``(sr_N, vsr_N)`` of the terminal one, weight
    ``alpha``, barrier weight ``gamma``, costate ``lam`` of the next stage, cost-to-go
    ``(P, p)`` of the next stage (``P`` as its lower triangle), regularisation ``mu``, the
    estimate ``lam_h`` of the next costate that the Hessian uses where ``lifted`` is 1, and
    the runtime parameters ``theta``."""

    def __init__(self, model: BarrierModel) -> None:
        nx, nu = model.nx, model.nu
        self.model, self.gamma = model, ca.SX.sym("gamma")
        self.theta = ca.SX.sym("theta", model.n_theta)
        self.x, self.w = ca.SX.sym("x", nx), ca.SX.sym("w", nu)
        self.sr, self.vsr = ca.SX.sym("sr"), ca.SX.sym("vsr")
        self.sr_N, self.vsr_N = ca.SX.sym("sr_N"), ca.SX.sym("vsr_N")
        self.alpha, self.mu = ca.SX.sym("alpha"), ca.SX.sym("mu")
        self.lam = ca.SX.sym("lam", nx)
        self.P_low = ca.SX.sym("P", nx * (nx + 1) // 2)
        self.p = ca.SX.sym("p", nx)
        self.lam_h, self.lifted = ca.SX.sym("lam_h", nx), ca.SX.sym("lifted")
        self.z = ca.vertcat(self.x, self.w)
        self.x_next = model.functions.step(self.x, self.w, self.theta)
        self.b = barrier(self.w, *model.bounds())
        self.ell = barrier_stage_cost(model, self.x, self.w, self.sr, self.vsr, self.alpha,
                                      self.gamma, self.theta)  # fmt: skip
        self.E = weighted_terminal_cost(model, self.x_next, self.w, self.sr_N, self.vsr_N,
                                        self.alpha, self.theta)  # fmt: skip
        self.A = ca.jacobian(self.x_next, self.x)
        self.B = ca.jacobian(self.x_next, self.w)

    def residual(self, last: bool) -> ca.SX:
        """The weighted residuals whose squared norm is the stage's cost (with the
        terminal cost at the last stage), for the Gauss-Newton blocks."""
        f, args = self.model.functions, (self.sr, self.vsr, self.alpha, self.theta)
        R = f.stage_residual(self.x, self.w, *args)
        if last:
            RT = f.terminal_residual(self.x_next, self.w, self.sr_N, self.vsr_N, self.alpha,
                                     self.theta)  # fmt: skip
            R = ca.vertcat(R, RT)
        return R


def _backward_kernel(stage: _Stage, last: bool, gauss_newton: bool, name: str) -> ca.Function:
    """One stage of the backward pass.

    General stage: ``(lam', P', p', x, w, sr, vsr, alpha, mu, lam_h, lifted, gamma, theta) ->
    (lam, P, p, H_w, K, kff, pivot, phi_k)`` with the primed accumulators of the next stage
    (the exact Hessian takes the costate ``lam_h`` instead of ``lam'`` where ``lifted`` is
    1); the last stage: ``(x, w, sr, vsr, sr_N, vsr_N, alpha, mu, gamma, theta) -> (the
    same)``, its
    next-stage terms being the terminal cost's. ``phi_k`` is the stage's share of the
    barrier objective.
    """
    s, nx = stage, stage.model.nx
    lb, ub = s.model.bounds()
    width = ca.DM(ub - lb)
    if last:
        H = s.ell + s.E
        phi = H
    else:
        H = s.ell + ca.dot(s.lam, s.x_next)
        phi = s.ell
    grad = ca.gradient(H, s.z)
    H_x, H_w = grad[:nx], grad[nx:]
    if gauss_newton:
        J = ca.jacobian(s.residual(last), s.z)
        Hzz = 2 * J.T @ J
        Hzz[nx:, nx:] = Hzz[nx:, nx:] + ca.hessian(-s.gamma * s.b, s.w)[0]
    elif last:
        Hzz = ca.hessian(H, s.z)[0]
    else:
        costate = ca.if_else(s.lifted, s.lam_h, s.lam)
        Hzz = ca.hessian(s.ell + ca.dot(costate, s.x_next), s.z)[0]
    Hxx, Hxw, Hww = Hzz[:nx, :nx], Hzz[:nx, nx:], Hzz[nx:, nx:]
    Guu = Hww + ca.diag(s.mu / width**2)
    Gux, Gxx, rhs = Hxw.T, Hxx, H_w
    if not last:  # the next stage's cost-to-go through the dynamics
        P = symmetric(s.P_low, nx)
        PA, PB = P @ s.A, P @ s.B
        Guu = Guu + s.B.T @ PB
        Gux = Gux + s.B.T @ PA
        Gxx = Gxx + s.A.T @ PA
        rhs = rhs + s.B.T @ s.p
    sol, pivot = cholesky_solve(Guu, ca.horzcat(Gux, rhs))
    K, kff = -sol[:, :nx], -sol[:, nx]
    P_prev = lower_triangle(Gxx + Gux.T @ K)
    p_prev = Gux.T @ kff if last else s.A.T @ s.p + Gux.T @ kff
    outputs = [H_x, P_prev, p_prev, H_w, K, kff, pivot, phi]
    if last:
        inputs = [s.x, s.w, s.sr, s.vsr, s.sr_N, s.vsr_N, s.alpha, s.mu, s.gamma, s.theta]
    else:
        inputs = [s.lam, s.P_low, s.p, s.x, s.w, s.sr, s.vsr, s.alpha, s.mu, s.lam_h, s.lifted,
                  s.gamma, s.theta]  # fmt: skip
    return ca.Function(name, inputs, [ca.densify(o) for o in outputs])


def _forward_kernel(stage: _Stage) -> ca.Function:
    """``(dx, x, w, K, kff, P, p, theta) -> (dx_next, dw, dlam)``: one stage of the
    linearised rollout under ``dw = K dx + kff``, and the change ``dlam = P dx + p`` of this
    stage's costate that the subproblem predicts (``(P, p)`` this stage's cost-to-go)."""
    s, nx, nu = stage, stage.model.nx, stage.model.nu
    dx, K, kff = ca.SX.sym("dx", nx), ca.SX.sym("K", nu, nx), ca.SX.sym("kff", nu)
    dw = K @ dx + kff
    dlam = symmetric(s.P_low, nx) @ dx + s.p
    return ca.Function("pmp_forward_step", [dx, s.x, s.w, K, kff, s.P_low, s.p, s.theta],
                       [ca.densify(s.A @ dx + s.B @ dw), dw, dlam])  # fmt: skip


def columns(M: ca.MX, size: int, order: list[int]) -> ca.MX:
    """The column blocks of width ``size`` of ``M`` in ``order`` (one nonzero copy)."""
    index = [k * size + j for k in order for j in range(size)]
    return M[:, index]


def _backward_sweep(
    general: ca.Function, last: ca.Function, name: str, X: ca.MX, U: ca.MX, s_r: ca.MX,
    v_sr: ca.MX, scalars: tuple[ca.MX, ca.MX, ca.MX], Lam_h: ca.MX, lifted: ca.MX,
    theta: ca.MX,
) -> tuple[ca.MX, ...]:  # fmt: skip
    """The backward Riccati recursion over stages N-1 .. 0 of the rollout ``X`` under
    ``U``: ``last`` on stage N-1 (with the terminal cost), then ``general`` mapped over
    N-2 .. 0 (``scalars`` = (alpha, mu, gamma); ``theta`` the runtime parameters).
    Returns, in stage order, (H_w (4, N), K (4, 7N), kff (4, N), the smallest pivot, phi,
    the cost-to-go P_k (7, 7N) and p_k (7, N) of stages 0 .. N-1, the costates
    lam_1 .. lam_{N-1} (7, N-1))."""
    nx, N = X.shape[0], U.shape[1]
    a, m, g = scalars
    lam, P, p, Hw_l, K_l, kff_l, piv_l, phi_l = last(
        X[:, N - 1], U[:, N - 1], s_r[N - 1], v_sr[N - 1], s_r[N], v_sr[N], a, m, g, theta
    )
    if N == 1:
        return Hw_l, K_l, kff_l, piv_l, phi_l, P, p, ca.MX(nx, 0)
    rev = list(range(N - 2, -1, -1))  # stages N-2 .. 0
    sweep = general.mapaccum(name, N - 1, 3, {})
    lam_r, P_r, p_r, Hw_r, K_r, kff_r, piv_r, phi_r = sweep(
        lam, P, p, X[:, rev], U[:, rev], s_r[:, rev], v_sr[:, rev],
        ca.repmat(a, 1, N - 1), ca.repmat(m, 1, N - 1), Lam_h[:, rev],
        ca.repmat(lifted, 1, N - 1), ca.repmat(g, 1, N - 1), ca.repmat(theta, 1, N - 1),
    )  # fmt: skip
    back = list(range(N - 2, -1, -1))  # the sweep's outputs back into stage order
    return (ca.horzcat(Hw_r[:, back], Hw_l), ca.horzcat(columns(K_r, nx, back), K_l),
            ca.horzcat(kff_r[:, back], kff_l), ca.fmin(ca.mmin(piv_r), piv_l),
            ca.sum2(phi_r) + phi_l, ca.horzcat(P_r[:, back], P), ca.horzcat(p_r[:, back], p),
            ca.horzcat(lam_r[:, back[1:]], lam))  # fmt: skip


@per_process
def build_riccati_newton(model: BarrierModel, gauss_newton: bool = False) -> ca.Function:
    """``(xi0, U (4, N), alpha, mu, Lam_h (7, N-1), lifted, gamma, theta) -> (F (4N), d (4N),
    phi, min_pivot, X (7, N+1), K (4, 7N), kff (4, N), dX (7, N), Lam (7, N-1), dLam (7,
    N-1))`` of ``model`` with the runtime parameters ``theta``.

    ``F`` is the PMP residual ``H_w`` (stage-major), ``d`` the Newton direction of the
    barrier objective ``phi`` with ``mu`` (range-scaled) added to every ``G_ww`` block,
    ``X`` the Euler rollout of ``U`` from ``xi0``, and ``K = [K_0 ... K_{N-1}]``, ``kff``
    the stage gains of the direction (``d_k = K_k dx_k + kff_k`` along the linearised
    rollout, whose states ``dX = [dx_0 ... dx_{N-1}]``). ``Lam = [lam_1 ... lam_{N-1}]``
    are the costates of the rollout and ``dLam`` their changes that the subproblem
    predicts for the step ``d``. With ``lifted`` = 1 the
    exact blocks of stage k take the costate ``Lam_h[:, k]`` for ``lam_{k+1}`` (an
    estimate carried over from the previous step) in the costate curvature
    ``lam^T d^2 h_d``; the residual ``F`` is always the exact gradient. With
    ``gauss_newton`` the stage blocks are ``2 J_r^T J_r`` of the weighted residuals plus
    the barrier's Hessian (the costate's curvature and the residuals' own curvature
    dropped, as iLQR drops them from DDP): the subproblem is then convex and ``d`` a
    descent direction of ``phi`` wherever the exact one is not.
    """
    N, nx, nu = model.N, model.nx, model.nu
    stage = _Stage(model)
    tag = "pmp_gn" if gauss_newton else "pmp"
    general = _backward_kernel(stage, False, gauss_newton, f"{tag}_backward_step")
    last = _backward_kernel(stage, True, gauss_newton, f"{tag}_last_backward_step")
    forward = _forward_kernel(stage)
    step = ca.Function("pmp_step", [stage.x, stage.w, stage.theta], [stage.x_next])

    xi0, U = ca.MX.sym("xi0", nx), ca.MX.sym("U", nu, N)
    a, m = ca.MX.sym("alpha"), ca.MX.sym("mu")
    Lam_h, lifted, g = ca.MX.sym("Lam_h", nx, N - 1), ca.MX.sym("lifted"), ca.MX.sym("gamma")
    theta = ca.MX.sym("theta", model.n_theta)
    thetas = ca.repmat(theta, 1, N)
    s_r, v_sr = model.functions.speed_reference(xi0[6], theta)
    X = ca.horzcat(xi0, step.mapaccum("pmp_rollout", N)(xi0, U, thetas))
    Hw, K, kff, min_pivot, phi, P_all, p_all, Lam = _backward_sweep(
        general, last, f"{tag}_backward", X, U, s_r, v_sr, (a, m, g), Lam_h, lifted, theta
    )
    dX_next, dW, dlam = forward.mapaccum("pmp_forward", N)(
        ca.MX.zeros(nx), X[:, :N], U, K, kff, P_all, p_all, thetas
    )
    dX = ca.horzcat(ca.MX.zeros(nx), dX_next[:, : N - 1])  # dx_0 .. dx_{N-1}
    dLam = dlam[:, 1:]  # stages 1 .. N-1
    name = "pmp_riccati_gauss_newton" if gauss_newton else "pmp_riccati_newton"
    return ca.Function(
        name, [xi0, U, a, m, Lam_h, lifted, g, theta],
        [ca.vec(Hw), ca.vec(dW), phi, min_pivot, X, K, kff, dX, Lam, dLam],
        ["xi0", "U", "alpha", "mu", "Lam_h", "lifted", "gamma", "theta"],
        ["F", "d", "phi", "min_pivot", "X", "K", "kff", "dX", "Lam", "dLam"],
    )  # fmt: skip
