"""The CasADi functions of the SQP's QP subproblem: ``sqp_linearise`` (the stage blocks,
gradients, dynamics Jacobians and defects of one linearisation, with the exact Hessian's
Gauss-Newton blocks and convexification too), ``sqp_merit`` (cost and defects) and
``sqp_euler_step`` (the prediction model's step), built once per problem structure and
compiled to C (:mod:`solvers.compiled`)."""

from __future__ import annotations

from typing import Literal

import casadi as ca

from formulations.graph_memo import per_process
from formulations.problem import ParametricFunctions, Problem
from solvers.compiled import (
    FLAT_MAX_N,
    CompiledFunctions,
    compile_stagewise_located,
    stagewise_graphs,
)
from solvers.sqp.convexify import convexify_function

Hessian = Literal["gauss-newton", "exact"]


def linearisation_functions(problem: Problem, hessian: Hessian, compiled: bool,
                            convexified: bool = True) -> CompiledFunctions:  # fmt: skip
    """``sqp_linearise``, ``sqp_merit`` and ``sqp_euler_step`` of ``problem`` (compiled
    when ``compiled``, else interpreted, with the note and the library: see
    :class:`~solvers.compiled.CompiledFunctions`), each with the runtime parameters
    ``theta`` (``problem.theta``) as its last input; built once per process for each
    structure (problems that differ only in ``theta`` share them and their library).
    ``convexified`` False: the exact Hessian's linearisation without the convexification's
    outputs."""
    return _linearisation_functions(problem.parametric, problem.N, problem.nx, problem.nu,
                                    hessian, compiled, convexified)  # fmt: skip


@per_process
def _linearisation_functions(parametric: ParametricFunctions, N: int, nx: int, nu: int,
                             hessian: Hessian, compiled: bool, convexified: bool
                             ) -> CompiledFunctions:  # fmt: skip
    """:func:`linearisation_functions` from what its graphs are built of: the parametric
    functions and the sizes (no scenario value)."""
    stages = _stage_functions(parametric, nx, nu, hessian)
    funcs = _horizon_functions(parametric, N, nx, nu, hessian, *stages,
                               convexified=convexified)  # fmt: skip
    if not compiled:
        return CompiledFunctions(stagewise_graphs(funcs, N), "interpreted", None)
    exact = hessian == "exact"
    raw = "_raw" if exact and not convexified else ""
    tag = f"sqp_{hessian.replace('-', '_')}{raw}_N{N}"
    # Flat graphs at -Og (about as fast as -O2 for a quarter of the gcc time). The
    # convexified exact one is flat up to N = 10 and looped beyond at -O3; the
    # unconvexified one and the Gauss-Newton one looped at every N at -O3: the levels
    # that made the shortest steps (docs/solvers.md, "Compiled code").
    flat_max_n = FLAT_MAX_N if exact and convexified else 0
    return compile_stagewise_located(tag, funcs, N, "-Og", "-O3", flat_max_n)


def dynamics_patterns(problem: Problem) -> tuple[ca.Sparsity, ca.Sparsity]:
    """The structural patterns of every stage's ``A = df/dx`` (nx, nx) and ``B = df/dw``
    (nx, nu) in ``sqp_linearise`` (the same Jacobians of the problem's Euler step): the
    entries outside them are exact zeros at every point."""
    return _dynamics_patterns(problem.parametric, problem.nx, problem.nu)


@per_process
def _dynamics_patterns(parametric: ParametricFunctions, nx: int, nu: int
                       ) -> tuple[ca.Sparsity, ca.Sparsity]:  # fmt: skip
    """:func:`dynamics_patterns` from the parametric functions and the sizes."""
    x, w = ca.SX.sym("x", nx), ca.SX.sym("w", nu)
    f = parametric.step(x, w, ca.SX.sym("theta", len(parametric.theta_names)))
    return ca.jacobian(f, x).sparsity(), ca.jacobian(f, w).sparsity()


def _stage_functions(parametric: ParametricFunctions, nx: int, nu: int, hessian: Hessian
                     ) -> tuple[ca.Function, ca.Function, ca.Function]:  # fmt: skip
    """One stage's ``sqp_stage`` (Hessian block, gradient, A, B, defect, cost; the
    Gauss-Newton block too with the exact Hessian), ``sqp_terminal`` and
    ``sqp_merit_stage`` (cost and defect), each with ``theta`` last."""
    p = parametric
    x, w, x1 = ca.SX.sym("x", nx), ca.SX.sym("w", nu), ca.SX.sym("x_next", nx)
    sr, vsr, alpha = ca.SX.sym("sr"), ca.SX.sym("vsr"), ca.SX.sym("alpha")
    theta = ca.SX.sym("theta", len(p.theta_names))
    xw = ca.vertcat(x, w)
    R = p.stage_residual(x, w, sr, vsr, alpha, theta)
    Jr = ca.jacobian(R, xw)
    f = p.step(x, w, theta)
    dense = ca.densify
    mult = ca.SX.sym("y", nx)
    RT = p.terminal_residual(x, w, sr, vsr, alpha, theta)
    JT = ca.jacobian(RT, xw)
    exact = hessian == "exact"
    gn_stage, gn_term = 2 * Jr.T @ Jr, 2 * JT.T @ JT
    if exact:  # the Gauss-Newton blocks too, for the globalisation phase
        H_stage = ca.hessian(ca.sumsqr(R) - ca.dot(mult, f), xw)[0]
        H_term = ca.hessian(ca.sumsqr(RT), xw)[0]
    else:
        H_stage, H_term = gn_stage, gn_term
    stage = ca.Function(
        "sqp_stage", [x, w, x1, sr, vsr, alpha, mult, theta],
        [dense(H_stage), dense(2 * Jr.T @ R), dense(ca.jacobian(f, x)),
         dense(ca.jacobian(f, w)), f - x1, ca.sumsqr(R),
         *([dense(gn_stage)] if exact else [])],
    )  # fmt: skip
    terminal = ca.Function(
        "sqp_terminal", [x, w, sr, vsr, alpha, theta],
        [dense(H_term), dense(2 * JT.T @ RT), ca.sumsqr(RT),
         *([dense(gn_term)] if exact else [])],
    )  # fmt: skip
    merit_stage = ca.Function("sqp_merit_stage", [x, w, x1, sr, vsr, alpha, theta],
                              [ca.sumsqr(R), f - x1])  # fmt: skip
    return stage, terminal, merit_stage


def _horizon_functions(parametric: ParametricFunctions, N: int, nx: int, nu: int,
                       hessian: Hessian, stage: ca.Function, terminal: ca.Function,
                       merit_stage: ca.Function, convexified: bool = True
                       ) -> list[ca.Function]:  # fmt: skip
    """``sqp_linearise``, ``sqp_merit`` and ``sqp_euler_step`` over the horizon: the
    stage functions mapped over the columns [x_k; w_k] (k < N) of ``XW``, x_N apart, with
    ``theta`` the last input of each. MX graphs, in which the map is one call (a loop in
    C): :func:`~solvers.compiled.compile_stagewise` expands them into flat SX at short
    horizons. The exact Hessian's linearisation has the Gauss-Newton blocks too and, when
    ``convexified``, the convexification's outputs."""
    p = parametric
    exact = hessian == "exact"
    XW = ca.MX.sym("XW", nx + nu, N)
    xN = ca.MX.sym("xN", nx)
    xi0 = ca.MX.sym("xi0", nx)
    a = ca.MX.sym("alpha")
    theta = ca.MX.sym("theta", len(p.theta_names))
    s_r, v_sr = p.speed_reference(xi0[6], theta)
    X_next = ca.horzcat(XW[:nx, 1:], xN)
    Y = ca.MX.sym("Y", nx, N)
    args = [XW[:nx, :], XW[nx:, :], X_next, s_r[:, :N], v_sr[:, :N], ca.repmat(a, 1, N)]
    thetas = ca.repmat(theta, 1, N)
    H, g, A, B, d, ell, *H_gn = stage.map(N)(*args, Y, thetas)
    HT, gT, ET, *HT_gn = terminal(xN, XW[nx:, N - 1], s_r[N], v_sr[N], a, theta)
    ins, names = [XW, xN, xi0, a], ["XW", "xN", "xi0", "alpha"]
    lin_ins, lin_names = [*ins, Y, theta], [*names, "Y", "theta"]
    out_names = ["H", "g", "A", "B", "defect", "HT", "gT", "J"]
    outs = [ca.vec(H), ca.vec(g), ca.vec(A), ca.vec(B), ca.vec(d), ca.vec(HT), gT,
            ca.sum2(ell) + ET, *(ca.vec(h) for h in H_gn + HT_gn)]  # fmt: skip
    if exact:
        out_names += ["H_gn", "HT_gn"]
    if exact and convexified:  # the convexification in the same call
        out_names += ["cvx_H", "cvx_lin", "cvx_P_next", "cvx_T_xw", "cvx_min_pivot", "cvx_P_0"]
        cvx = convexify_function(N, nx, nu)(outs[0], outs[5], outs[2], outs[3], outs[4])
        outs += [ca.densify(o) for o in cvx]
    lin = ca.Function("sqp_linearise", lin_ins, outs, lin_names, out_names)
    ell_m, d_m = merit_stage.map(N)(*args, thetas)
    merit = ca.Function("sqp_merit", [*ins, theta], [ca.sum2(ell_m) + ET, ca.vec(d_m)],
                        [*names, "theta"], ["J", "defect"])  # fmt: skip
    xs, ws = ca.SX.sym("x", nx), ca.SX.sym("w", nu)
    ts = ca.SX.sym("theta", len(p.theta_names))
    step = ca.Function("sqp_euler_step", [xs, ws, ts], [p.step(xs, ws, ts)],
                       ["x", "w", "theta"], ["x_next"])  # fmt: skip
    return [lin, merit, step]
