"""The SQP's QP by HPIPM (Frison and Diehl, "HPIPM: a high-performance quadratic programming
framework for model predictive control", IFAC 2020), the Riccati-based interior-point
solver inside acados, through CasADi's ``conic("hpipm")``.

HPIPM takes an OCP-structured QP: stage variables ``[dx_k; du_k]``, gap rows linking stage k
to stage k+1 only, a cost block per stage. The multiple-shooting QP of
:mod:`solvers.qp_transcription` is that, except that its terminal cost couples ``dx_N`` with
the last input ``dw_{N-1}`` (the path-convergence terminal cost depends on the last path
speed). The last stage's state is therefore augmented with a copy of that input,
``[dx_N; c]`` with the gap row ``c = dw_{N-1}``, and the terminal block acts on
``[dx_N; c]``: the same QP, stage-wise (the do-mpc peer carries the last ``v_s`` as a state
for the same reason). The initial-state row and the input boxes become simple bounds
(HPIPM bounds every variable; the free ones get +-1e8).

Rows and multipliers keep the transcription's signs (CasADi's interface scales the gap rows
by their identity block), so the QP's multipliers map back to the suite's convention
(``P d + q + A^T y = 0``) without sign changes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from solvers.qp_result import QpResult
from solvers.qp_transcription import QpData, QpTranscription

IntArray = NDArray[np.int64]


def _pattern(rows: IntArray, cols: IntArray, shape: tuple[int, int]
             ) -> tuple[ca.Sparsity, IntArray]:  # fmt: skip
    """CasADi sparsity of the (distinct) entries and each entry's index among its nonzeros."""
    order = np.lexsort((rows, cols))  # CSC: by column, then row
    position = np.empty(rows.size, dtype=np.int64)
    position[order] = np.arange(rows.size)
    csc = sp.csc_matrix((np.ones(rows.size), (rows, cols)), shape=shape)
    if csc.nnz != rows.size:
        raise AssertionError("repeated entries in an HPIPM pattern")
    sparsity = ca.Sparsity(shape[0], shape[1], csc.indptr.tolist(), csc.indices.tolist())
    return sparsity, position


def _block(r0: int, c0: int, nr: int, nc: int) -> tuple[IntArray, IntArray]:
    """Row and column indices of a dense block, column-major (as the blocks are stored)."""
    c, r = np.meshgrid(np.arange(nc), np.arange(nr), indexing="ij")
    return (r0 + r.ravel()).astype(np.int64), (c0 + c.ravel()).astype(np.int64)


@dataclass
class HpipmBackend:
    """HPIPM on the stage-structured QP (module docstring).

    Parameters
    ----------
    mode : str
        HPIPM's preset (``speed_abs``, ``speed``, ``balance``, ``robust``).
    tol : float
        HPIPM's stationarity, equality, inequality and complementarity tolerances.
    iter_max : int
    """

    mode: str = "robust"
    tol: float = 1e-6
    iter_max: int = 200
    name: str = "hpipm"
    _solver: Any = field(default=None, repr=False)

    def settings(self) -> dict[str, Any]:
        return {"backend": "hpipm (CasADi conic)", "mode": self.mode, "tol": self.tol,
                "iter_max": self.iter_max,
                "structure": "stage-wise, last state augmented with the last input"}  # fmt: skip

    def setup(self, qp: QpTranscription, first: QpData) -> None:
        N, nx, nu, blk = qp.N, qp.nx, qp.nu, qp.block
        self._qp = qp
        self._nh = nh = qp.n + nu  # [x_0, w_0, ..., w_{N-1}, x_N, c]
        # H: stage blocks over [x_k; w_k], terminal block over [x_N; c]
        H_rc = [_block(k * blk, k * blk, blk, blk) for k in range(N)]
        H_rc.append(_block(N * blk, N * blk, blk, blk))
        H_rows = np.concatenate([r for r, _ in H_rc])
        H_cols = np.concatenate([c for _, c in H_rc])
        self._H_sp, self._H_pos = _pattern(H_rows, H_cols, (nh, nh))
        # A: gap rows of stage k (the transcription's dynamics rows k: +I x_{k+1}, -A_k, -B_k),
        # then the copy rows c - w_{N-1} = 0 closing the last gap.
        A_r, A_c = [], []
        for k in range(N):  # -A_k blocks, column-major per block
            r, c = _block(k * nx, k * blk, nx, nx)
            A_r.append(r)
            A_c.append(c)
        for k in range(N):  # -B_k blocks
            r, c = _block(k * nx, k * blk + nx, nx, nu)
            A_r.append(r)
            A_c.append(c)
        eye_rows = np.arange(N * nx)
        eye_cols = np.concatenate([(k + 1) * blk + np.arange(nx) for k in range(N)])
        copy_rows = N * nx + np.arange(nu)
        A_r += [eye_rows, copy_rows, copy_rows]
        A_c += [eye_cols, qp.n + np.arange(nu), (N - 1) * blk + nx + np.arange(nu)]
        self._ma = N * nx + nu
        self._A_sp, self._A_pos = _pattern(np.concatenate(A_r), np.concatenate(A_c),
                                           (self._ma, nh))  # fmt: skip
        n_dyn = N * nx * (nx + nu)
        self._A_const = np.concatenate([np.ones(N * nx + nu), -np.ones(nu)])
        self._A_vals = np.empty(n_dyn + self._A_const.size)
        self._A_vals[n_dyn:] = self._A_const
        self._A_nz = np.empty(self._A_vals.size)
        self._H_nz = np.empty(self._H_pos.size)
        self._lbx = np.full(nh, -np.inf)
        self._ubx = np.full(nh, np.inf)
        self._w_index = qp.w_index
        self._g = np.zeros(nh)
        self._b = np.zeros(self._ma)
        options: dict[str, Any] = {"N": N, "nx": [nx] * N + [nx + nu], "nu": [nu] * N + [0],
                   "ng": [0] * (N + 1), "print_problem": False, "print_time": False,
                   "error_on_fail": False,
                   "hpipm": {"mode": self.mode, "iter_max": self.iter_max,
                             "res_g_max": self.tol, "res_b_max": self.tol,
                             "res_d_max": self.tol, "res_m_max": self.tol}}  # fmt: skip
        self._solver = ca.conic("sqp_hpipm", "hpipm", {"h": self._H_sp, "a": self._A_sp},
                                options)  # fmt: skip

    def reset(self) -> None:
        """Stateless between QPs: nothing to forget."""

    def solve(self, data: QpData) -> QpResult:
        qp = self._qp
        assert data.blocks is not None
        tic = time.perf_counter()
        H, HT, A, B = data.blocks
        self._H_nz[self._H_pos] = np.concatenate([H, HT])
        n_dyn = A.size + B.size
        self._A_vals[:n_dyn] = -np.concatenate([A, B])
        self._A_nz[self._A_pos] = self._A_vals
        nx, n_eq = qp.nx, qp.n_eq
        self._g[: qp.n] = data.q
        self._b[: n_eq - nx] = data.lower[nx:n_eq]  # dynamics rows: lower == upper
        self._lbx[:nx] = self._ubx[:nx] = data.lower[:nx]  # the initial-state row
        self._lbx[self._w_index] = data.lower[n_eq:]
        self._ubx[self._w_index] = data.upper[n_eq:]
        # DM from lists: about half the time of DM from numpy arrays here
        args = {"h": ca.DM(self._H_sp, self._H_nz.tolist()),
                "a": ca.DM(self._A_sp, self._A_nz.tolist()),
                "g": self._g, "lba": self._b, "uba": self._b, "lbx": self._lbx,
                "ubx": self._ubx}  # fmt: skip
        mid = time.perf_counter()
        sol = self._solver(**args)
        toc = time.perf_counter()
        stats = self._solver.stats()
        x = np.asarray(sol["x"]).ravel()
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(x)))
        y = np.zeros(qp.m)
        if ok:
            lam_x = np.asarray(sol["lam_x"]).ravel()
            y[:nx] = lam_x[:nx]
            y[nx:n_eq] = np.asarray(sol["lam_a"]).ravel()[: n_eq - nx]
            y[n_eq:] = lam_x[self._w_index]
        d = x[: qp.n] if ok else np.zeros(qp.n)
        status = "solved" if ok else f"hpipm return status {stats.get('return_status', '?')}"
        return QpResult(d, y, ok, status, int(stats.get("iter_count", 0)), mid - tic, toc - mid)
