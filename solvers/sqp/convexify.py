"""The sparsity-preserving convexification of the exact Hessian's stage blocks
(Verschueren, Zanelli, Diehl, "A sparsity preserving convexification procedure for
indefinite quadratic programs arising in direct optimal control", SIAM J. Optim. 27, 2017):
a backward Riccati sweep that makes every stage block positive semidefinite without
changing the QP's solution where the reduced Hessian is positive definite.

:func:`convexify_function` is the sweep as one CasADi function, compiled into the
linearisation, for the common case where every ``G_ww`` is positive definite;
:func:`convexify` the numpy sweep that shifts a ``G_ww`` where it is not.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg.lapack as lapack
from numpy.typing import NDArray

from solvers.base import FloatArray
from solvers.symbolic_linalg import cholesky_solve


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
