"""The SQP's Gauss-Newton QP stated in cvxpy from the problem definition (a slow reference).

Written from :mod:`formulations.problem` directly, not from the hand-built matrices of
:mod:`solvers.sqp.transcription`: per-stage residuals and Euler steps are linearised by
CasADi at the linearisation point and the QP is stated stage by stage::

    min  sum_k |R_k + J_k [dx_k; dw_k]|^2 + |R_N + J_N [dx_N; dw_{N-1}]|^2
    s.t. dx_0 = xi0 - x_0,  dx_{k+1} = A_k dx_k + B_k dw_k + h_d(x_k, w_k) - x_{k+1},
         lb <= w_k + dw_k <= ub

The tests use it to check the transcription; ``--qp-solver cvxpy`` runs the SQP on it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from formulations.problem import Problem
from solvers.sqp.backends.base import QpResult
from solvers.sqp.transcription import QpData, QpTranscription


@dataclass
class CvxpyBackend:
    """cvxpy (Clarabel underneath, tolerances 1e-10) on the stage-wise QP statement."""

    name: str = "cvxpy"
    _problem: Problem | None = field(default=None, repr=False)
    _qp: QpTranscription | None = field(default=None, repr=False)

    def settings(self) -> dict[str, Any]:
        return {"backend": "cvxpy", "solver": "CLARABEL", "tol": 1e-10}

    def setup(self, qp: QpTranscription, first: QpData) -> None:
        if qp.hessian != "gauss-newton":
            raise ValueError("the cvxpy backend states the Gauss-Newton QP only")
        self._problem, self._qp = qp.problem, qp
        p = qp.problem
        x, w = ca.SX.sym("x", p.nx), ca.SX.sym("w", p.nu)
        sr, vsr, a = ca.SX.sym("sr"), ca.SX.sym("vsr"), ca.SX.sym("alpha")
        xw = ca.vertcat(x, w)
        R = p.stage_residual(x, w, sr, vsr, a)
        RT = p.terminal_residual(x, w, sr, vsr, a)
        f = p.step(x, w)
        self._stage = ca.Function("cvx_stage", [x, w, sr, vsr, a], [R, ca.jacobian(R, xw)])
        self._terminal = ca.Function("cvx_terminal", [x, w, sr, vsr, a], [RT, ca.jacobian(RT, xw)])
        self._dyn = ca.Function("cvx_dyn", [x, w], [f, ca.jacobian(f, x), ca.jacobian(f, w)])

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def solve(self, data: QpData) -> QpResult:
        import cvxpy

        cp: Any = cvxpy  # cvxpy's stubs are partial

        p, qp = self._problem, self._qp
        assert p is not None and qp is not None and data.z is not None and data.xi0 is not None
        tic = time.perf_counter()
        X, U = qp.unpack(data.z)
        N, nx = p.N, p.nx
        s_r, v_sr = (np.asarray(v).ravel() for v in p.speed_reference(float(data.xi0[6])))
        dx, dw = cp.Variable((N + 1, nx)), cp.Variable((N, p.nu))
        cost = 0
        cons = [dx[0] == data.xi0 - X[0]]
        for k in range(N):
            R, J = (np.asarray(v) for v in self._stage(X[k], U[k], s_r[k], v_sr[k], data.alpha))
            cost += cp.sum_squares(R.ravel() + J[:, :nx] @ dx[k] + J[:, nx:] @ dw[k])
            f, A, B = (np.asarray(v) for v in self._dyn(X[k], U[k]))
            cons.append(dx[k + 1] == A @ dx[k] + B @ dw[k] + f.ravel() - X[k + 1])
            cons.append(U[k] + dw[k] >= p.lb)
            cons.append(U[k] + dw[k] <= p.ub)
        RT, JT = (
            np.asarray(v) for v in self._terminal(X[N], U[N - 1], s_r[N], v_sr[N], data.alpha)
        )
        cost += cp.sum_squares(RT.ravel() + JT[:, :nx] @ dx[N] + JT[:, nx:] @ dw[N - 1])
        problem = cp.Problem(cp.Minimize(cost), cons)
        mid = time.perf_counter()
        try:
            problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10,
                          tol_feas=1e-10)  # fmt: skip
        except cp.error.SolverError as exc:
            return QpResult(np.zeros(qp.n), np.zeros(qp.m), False, f"error: {exc}", 0,
                            mid - tic, time.perf_counter() - mid)  # fmt: skip
        toc = time.perf_counter()
        ok = problem.status == cp.OPTIMAL
        if not ok:
            return QpResult(np.zeros(qp.n), np.zeros(qp.m), False, str(problem.status), 0,
                            mid - tic, toc - mid)  # fmt: skip
        d = qp.pack(np.asarray(dx.value), np.asarray(dw.value))
        y = np.zeros(qp.m)
        # cvxpy's equality duals enter its Lagrangian with the sign of OSQP's y.
        y[:nx] = np.asarray(cons[0].dual_value).ravel()
        for k in range(N):
            y[nx * (k + 1) : nx * (k + 2)] = np.asarray(cons[1 + 3 * k].dual_value).ravel()
            lower = np.asarray(cons[2 + 3 * k].dual_value).ravel()
            upper = np.asarray(cons[3 + 3 * k].dual_value).ravel()
            y[qp.n_eq + p.nu * k : qp.n_eq + p.nu * (k + 1)] = upper - lower
        return QpResult(d, y, True, "solved", 0, mid - tic, toc - mid)


def for_sqp(rti: bool) -> CvxpyBackend:
    """The cvxpy reference for an SQP (the same for the real-time iteration)."""
    return CvxpyBackend()
