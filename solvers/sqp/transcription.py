"""The Gauss-Newton QP subproblem of the multiple-shooting SQP, with a fixed sparsity.

Variables, stage-interleaved like the IPOPT transcription:
``z = [x_0, w_0, x_1, w_1, ..., x_{N-1}, w_{N-1}, x_N]`` (n = 11 N + 7). At a linearisation
point ``z`` the QP in the step ``d`` is (OSQP's form)::

    min 1/2 d^T P d + q^T d   s.t.   l <= A d <= u

with ``P = 2 sum J_k^T J_k`` (Gauss-Newton: every cost is ``|R|^2`` with the weighted
residuals of :mod:`formulations.problem`), ``q = 2 sum J_k^T R_k`` (the exact gradient),
or, with ``hessian="exact"``, the stage blocks of the exact Lagrangian Hessian
``d^2(|R_k|^2 - y_k^T h_d(x_k, w_k))`` (``y_k`` the multipliers of the dynamics rows),
made convex without changing the QP's solution by :func:`convexify` (a backward Riccati
sweep; Verschueren, Zanelli, Diehl, "A sparsity preserving convexification procedure for
indefinite quadratic programs arising in direct optimal control", SIAM J. Optim. 27,
2017): on this problem the stage blocks are indefinite at the optimum (the dynamics'
curvature weighted by multipliers that carry the 1e5 position weights) while the reduced
Hessian is positive definite, and a blockwise projection would change the QP and slow the
SQP (docs/solvers.md, "The SQP's settings"). A Riccati-based QP solver needs no convex
QP, only each stage's reduced input Hessian positive definite, the condition the
convexification checks: such a backend gets the exact blocks as they are
(``convexified=False``; the same solution, without the cost of the sweep);
and rows ``[initial state; linearised Euler dynamics; input boxes]``::

    d_x0                             = xi0 - x_0
    d_x{k+1} - A_k d_xk - B_k d_wk   = h_d(x_k, w_k) - x_{k+1}
    lb - w_k <= d_wk                 <= ub - w_k

Stage quantities come from one compiled CasADi ``map`` over the stages; they are scattered
into the CSC value arrays of P (upper triangle) and A by precomputed index arrays, so a
linearisation has no Python loop over stages and the sparsity never changes (which lets
OSQP update its matrices in place).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import casadi as ca
import numpy as np
import scipy.linalg.lapack as lapack
import scipy.sparse as sp
from numpy.typing import NDArray

from formulations.graph_memo import per_process
from formulations.numeric import BufferedFunction
from formulations.problem import ParametricFunctions, Problem
from solvers.base import FloatArray
from solvers.compiled import (
    FLAT_MAX_N,
    CompiledFunctions,
    compile_stagewise_located,
    stagewise_graphs,
)
from solvers.multiple_shooting import pack_stagewise, unpack_stagewise
from solvers.symbolic_linalg import cholesky_solve

IntArray = NDArray[np.int64]
Hessian = Literal["gauss-newton", "exact"]


@dataclass
class QpData:
    """One linearisation: CSC values of A (fixed pattern) and, on first use, of P (upper
    triangle; computed from the stage blocks, since backends that take the blocks never
    need it), the vectors q and the row bounds ``lower <= A d <= upper``, and the NLP's
    cost ``J`` and equality residual ``c`` at the linearisation point."""

    q: FloatArray
    A_data: FloatArray
    lower: FloatArray
    upper: FloatArray
    J: float
    c: FloatArray
    gradient: FloatArray | None = None
    """The NLP cost's gradient at the point (equal to q unless the QP was convexified)."""
    correction: tuple[FloatArray, FloatArray, FloatArray] | None = None
    """Convexification data to map the QP's multipliers back (see :meth:`nlp_multipliers`)."""
    z: FloatArray | None = None
    xi0: FloatArray | None = None
    alpha: float = 0.5
    blocks: tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None = None
    """The QP by stages, flat: (P's stage blocks over [x_k; w_k] (N n n), terminal block over
    [x_N; w_{N-1}] (n n), A_k (N nx nx), B_k (N nx nu)), blocks column-major (for the
    condensing backend)."""
    gn_blocks: tuple[FloatArray, FloatArray] | None = None
    """Gauss-Newton stage and terminal blocks at the same point (exact transcriptions only;
    see :meth:`QpTranscription.gauss_newton`)."""
    P_values: Callable[[FloatArray, FloatArray], FloatArray] | None = field(
        default=None, repr=False
    )
    """Maps the stage and terminal blocks to P's CSC values (the transcription's)."""
    _P: FloatArray | None = field(default=None, repr=False)

    @property
    def P_data(self) -> FloatArray:
        """CSC values of P (upper triangle), computed from the blocks on first use."""
        if self._P is None:
            if self.blocks is None or self.P_values is None:
                raise ValueError("QpData: no blocks to build P from")
            self._P = self.P_values(self.blocks[0], self.blocks[1])
        return self._P

    shifted: bool = False
    """The convexification had to shift a ``G_ww`` in a free input (the exact Hessian's
    reduced Hessian is not positive definite on the inputs off their bounds: far from a
    strict local minimum); see :func:`convexify`."""
    exact_blocks: tuple[FloatArray, FloatArray] | None = None
    """The exact stage and terminal blocks as they were before the convexification, where
    it had to shift a ``G_ww`` (see :meth:`QpTranscription.unconvexified`)."""

    def gradient_or_q(self) -> FloatArray:
        """The NLP cost's gradient at the linearisation point."""
        return self.q if self.gradient is None else self.gradient

    def fill_stage_buffers(self, buf: dict[str, FloatArray], nx: int, n_eq: int) -> None:
        """Copy the QP by stages into a C stage-QP solver's buffers: ``H``, ``T`` (stage and
        terminal blocks), ``A``, ``B``, ``q``, ``c`` (the dynamics rows' right-hand side),
        ``x0`` (the initial-state row) and the input boxes ``lbu``, ``ubu``."""
        if self.blocks is None:
            raise ValueError("a C stage QP solver needs the QP's stage blocks")
        buf["H"][:], buf["T"][:], buf["A"][:], buf["B"][:] = self.blocks
        buf["q"][:] = self.q
        buf["c"][:] = self.lower[nx:n_eq]  # dynamics rows: lower == upper
        buf["x0"][:] = self.lower[:nx]
        buf["lbu"][:] = self.lower[n_eq:]
        buf["ubu"][:] = self.upper[n_eq:]


def _shift_until_definite(Gww: FloatArray, scale: FloatArray, which: FloatArray
                          ) -> tuple[FloatArray, float] | None:  # fmt: skip
    """(Cholesky factor of ``Gww + shift * diag(which / scale^2)``, shift) for the least
    shift of the form ``max(1e-8 max|diag(D Gww D)|, 1e-12) * 10^j`` (``D`` =
    diag(scale)) that makes it positive definite, or None if none below ``1e8`` times
    that size does (the inputs ``which`` = 0 cannot make it so)."""
    size = max(float(np.max(np.abs(np.diag(Gww)) * scale**2)), 1e-4)
    extra = np.diag(which / scale**2)
    shift = max(1e-8 * size, 1e-12)
    while shift <= 1e8 * size:
        factor, info = lapack.dpotrf(Gww + shift * extra, lower=0)
        if info == 0:
            return factor, shift
        shift *= 10.0
    return None


def _terminal_into_last_stage(
    H: FloatArray, T: FloatArray, A: FloatArray, B: FloatArray, c: FloatArray, nx: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The terminal block's cross term over ``[x_N; w_{N-1}]`` moved into stage N-1 through
    ``dx_N = A dx + B dw + c``: (the stage blocks, a copy; the linear terms it adds (N, n);
    the terminal P_N = sym(T_xx); T_xw)."""
    N, n, _ = H.shape
    H = H.copy()
    Txx, Txw, Tww = T[:nx, :nx], T[:nx, nx:], T[nx:, nx:]
    H[-1, :nx, nx:] += A[-1].T @ Txw
    H[-1, nx:, :nx] += (A[-1].T @ Txw).T
    H[-1, nx:, nx:] += B[-1].T @ Txw + Txw.T @ B[-1] + Tww
    lin = np.zeros((N, n))
    lin[-1, nx:] += Txw.T @ c[-1]
    return H, lin, 0.5 * (Txx + Txx.T), Txw


def _definite_input_block(G: FloatArray, nx: int, scale: FloatArray, held: NDArray[np.bool_]
                          ) -> tuple[FloatArray, bool]:  # fmt: skip
    """The Cholesky factor of ``G``'s input block ``G_ww``, shifted in place (see
    :func:`convexify`) when it is not positive definite: on the ``held`` inputs alone when
    that suffices, else on every input. Returns (the factor, whether a free input was
    shifted)."""
    factor, info = lapack.dpotrf(G[nx:, nx:], lower=0)
    if info == 0:
        return factor, False
    which = held.astype(float)
    free = ~held
    # a shift of the held inputs alone makes G_ww definite only if the free inputs' block
    # is: where it is not, the search below would try every shift in vain
    free_definite = not free.any() or lapack.dpotrf(G[nx:, nx:][np.ix_(free, free)])[1] == 0
    found = (_shift_until_definite(G[nx:, nx:], scale, which)
             if held.any() and free_definite else None)  # fmt: skip
    touched_free = found is None
    if found is None:
        which = np.ones(held.size)
        found = _shift_until_definite(G[nx:, nx:], scale, which)
        assert found is not None  # a large enough shift of every input always does
    factor, shift = found
    G[nx:, nx:] += shift * np.diag(which / scale**2)
    return factor, touched_free


Convexified = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, bool]
"""What :func:`convexify` returns (see there)."""


def convexify(
    H: FloatArray, T: FloatArray, A: FloatArray, B: FloatArray, c: FloatArray, nx: int,
    input_scale: FloatArray | None = None, fixed: NDArray[np.bool_] | None = None,
) -> Convexified:  # fmt: skip
    """Sparsity-preserving convexification of the stage Hessians (module docstring).

    ``H`` (N, n, n) stage blocks over ``[x_k; w_k]``, ``T`` (n, n) the terminal block over
    ``[x_N; w_{N-1}]``, dynamics ``dx_{k+1} = A_k dx_k + B_k dw_k + c_k``. The terminal
    cross term is first moved into stage N-1 (through ``dx_N = A dx + B dw + c``); then,
    backwards, ``G_k = H_k + M_k^T P_{k+1} M_k`` (``M_k = [A_k B_k]``),
    ``P_k = G_xx - G_xw G_ww^-1 G_wx`` and the new block is ``G_k - diag(P_k, 0)``, positive
    semidefinite by construction; the linear terms gain ``M_k^T P_{k+1} c_k``.

    If a ``G_ww`` is not positive definite it is shifted until it is, by
    ``shift * diag(1 / input_scale^2)`` (a multiple of the identity in inputs scaled by
    their ranges ``input_scale``, so that one input's negative curvature does not swamp the
    thrusts' 1e-3 per N^2). ``fixed`` (N, nu) marks the inputs held at a bound by the last
    QP: the shift goes on those alone when that makes ``G_ww`` definite, which leaves the
    QP's solution unchanged as long as they stay at their bounds (their step is zero
    there); only otherwise on every input, which changes the QP (and can freeze the
    applied input: docs/solvers.md, "sqp").

    Returns (blocks, terminal block, added linear terms (N, n), P_{k+1} per dynamics row
    (N, nx, nx), terminal cross block T_xw, P_0 (nx, nx), whether a shift had to touch a
    free input).
    """
    N, n, _ = H.shape
    nu = n - nx
    H, lin, P, Txw = _terminal_into_last_stage(H, T, A, B, c, nx)
    P_next = np.empty((N, nx, nx))
    out = np.empty_like(H)
    Ms = np.concatenate([A, B], axis=2)  # (N, nx, n)
    scale = np.ones(nu) if input_scale is None else np.asarray(input_scale, dtype=float)
    held = np.zeros((N, nu), dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
    indefinite = False
    for k in range(N - 1, -1, -1):
        M = Ms[k]
        G = H[k] + M.T @ P @ M
        G = 0.5 * (G + G.T)
        factor, touched_free = _definite_input_block(G, nx, scale, held[k])
        indefinite = indefinite or touched_free
        K, _ = lapack.dpotrs(factor, G[nx:, :nx])
        P_k = G[:nx, :nx] - G[:nx, nx:] @ K
        P_next[k] = P
        lin[k] += M.T @ P @ c[k]
        G[:nx, :nx] -= P_k
        out[k] = G
        P = 0.5 * (P_k + P_k.T)
    terminal = np.zeros_like(T)
    return out, terminal, lin, P_next, Txw.copy(), P, indefinite


def _stages_reversed(size: int, N: int, first: int | None = None) -> list[int]:
    """Indices that take a flat array of ``N`` stage blocks of ``size`` entries to the
    blocks in reverse stage order; ``first``: where the (replaced) last stage's block
    starts instead."""
    start = (N - 1) * size if first is None else first
    head = list(range(start, start + size))
    return head + [k * size + i for k in range(N - 2, -1, -1) for i in range(size)]


def convexify_function(N: int, nx: int, nu: int) -> ca.Function:
    """:func:`convexify` as one CasADi function (a backward ``mapaccum`` over the stages),
    for the case where every ``G_ww`` is positive definite; its last output is the smallest
    Cholesky pivot over the stages (<= 0: use :func:`convexify`, which shifts).

    Inputs and outputs use :meth:`QpTranscription.linearise`'s flat layouts:
    ``(H (n n N), HT (n n), A (nx nx N), B (nx nu N), c (nx N)) ->
    (blocks (n n N), lin (n N), P_next (nx nx N), T_xw (nx nu), min pivot, P_0 (nx nx))``.
    The stages
    are reordered by one index gather per array (no per-stage slices), so the graph's size
    does not grow with N beyond its index tables.
    """
    n = nx + nu
    P, Hk = ca.SX.sym("P", nx, nx), ca.SX.sym("H", n, n)
    Ak, Bk, ck = ca.SX.sym("A", nx, nx), ca.SX.sym("B", nx, nu), ca.SX.sym("c", nx)
    M = ca.horzcat(Ak, Bk)
    G = Hk + M.T @ P @ M
    G = 0.5 * (G + G.T)
    K, pivot = cholesky_solve(G[nx:, nx:], G[nx:, :nx])
    P_k = G[:nx, :nx] - G[:nx, nx:] @ K
    out = G - ca.diagcat(P_k, ca.SX(nu, nu))
    stage = ca.Function("cvx_stage", [P, Hk, Ak, Bk, ck],
                        [0.5 * (P_k + P_k.T), out, M.T @ P @ ck, P, pivot])  # fmt: skip
    sweep = stage.mapaccum("cvx_sweep", N)
    H, HT = ca.MX.sym("H", n * n * N), ca.MX.sym("HT", n * n)
    A, B, c = ca.MX.sym("A", nx * nx * N), ca.MX.sym("B", nx * nu * N), ca.MX.sym("c", nx * N)
    A_last = ca.reshape(A[(N - 1) * nx * nx :], nx, nx)
    B_last = ca.reshape(B[(N - 1) * nx * nu :], nx, nu)
    c_last = c[(N - 1) * nx :]
    T = ca.reshape(HT, n, n)
    Txx, Txw, Tww = T[:nx, :nx], T[:nx, nx:], T[nx:, nx:]
    cross = A_last.T @ Txw
    last = ca.reshape(H[(N - 1) * n * n :], n, n) + ca.blockcat(
        [[ca.MX(nx, nx), cross], [cross.T, B_last.T @ Txw + Txw.T @ B_last + Tww]])  # fmt: skip
    H_rev = ca.vertcat(H, ca.vec(last))[_stages_reversed(n * n, N, N * n * n)]
    swept: Any = sweep(
        0.5 * (Txx + Txx.T), ca.reshape(H_rev, n, n * N),
        ca.reshape(A[_stages_reversed(nx * nx, N)], nx, nx * N),
        ca.reshape(B[_stages_reversed(nx * nu, N)], nx, nu * N),
        ca.reshape(c[_stages_reversed(nx, N)], nx, N),
    )  # fmt: skip
    P_acc, blocks, lin, P_next, piv = swept
    # the reverse of a reversal is itself: the same gathers put the stages back in order
    lin_fwd = ca.vec(lin)[_stages_reversed(n, N)]
    last_lin = lin_fwd[n * (N - 1) :] + ca.vertcat(ca.MX(nx, 1), Txw.T @ c_last)
    lin_out = ca.vertcat(lin_fwd[: n * (N - 1)], last_lin)
    outputs: list[Any] = [
        ca.vec(blocks)[_stages_reversed(n * n, N)],
        lin_out,
        ca.vec(P_next)[_stages_reversed(nx * nx, N)],
        ca.vec(Txw),
        ca.mmin(piv),
        ca.vec(P_acc[:, (N - 1) * nx :]),  # the accumulator after stage 0
    ]
    return ca.Function(
        "sqp_convexify", [H, HT, A, B, c], outputs,
        ["H", "HT", "A", "B", "c"], ["blocks", "lin", "P_next", "T_xw", "min_pivot", "P_0"],
    )  # fmt: skip


def _csc_positions(rows: IntArray, cols: IntArray, shape: tuple[int, int]
                   ) -> tuple[sp.csc_matrix, IntArray]:  # fmt: skip
    """CSC pattern of the (row, col) entries and, per entry, its index in the data array.
    Repeated entries map to the same position (their values are summed)."""
    key = cols.astype(np.int64) * shape[0] + rows
    unique, inverse = np.unique(key, return_inverse=True)
    ur, uc = unique % shape[0], unique // shape[0]
    pattern = sp.csc_matrix((np.arange(1, unique.size + 1, dtype=float), (ur, uc)), shape=shape)
    pattern.sort_indices()
    # position of each unique entry in CSC order: the data holds 1..nnz placed by key
    order = np.empty(unique.size, dtype=np.int64)
    order[pattern.data.astype(np.int64) - 1] = np.arange(unique.size)
    pattern.data = np.zeros(unique.size)
    return pattern, order[inverse]


@dataclass(frozen=True)
class CscMaps:
    """How the CSC values of P (upper triangle) and A are scattered from the stage blocks,
    for C code that builds them: ``P.data[P_position[j]] += blocks[P_source[j]]`` over the
    entries of ``[vec H_0, ..., vec H_{N-1}, vec T]`` (duplicates summed, in order), and
    ``A.data = A_template`` with ``A.data[A_dynamics] = -[vec A_0, ..., vec B_{N-1}]``."""

    P_indptr: IntArray
    P_indices: IntArray
    P_source: IntArray
    P_position: IntArray
    A_indptr: IntArray
    A_indices: IntArray
    A_template: FloatArray
    A_dynamics: IntArray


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
    # unconvexified one looped at every N at -O3; the Gauss-Newton one looped at every N
    # at -Og: the levels that made the shortest steps (docs/solvers.md, "Compiled code").
    flat_max_n = FLAT_MAX_N if exact and convexified else 0
    return compile_stagewise_located(tag, funcs, N, "-Og", "-O3" if exact else "-Og",
                                     flat_max_n)  # fmt: skip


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


class QpTranscription:
    """Builds and evaluates the Gauss-Newton QP of ``problem`` (see module docstring)."""

    def __init__(self, problem: Problem, compiled: bool = True,
                 hessian: Hessian = "gauss-newton", convexified: bool = True) -> None:  # fmt: skip
        """``convexified`` False (exact Hessian only): the QP keeps the exact Hessian's
        stage blocks as they are, for a QP solver that needs only each stage's reduced
        input Hessian positive definite (a Riccati recursion), not a convex QP."""
        if hessian not in ("gauss-newton", "exact"):
            raise ValueError(f"hessian: expected gauss-newton or exact, got {hessian!r}")
        self.hessian = hessian
        self.convexified = convexified or hessian != "exact"
        self.problem = problem
        self.theta = np.ascontiguousarray(problem.theta, dtype=float)
        """The runtime parameters (``problem.theta``) every call of the functions takes."""
        N, nx, nu = problem.N, problem.nx, problem.nu
        self.N, self.nx, self.nu = N, nx, nu
        self.block = nx + nu
        self.n = N * self.block + nx
        self.n_eq = nx * (N + 1)
        self.m = self.n_eq + nu * N
        self._build_kernels(compiled)
        self._build_patterns()

    # -- symbolic part --------------------------------------------------------------
    def _build_kernels(self, compiled: bool) -> None:
        built = linearisation_functions(self.problem, self.hessian, compiled, self.convexified)
        funcs, self.evaluation = built.functions, built.note
        self.library: Path | None = built.library
        """The compiled library holding ``sqp_linearise``, ``sqp_merit`` and
        ``sqp_euler_step`` (the prediction model's step, for C code that shifts a warm
        start; None if interpreted), each with :attr:`theta` as its last input: one library
        for every problem of the same structure."""
        self.linearise_function, self.merit_function, self.step_function = funcs
        self._lin = BufferedFunction(funcs[0])
        self._merit = BufferedFunction(funcs[1])

    # -- sparsity -------------------------------------------------------------------
    def _build_patterns(self) -> None:
        N, nx, nu, blk = self.N, self.nx, self.nu, self.block
        # P: stage k block over indices [k blk, k blk + blk); terminal over [x_N, w_{N-1}].
        r_st, c_st = np.meshgrid(np.arange(blk), np.arange(blk), indexing="ij")
        rows = [(k * blk + r_st).ravel(order="F") for k in range(N)]
        cols = [(k * blk + c_st).ravel(order="F") for k in range(N)]
        term_idx = np.concatenate([N * blk + np.arange(nx), (N - 1) * blk + nx + np.arange(nu)])
        rT, cT = np.meshgrid(term_idx, term_idx, indexing="ij")
        rows.append(rT.ravel(order="F"))
        cols.append(cT.ravel(order="F"))
        r_all, c_all = np.concatenate(rows), np.concatenate(cols)
        upper = r_all <= c_all
        self._P_keep = upper
        self.P_pattern, self._P_pos = _csc_positions(r_all[upper], c_all[upper], (self.n, self.n))
        # A: rows [initial (nx); dynamics k (nx each); boxes (nu each)].
        rA, cA = [], []
        rA.append(np.arange(nx))
        cA.append(np.arange(nx))
        r_blk, c_blk = np.meshgrid(np.arange(nx), np.arange(nx), indexing="ij")
        rB, cB = np.meshgrid(np.arange(nx), np.arange(nu), indexing="ij")
        for k in range(N):
            row0 = nx * (k + 1)
            rA.append(row0 + r_blk.ravel(order="F"))  # -A_k on x_k
            cA.append(k * blk + c_blk.ravel(order="F"))
        for k in range(N):
            row0 = nx * (k + 1)
            rA.append(row0 + rB.ravel(order="F"))  # -B_k on w_k
            cA.append(k * blk + nx + cB.ravel(order="F"))
        for k in range(N):
            rA.append(nx * (k + 1) + np.arange(nx))  # +I on x_{k+1}
            cA.append((k + 1) * blk + np.arange(nx))
        for k in range(N):
            rA.append(self.n_eq + nu * k + np.arange(nu))  # box rows on w_k
            cA.append(k * blk + nx + np.arange(nu))
        self.A_pattern, self._A_pos = _csc_positions(
            np.concatenate(rA), np.concatenate(cA), (self.m, self.n)
        )
        self._n_A_entries = sum(len(r) for r in rA)
        if np.unique(self._A_pos).size != self._n_A_entries:
            raise AssertionError("A's pattern has repeated entries")
        n_dyn = N * nx * (nx + nu)  # the -A_k and -B_k entries, after the initial rows
        self._A_pos_dynamics = self._A_pos[nx : nx + n_dyn]
        self._A_template = np.zeros(self.A_pattern.nnz)
        self._A_template[np.delete(self._A_pos, np.arange(nx, nx + n_dyn))] = 1.0
        self._A_rows = self.A_pattern.indices.astype(np.int64)
        self._A_cols = np.repeat(np.arange(self.n), np.diff(self.A_pattern.indptr))
        self.w_index = np.concatenate([k * blk + nx + np.arange(nu) for k in range(N)])
        self.x_index = np.setdiff1d(np.arange(self.n), self.w_index)
        self._term_idx = np.concatenate([N * blk + np.arange(nx),
                                         (N - 1) * blk + nx + np.arange(nu)])  # fmt: skip
        self._lb_tiled = np.tile(self.problem.lb, N)
        self._x_next_index = np.array([(k + 1) * blk + np.arange(nx) for k in range(N)])
        self._ub_tiled = np.tile(self.problem.ub, N)

    def csc_maps(self) -> CscMaps:
        """The scatter maps of P's and A's values (:class:`CscMaps`)."""
        return CscMaps(self.P_pattern.indptr.astype(np.int64),
                       self.P_pattern.indices.astype(np.int64),
                       np.flatnonzero(self._P_keep).astype(np.int64), self._P_pos.astype(np.int64),
                       self.A_pattern.indptr.astype(np.int64),
                       self.A_pattern.indices.astype(np.int64), self._A_template.copy(),
                       self._A_pos_dynamics.astype(np.int64))  # fmt: skip

    # -- numeric part ---------------------------------------------------------------
    def pack(self, states: FloatArray, inputs: FloatArray) -> FloatArray:
        """``z`` from states (N+1, 7) and inputs (N, 4)."""
        return pack_stagewise(states, inputs)

    def unpack(self, z: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(states (N+1, 7), inputs (N, 4)) from ``z``."""
        return unpack_stagewise(z, self.N, self.nx)

    def _args(self, z: FloatArray) -> tuple[FloatArray, FloatArray]:
        XW = z[: self.N * self.block]  # column-major (11, N): stage blocks in order
        return XW, z[self.N * self.block :]

    def linearise(self, z: FloatArray, xi0: FloatArray, alpha: float,
                  y: FloatArray | None = None) -> QpData:  # fmt: skip
        """The QP of the step from ``z`` (see module docstring); ``y`` (m,) are the row
        multipliers of the last QP, used by the exact Hessian (zero if None)."""
        N, nx, nu, blk = self.N, self.nx, self.nu, self.block
        XW, xN = self._args(z)
        Y = np.zeros(nx * N) if y is None else y[nx : self.n_eq]
        H, g, A, B, d, HT, gT, J, *rest = self._lin(XW, xN, xi0, alpha, Y, self.theta)
        gn_blocks = (rest[0].copy(), rest[1].copy()) if self.hessian == "exact" else None
        cvx = rest[2:]
        q = np.empty(self.n)
        q[: N * blk] = g
        q[N * blk :] = 0.0
        q[self._term_idx] += gT  # distinct indices: x_N and w_{N-1}
        q_qp, correction, shifted, exact_blocks = q, None, False, None
        convexifying = self.hessian == "exact" and self.convexified
        if convexifying and cvx[4][0] > 0.0:  # compiled sweep, every G_ww PD
            H, HT = cvx[0].copy(), np.zeros(blk * blk)
            q_stage = cvx[1]
            P_next = cvx[2].reshape(N, nx, nx)  # symmetric: row/column order is moot
            T_xw = cvx[3].reshape(nu, nx).T.copy()
            q_qp = q.copy()
            q_qp[: N * blk] += q_stage
            correction = (P_next.copy(), T_xw, cvx[5].reshape(nx, nx).copy())
        elif convexifying:  # a G_ww needs a shift: the numpy sweep does that
            A_k = A.reshape(N, nx, nx).transpose(0, 2, 1)  # column-major blocks
            B_k = B.reshape(N, nu, nx).transpose(0, 2, 1)
            swept = convexify(
                H.reshape(N, blk, blk),
                HT.reshape(blk, blk),
                A_k,
                B_k,
                d.reshape(N, nx),
                nx,
                self.problem.ub - self.problem.lb,
                self.held_inputs(z, y),
            )
            if swept[-1]:  # kept for the exact QP of another solver (unconvexified)
                exact_blocks = (np.ravel(H).copy(), np.ravel(HT).copy())
            H, HT, q_stage, P_next, T_xw, P_0, shifted = swept
            q_qp = q.copy()
            q_qp[: N * blk] += q_stage.ravel()
            correction = (P_next, T_xw, P_0)
        A_data = self._A_template.copy()  # the unit entries; A's entries are distinct
        A_data[self._A_pos_dynamics] = -np.concatenate([A, B])
        c = np.concatenate([z[:nx] - xi0, -d])  # equality residuals (x_0 - xi0, x_{k+1} - f)
        w = z[self.w_index]
        lower = np.concatenate([-c, self._lb_tiled - w])
        upper = np.concatenate([-c, self._ub_tiled - w])
        blocks = (np.ravel(H).copy(), np.ravel(HT).copy(), A.copy(), B.copy())
        return QpData(q_qp, A_data, lower, upper, float(J[0]), c, q, correction, z.copy(),
                      np.asarray(xi0, float).copy(), alpha, blocks, gn_blocks,
                      self._P_values, shifted=shifted, exact_blocks=exact_blocks)  # fmt: skip

    def held_inputs(self, z: FloatArray, y: FloatArray | None) -> NDArray[np.bool_]:
        """(N, nu): the inputs of ``z`` on a bound (to 1e-9 of their range) whose box row
        has a multiplier of the sign that holds them there (OSQP's convention: positive
        on the upper bound) in ``y`` (m,); none without ``y``."""
        if y is None:
            return np.zeros((self.N, self.nu), dtype=bool)
        w = z[self.w_index]
        tol = 1e-9 * (self._ub_tiled - self._lb_tiled)
        box = y[self.n_eq :]
        held: NDArray[np.bool_] = ((self._ub_tiled - w <= tol) & (box > 0)) | (
            (w - self._lb_tiled <= tol) & (box < 0)
        )
        return held.reshape(self.N, self.nu)

    def _P_values(self, H: FloatArray, HT: FloatArray) -> FloatArray:
        """CSC values of P (upper triangle) from the stage and terminal blocks."""
        P_entries = np.concatenate([np.ravel(H), np.ravel(HT)])[self._P_keep]
        P_data: FloatArray = np.bincount(self._P_pos, weights=P_entries,
                                         minlength=self.P_pattern.nnz).astype(float)  # fmt: skip
        return P_data

    def gauss_newton(self, data: QpData) -> QpData:
        """The same linearisation with the Gauss-Newton Hessian (no convexification needed:
        it is positive semidefinite); only for an ``exact`` transcription."""
        if data.gn_blocks is None:
            raise ValueError("gauss_newton: this linearisation has no Gauss-Newton blocks")
        H, HT = data.gn_blocks
        assert data.blocks is not None
        blocks = (H, HT, data.blocks[2], data.blocks[3])
        return dataclasses.replace(data, q=data.gradient_or_q(), correction=None,
                                   blocks=blocks, _P=None, shifted=False)  # fmt: skip

    def unconvexified(self, data: QpData) -> QpData:
        """The same linearisation with the exact blocks as they were before the
        convexification shifted them (a QP for a solver that needs only the reduced Hessian
        of the inputs it leaves free positive definite: the Riccati active set); only where
        the convexification had to shift (``data.exact_blocks``)."""
        if data.exact_blocks is None or data.blocks is None:
            raise ValueError("unconvexified: this linearisation was not shifted")
        H, HT = data.exact_blocks
        blocks = (H, HT, data.blocks[2], data.blocks[3])
        return dataclasses.replace(data, q=data.gradient_or_q(), correction=None,
                                   blocks=blocks, _P=None, shifted=False,
                                   exact_blocks=None)  # fmt: skip

    def nlp_multipliers(self, data: QpData, d: FloatArray, y: FloatArray) -> FloatArray:
        """Multipliers of the original QP from those of the convexified one.

        The convexification adds ``sum_k 1/2 r_k^T P_{k+1} r_k - 1/2 dx_{k+1}^T P_{k+1} dx_{k+1}``
        (zero on the feasible set) and moves the terminal cross term; at the solution that
        shifts dynamics row k's multiplier by ``-P_{k+1} dx_{k+1}`` (and row N-1's by
        ``-T_xw dw_{N-1}``), and the initial rows' by ``-P_0 dx_0`` (zero at every SQP
        iterate here, whose ``x_0`` is ``xi0``).
        """
        if data.correction is None:
            return y
        P_next, T_xw, P_0 = data.correction
        nx, N = self.nx, self.N
        out = y.copy()
        out[:nx] -= P_0 @ d[:nx]
        dyn = out[nx : self.n_eq].reshape(N, nx)  # a view: updated in place
        dyn -= np.matmul(P_next, d[self._x_next_index][:, :, None])[:, :, 0]
        dyn[N - 1] -= T_xw @ d[self.w_index[-self.nu :]]
        return out

    def merit_parts(self, z: FloatArray, xi0: FloatArray, alpha: float) -> tuple[float, FloatArray]:
        """(cost J, equality residual c) at ``z``."""
        XW, xN = self._args(z)
        J, d = self._merit(XW, xN, xi0, alpha, self.theta)
        return float(J[0]), np.concatenate([z[: self.nx] - xi0, -d])

    def A_times(self, data: QpData, d: FloatArray) -> FloatArray:
        """``A d`` (m,) from the CSC values, without building a matrix."""
        out: FloatArray = np.bincount(self._A_rows, weights=data.A_data * d[self._A_cols],
                                      minlength=self.m).astype(float)  # fmt: skip
        return out

    def A_transpose_times(self, data: QpData, y: FloatArray) -> FloatArray:
        """``A^T y`` (n,) from the CSC values, without building a matrix."""
        out: FloatArray = np.bincount(self._A_cols, weights=data.A_data * y[self._A_rows],
                                      minlength=self.n).astype(float)  # fmt: skip
        return out

    def matrices(self, data: QpData) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """P (upper triangle) and A as scipy CSC with ``data``'s values."""
        P = self.P_pattern.copy()
        P.data = data.P_data.copy()
        A = self.A_pattern.copy()
        A.data = data.A_data.copy()
        return P, A
