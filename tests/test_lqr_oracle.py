"""Oracle: the SQP's linearised, unconstrained QP on a straight path is discrete LQR.

On the straight line p(s) = (s, 0) at 1 m/s with the feed-forward input, every residual of
both objectives vanishes and the Euler dynamics linearise to the same (A, B) at every stage,
so the Gauss-Newton QP of :mod:`solvers.sqp.transcription` is a finite-horizon LQ problem
with stage cost dz^T J^T J dz. With the terminal cost replaced by the DARE solution of
python-control (terminal weights P1 = P2 = 0 in the scenario, 2 S added to the x_N block),
its first input must equal the LQR law u = -K x0 of ``control.dlqr`` with the same
weights and cross term.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import control
import numpy as np
import pytest

from formulations.paths import StraightLine
from formulations.problem import build_problem
from formulations.scenario import CostWeights, Scenario
from solvers.sqp.transcription import QpTranscription

LQR_FIRST_INPUT_REL = 1e-8
"""|u_QP - u_LQR| / |u_LQR|: both are exact linear algebra on the same matrices."""


@pytest.mark.parametrize("alpha", [0.3, 0.5, 0.9])
def test_linearised_qp_first_input_is_the_lqr_law(alpha: float) -> None:
    weights = dataclasses.replace(CostWeights(), P1=(0.0,) * 7, P2=(0.0,) * 7)
    scenario = Scenario(name="line-ff", path=StraightLine(), input_penalty="deviation",
                        cost_weights=weights)  # fmt: skip
    problem = build_problem(scenario)
    veh, N, dt = scenario.vehicle, problem.N, problem.dt
    s0 = 2.0
    s = s0 + dt * np.arange(N + 1)
    states = np.zeros((N + 1, 7))
    states[:, 0], states[:, 3], states[:, 6] = s, 1.0, s
    w_nom = np.array([veh.X_u + veh.D_u, 0.0, 0.0, 1.0])  # holds 1 m/s on the line
    inputs = np.tile(w_nom, (N, 1))
    assert np.allclose(problem.rollout(states[0], inputs), states, atol=1e-12)

    xi, w = ca.SX.sym("xi", 7), ca.SX.sym("w", 4)
    R = problem.stage_residual(xi, w, s0, 1.0, alpha)
    lin = ca.Function("lin", [xi, w], [R, ca.jacobian(R, ca.vertcat(xi, w)),
                                       ca.jacobian(problem.step(xi, w), xi),
                                       ca.jacobian(problem.step(xi, w), w)])  # fmt: skip
    R0, J, A, B = (np.asarray(v) for v in lin(states[0], w_nom))
    assert np.max(np.abs(R0)) < 1e-12  # on the manifold, at the reference speed
    Q, Rw, Ncross = J[:, :7].T @ J[:, :7], J[:, 7:].T @ J[:, 7:], J[:, :7].T @ J[:, 7:]
    K, S, _ = control.dlqr(A, B, Q, Rw, Ncross)

    qp = QpTranscription(problem, compiled=False, hessian="gauss-newton")
    # s itself is not perturbed: the speed reference restarts from the measured s, so a
    # deviation of s would move the reference (an affine term outside the LQ form)
    dxi0 = np.array([0.05, -0.08, 0.03, -0.02, 0.01, 0.02, 0.0])
    data = qp.linearise(qp.pack(states, inputs), states[0] + dxi0, alpha)
    assert np.max(np.abs(data.q)) < 1e-9  # residuals vanish along the nominal trajectory
    P, Aqp = qp.matrices(data)
    P_dense = P.toarray()
    P_full = P_dense + P_dense.T - np.diag(np.diag(P_dense))
    xN = slice(N * qp.block, N * qp.block + 7)
    P_full[xN, xN] += 2.0 * np.asarray(S)
    A_eq = Aqp.toarray()[: qp.n_eq]
    kkt = np.block([[P_full, A_eq.T], [A_eq, np.zeros((qp.n_eq, qp.n_eq))]])
    rhs = np.concatenate([-data.q, data.lower[: qp.n_eq]])
    d = np.linalg.solve(kkt, rhs)[: qp.n]
    u_qp = d[7:11]
    u_lqr = -np.asarray(K) @ dxi0
    assert np.linalg.norm(u_qp - u_lqr) <= LQR_FIRST_INPUT_REL * np.linalg.norm(u_lqr)
