"""The SQP's QP condensed onto the inputs and solved by DAQP (a dense active-set method).

The multiple-shooting QP of :mod:`solvers.sqp.transcription` has only the dynamics as
equality rows and boxes on the inputs, so its states can be eliminated exactly:
``dx = Gamma dw + gamma`` (``dx_0 = b_0``, ``dx_{k+1} = A_k dx_k + B_k dw_k + b_{k+1}``).
What is left is a dense QP in the N nu input steps with box constraints only, of the kind
active-set solvers handle in tens of microseconds (full condensing, as acados does before
qpOASES or DAQP). Condensing and the recovery of the states and of the multipliers in
OSQP's convention (``P d + q + A^T y = 0``: backwards, ``y_N = -g_xN``,
``y_k = -g_xk + A_k^T y_{k+1}``, and the box rows ``y_box,k = -g_wk + B_k^T y_{k+1}`` with
``g = P d + q``) are two CasADi functions compiled with the rest. The QP solved is the same
QP (same solution, to DAQP's tolerance); the tests compare it with OSQP's.
"""

from __future__ import annotations

import functools
import os
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from formulations.numeric import BufferedFunction
from solvers.base import FloatArray
from solvers.compiled import compile_functions
from solvers.sqp.backends.base import QpResult
from solvers.sqp.transcription import QpData, QpTranscription


def compiled_condensing(N: int, nx: int, nu: int) -> tuple[ca.Function, ca.Function, str]:
    """:func:`condensing_functions` compiled and the note, made once per process (and per
    ``MOMPC_NO_COMPILE`` setting): they depend on the sizes only, and building and
    generating their graphs was a large part of every run's set-up."""
    return _condensing(N, nx, nu, os.environ.get("MOMPC_NO_COMPILE", ""))


@functools.cache
def _condensing(N: int, nx: int, nu: int, no_compile: str) -> tuple[ca.Function, ca.Function, str]:
    """The cache behind :func:`compiled_condensing` (``no_compile``: part of the key)."""
    funcs, note = compile_functions(f"qp_condensed_N{N}", list(condensing_functions(N, nx, nu)))
    return funcs[0], funcs[1], note


def condensing_functions(N: int, nx: int, nu: int) -> tuple[ca.Function, ca.Function]:
    """``condense(H, HT, A, B, q, b) -> (Hc, hc)`` and ``recover(dw, H, HT, A, B, q, b) ->
    (d, y)`` on the flat layouts of :class:`~solvers.sqp.transcription.QpData.blocks`.

    Condensing by the backward recursion of the cost-to-go (the states' blocks symmetrised,
    ``H_k = [Q_k S_k; S_k^T R_k]``, the terminal block's input terms folded into stage N-1
    through ``dx_N = A dx_{N-1} + B dw_{N-1} + b_N``): ``P_N = T_xx``, ``P_k = Q_k + A_k^T
    P_{k+1} A_k``; ``Hc_jj = R_j + B_j^T P_{j+1} B_j``; for ``i < j`` ``Hc_ij = B_i^T
    A_{i+1}^T .. A_{j-1}^T L_j`` with ``L_j = S_j + A_j^T P_{j+1} B_j``; ``hc_j = S_j^T
    xbar_j + q_wj + B_j^T lam_{j+1}`` on the rollout ``xbar`` of ``dw = 0`` with the costates
    ``lam_N = T_xx xbar_N + q_N``, ``lam_k = Q_k xbar_k + q_xk + A_k^T lam_{k+1}``: O(N^2)
    blocks, the Hessian and gradient at ``dw = 0`` of the cost with the states rolled out
    (docs/solvers.md gives the graph sizes)."""
    n = nx + nu
    H = ca.SX.sym("H", n * n * N)
    HT = ca.SX.sym("HT", n * n)
    A = ca.SX.sym("A", nx * nx * N)
    B = ca.SX.sym("B", nx * nu * N)
    q = ca.SX.sym("q", N * n + nx)
    b = ca.SX.sym("b", nx * (N + 1))
    Hs = [ca.reshape(H[k * n * n : (k + 1) * n * n], n, n) for k in range(N)]
    As = [ca.reshape(A[k * nx * nx : (k + 1) * nx * nx], nx, nx) for k in range(N)]
    Bs = [ca.reshape(B[k * nx * nu : (k + 1) * nx * nu], nx, nu) for k in range(N)]
    T = ca.reshape(HT, n, n)
    bs = [b[k * nx : (k + 1) * nx] for k in range(N + 1)]
    nw = N * nu
    Hc, hc = _condensed(Hs, T, As, Bs, q, bs, nx)
    ins = [H, HT, A, B, q, b]
    names = ["H", "HT", "A", "B", "q", "b"]
    condense = ca.Function("qp_condense", ins, [ca.densify(Hc), ca.densify(hc)], names,
                           ["Hc", "hc"])  # fmt: skip
    dw = ca.SX.sym("dw", nw)
    # dx_k as an affine expression of dw (exact, sparse in the later inputs)
    xs = [bs[0]]
    for k in range(N):
        xs.append(As[k] @ xs[k] + Bs[k] @ dw[k * nu : (k + 1) * nu] + bs[k + 1])
    zT = ca.vertcat(xs[N], dw[(N - 1) * nu :])
    # recovery: the full step and OSQP-convention multipliers
    d = ca.vertcat(*[ca.vertcat(xs[k], dw[k * nu : (k + 1) * nu]) for k in range(N)], xs[N])
    grad = [Hs[k] @ ca.vertcat(xs[k], dw[k * nu : (k + 1) * nu]) + q[k * n : (k + 1) * n]
            for k in range(N)]  # fmt: skip
    gT = T @ zT
    g_xN = gT[:nx] + q[N * n :]
    grad[N - 1] = grad[N - 1] + ca.vertcat(ca.SX.zeros(nx), gT[nx:])
    y = [ca.SX.zeros(nx)] * (N + 1)
    y[N] = -g_xN
    box = [ca.SX.zeros(nu)] * N
    for k in range(N - 1, -1, -1):
        y[k] = -grad[k][:nx] + As[k].T @ y[k + 1]
        box[k] = -grad[k][nx:] + Bs[k].T @ y[k + 1]
    recover = ca.Function("qp_recover", [dw, *ins],
                          [ca.densify(d), ca.densify(ca.vertcat(*y, *box))],
                          ["dw", *names], ["d", "y"])  # fmt: skip
    return condense, recover


def _condensed(Hs: list[ca.SX], T: ca.SX, As: list[ca.SX], Bs: list[ca.SX], q: ca.SX,
               bs: list[ca.SX], nx: int) -> tuple[ca.SX, ca.SX]:  # fmt: skip
    """(Hc, hc) of :func:`condensing_functions` from the stage blocks (its docstring)."""
    N, n = len(Hs), Hs[0].shape[0]
    sym = [0.5 * (h + h.T) for h in Hs]
    Q, S, R = [h[:nx, :nx] for h in sym], [h[:nx, nx:] for h in sym], [h[nx:, nx:] for h in sym]
    q_x = [q[k * n : k * n + nx] for k in range(N)]
    q_w = [q[k * n + nx : (k + 1) * n] for k in range(N)]
    Ts = 0.5 * (T + T.T)
    T_xx, T_xw, T_ww = Ts[:nx, :nx], Ts[:nx, nx:], Ts[nx:, nx:]
    A_l, B_l = As[N - 1], Bs[N - 1]  # the terminal block's dw_{N-1} terms, into stage N-1
    S[N - 1] = S[N - 1] + A_l.T @ T_xw
    R[N - 1] = R[N - 1] + T_ww + B_l.T @ T_xw + T_xw.T @ B_l
    q_w[N - 1] = q_w[N - 1] + T_xw.T @ bs[N]
    xbar = [bs[0]]
    for k in range(N):
        xbar.append(As[k] @ xbar[k] + bs[k + 1])
    P, lam = [T_xx] * (N + 1), [T_xx @ xbar[N] + q[N * n :]] * (N + 1)
    for k in range(N - 1, 0, -1):
        P[k] = Q[k] + As[k].T @ P[k + 1] @ As[k]
        lam[k] = Q[k] @ xbar[k] + q_x[k] + As[k].T @ lam[k + 1]
    blocks: list[list[ca.SX]] = [[ca.SX()] * N for _ in range(N)]
    hc = []
    for j in range(N):
        blocks[j][j] = R[j] + Bs[j].T @ P[j + 1] @ Bs[j]
        W = S[j] + As[j].T @ P[j + 1] @ Bs[j]
        for i in range(j - 1, -1, -1):
            blocks[i][j] = Bs[i].T @ W
            blocks[j][i] = blocks[i][j].T
            W = As[i].T @ W
        hc.append(S[j].T @ xbar[j] + q_w[j] + Bs[j].T @ lam[j + 1])
    return ca.blockcat(blocks), ca.vertcat(*hc)


@dataclass
class CondensedBackend(ABC):
    """Full condensing (see module docstring) and a dense box-constrained QP solver."""

    name: str = "condensed"
    _condense: Any = field(default=None, repr=False)
    _recover: Any = field(default=None, repr=False)
    evaluation: str = ""

    @abstractmethod
    def solve_dense(self, Hc: FloatArray, hc: FloatArray, lb: FloatArray, ub: FloatArray
                    ) -> tuple[FloatArray | None, str, int]:  # fmt: skip
        """``min 1/2 dw^T Hc dw + hc^T dw, lb <= dw <= ub``: (dw or None on failure, the
        solver's status text, its iterations)."""

    def setup(self, qp: QpTranscription, first: QpData) -> None:
        self._qp = qp
        condense, recover, self.evaluation = compiled_condensing(qp.N, qp.nx, qp.nu)
        self._condense, self._recover = BufferedFunction(condense), BufferedFunction(recover)

    def solve(self, data: QpData) -> QpResult:
        qp = self._qp
        if data.blocks is None:
            raise ValueError("the condensed backend needs the QP's stage blocks")
        H, HT, A, B = data.blocks
        b = data.lower[: qp.n_eq]
        tic = time.perf_counter()
        Hc, hc = self._condense(H, HT, A, B, data.q, b)
        nw = qp.N * qp.nu
        Hc = Hc.reshape(nw, nw)  # symmetric: the flat order does not matter
        mid = time.perf_counter()
        x, status, iterations = self.solve_dense(Hc, hc.copy(), data.lower[qp.n_eq :].copy(),
                                                 data.upper[qp.n_eq :].copy())  # fmt: skip
        if x is None or not np.all(np.isfinite(x)):
            toc = time.perf_counter()
            return QpResult(np.zeros(qp.n), np.zeros(qp.m), False, status, iterations,
                            mid - tic, toc - mid)  # fmt: skip
        d, y = self._recover(np.asarray(x, float), H, HT, A, B, data.q, b)
        toc = time.perf_counter()
        return QpResult(d.copy(), y.copy(), True, "solved", iterations, mid - tic, toc - mid)


@dataclass
class CondensedDaqpBackend(CondensedBackend):
    """Full condensing + DAQP (see module docstring); stateless between solves."""

    name: str = "daqp-condensed"
    primal_tol: float = 1e-9

    def settings(self) -> dict[str, Any]:
        return {"backend": "daqp (dense, active set) on the condensed QP",
                "primal_tol": self.primal_tol, "condensing": self.evaluation}  # fmt: skip

    def setup(self, qp: QpTranscription, first: QpData) -> None:
        import daqp  # noqa: F401 (fail at set-up, not in the first solve)

        super().setup(qp, first)
        self._A = np.zeros((0, qp.N * qp.nu))

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def solve_dense(self, Hc: FloatArray, hc: FloatArray, lb: FloatArray, ub: FloatArray
                    ) -> tuple[FloatArray | None, str, int]:  # fmt: skip
        import daqp

        x, _, flag, info = daqp.solve(Hc, hc, self._A, ub, lb, primal_tol=self.primal_tol)
        iterations = int(info.get("iterations", 0))
        if flag != 1:
            return None, f"daqp exit flag {flag}", iterations
        return np.asarray(x, float), "solved", iterations


def for_sqp(rti: bool) -> CondensedDaqpBackend:
    """DAQP on the condensed QP for an SQP (the same for the real-time iteration)."""
    return CondensedDaqpBackend()
