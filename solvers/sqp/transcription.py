"""The Gauss-Newton QP subproblem of the multiple-shooting SQP, with a fixed sparsity.

Variables, stage-interleaved like the IPOPT transcription:
``z = [x_0, w_0, x_1, w_1, ..., x_{N-1}, w_{N-1}, x_N]`` (n = 11 N + 7). At a linearisation
point ``z`` the QP in the step ``d`` is (OSQP's form)::

    min 1/2 d^T P d + q^T d   s.t.   l <= A d <= u

with ``P = 2 sum J_k^T J_k`` (Gauss-Newton: every cost is ``|R|^2`` with the weighted
residuals of :mod:`formulations.problem`), ``q = 2 sum J_k^T R_k`` (the exact gradient),
or, with ``hessian="exact"``, the stage blocks of the exact Lagrangian Hessian
``d^2(|R_k|^2 - y_k^T h_d(x_k, w_k))`` (``y_k`` the multipliers of the dynamics rows),
made convex without changing the QP's solution by :mod:`solvers.sqp.convexify` (a
backward Riccati sweep): on this problem the stage blocks are indefinite at the optimum
(the dynamics' curvature weighted by multipliers that carry the 1e5 position weights)
while the reduced Hessian is positive definite, and a blockwise projection would change the
QP and slow the SQP (docs/solvers.md, "The SQP's settings"). A Riccati-based QP solver
needs no convex QP, only each stage's reduced input Hessian positive definite, the condition the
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

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from formulations.numeric import BufferedFunction
from formulations.problem import Problem
from solvers.base import FloatArray
from solvers.multiple_shooting import pack_stagewise, unpack_stagewise
from solvers.sqp.convexify import convexify
from solvers.sqp.linearisation import Hessian, linearisation_functions

IntArray = NDArray[np.int64]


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
