"""Barrier PMP: exact discrete conditions, agreement with IPOPT, closed loop."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.policies.policy_spec import logistic
from formulations.problem import Problem
from solvers.base import Solver, Status
from solvers.peers.ipopt_casadi import IpoptSolver
from solvers.pmp.barrier import barrier_model
from solvers.pmp.graphs import build_sweep
from solvers.pmp.newton import PmpNewtonSolver
from solvers.registry import make_solver
from tests.conftest import initial_state, paper_with_horizon, seeded_states
from tests.oracles.pmp_newton import python_twin
from tests.tolerances import (
    ACTIVE_BOUND_FRAC,
    BARRIER_COST_GAMMAS_PER_BOUND,
    BARRIER_FIRST_INPUT_FRAC,
    CLOSED_LOOP_PATH_RMS_REL,
    CLOSED_LOOP_SURGE_ABS,
    DISTINCT_MINIMA_MAX,
    PMP_VS_BARRIER_IPOPT_U_REL,
    REALTIME_PATH_RMS_REL,
    SAME_MINIMUM_COST_REL,
)

STATES = seeded_states(20)
GAMMA = 1e-4
# IPOPT at tol 1e-10 on the ill-conditioned barrier objective often stops at "acceptable"
# or with a step below machine precision; the agreement of U below is what is checked.
REFERENCE_STATUSES = (
    "Solve_Succeeded", "Solved_To_Acceptable_Level", "Search_Direction_Becomes_Too_Small",
)  # fmt: skip


def _pmp(solver: object) -> PmpNewtonSolver:
    assert isinstance(solver, PmpNewtonSolver)
    return solver


@pytest.fixture(scope="module")
def pmp(paper: Problem) -> PmpNewtonSolver:
    solver = make_solver("pmp", paper)
    assert isinstance(solver, PmpNewtonSolver)
    return solver


@pytest.fixture(scope="module")
def ipopt_barrier(paper: Problem) -> IpoptSolver:
    solver = IpoptSolver(barrier_gamma=GAMMA, tol=1e-10, max_iter=500)
    solver.setup(paper)
    return solver


def test_costate_sweep_is_the_gradient_of_the_barrier_objective(paper: Problem) -> None:
    """H_w from the explicit costate recursion equals dPhi/dU by reverse-mode AD."""
    sweep, theta = build_sweep(barrier_model(paper)), paper.theta
    U = ca.SX.sym("U", 4, paper.N)
    rng = np.random.default_rng(7)
    for xi0 in STATES[:5]:
        phi = sweep.merit(xi0, U, 0.7, GAMMA, theta)
        grad = ca.Function("grad", [U], [ca.gradient(phi, ca.vec(U))])
        Uv = np.column_stack([rng.uniform(-1500, 1500, (10, 2)), rng.uniform(-800, 800, 10),
                              rng.uniform(0.05, 1.95, 10)]).T  # fmt: skip
        F = np.asarray(sweep.residual(xi0, Uv, 0.7, GAMMA, theta)).ravel()
        G = np.asarray(grad(Uv)).ravel()
        assert np.allclose(F, G, rtol=1e-10, atol=1e-10 * np.max(np.abs(G)))


@pytest.mark.parametrize("alpha", [0.5, 0.9])
def test_agrees_with_ipopt_on_the_barrier_objective(
    paper: Problem, pmp: PmpNewtonSolver, ipopt_barrier: IpoptSolver, alpha: float
) -> None:
    distinct = []
    for i, xi0 in enumerate(STATES):
        ours, ref = pmp.solve(xi0, alpha), ipopt_barrier.solve(xi0, alpha)
        assert ours.status is Status.SUCCESS, (i, ours.message)
        assert ref.message in REFERENCE_STATUSES, (i, ref.message)
        if abs(ours.fun - ref.fun) <= SAME_MINIMUM_COST_REL * abs(ref.fun):
            rel = np.linalg.norm(ours.x - ref.x) / np.linalg.norm(ref.x)
            assert rel < PMP_VS_BARRIER_IPOPT_U_REL, (i, rel)
        else:
            distinct.append(i)
            _assert_strict_local_minimum(paper, xi0, ours.x, alpha)
    assert len(distinct) <= DISTINCT_MINIMA_MAX, distinct


def _assert_strict_local_minimum(problem: Problem, xi0: np.ndarray, U: np.ndarray,
                                 alpha: float) -> None:  # fmt: skip
    """Certificate for a different local minimum: H_w ~ 0 and a positive definite Hessian
    (the dense AD Hessian, independent of the Riccati step the solver uses)."""
    jacobian = build_sweep(barrier_model(problem), dense_jacobian=True).jacobian
    assert jacobian is not None
    F, dF, _ = jacobian(xi0, U.T, alpha, GAMMA, problem.theta)
    width = np.tile(problem.ub - problem.lb, problem.N)
    Hs = np.asarray(dF) * width[:, None] * width[None, :]
    assert np.min(np.linalg.eigvalsh(0.5 * (Hs + Hs.T))) > 0.0
    step = np.linalg.solve(Hs, np.asarray(F).ravel() * width)
    assert np.max(np.abs(step)) < 1e-8


def test_barrier_bias_against_the_constrained_optimum(
    paper: Problem, pmp: PmpNewtonSolver, ipopt: Solver
) -> None:
    width = paper.ub - paper.lb
    for i, xi0 in enumerate(STATES):
        ours, ref = pmp.solve(xi0, 0.5), ipopt.solve(xi0, 0.5)
        j_ours = paper.evaluate(xi0, ours.x, 0.5)[0]
        j_ref = paper.evaluate(xi0, ref.x, 0.5)[0]
        if abs(j_ours - j_ref) > 0.01 * abs(j_ref):
            continue  # a different local minimum; covered by the barrier agreement test
        active = int(np.sum((ref.x <= paper.lb + ACTIVE_BOUND_FRAC * width)
                            | (ref.x >= paper.ub - ACTIVE_BOUND_FRAC * width)))  # fmt: skip
        assert j_ours >= j_ref - 1e-6 * abs(j_ref), i  # the constrained optimum is lower
        assert (
            j_ours - j_ref <= BARRIER_COST_GAMMAS_PER_BOUND * GAMMA * max(active, 1) + 1e-9 * j_ref
        )
        assert np.max(np.abs(ours.x[0] - ref.x[0]) / width) < BARRIER_FIRST_INPUT_FRAC


@pytest.mark.parametrize("name", ["pmp", "pmp-rt", "pmp-cgmres"])
def test_returned_inputs_strictly_inside_and_stationary(paper: Problem, name: str) -> None:
    solver = make_solver(name, paper)
    previous = None
    xi = initial_state(paper)
    for _ in range(15):
        result = solver.solve(xi, 0.5, previous)
        assert result.status is Status.SUCCESS
        assert np.all(result.x > paper.lb) and np.all(result.x < paper.ub)
        if name == "pmp":
            assert result.info["newton_step"] <= 1e-9
        xi = np.asarray(paper.step(xi, result.first_input)).ravel()
        previous = result


@pytest.fixture(scope="module")
def closed_loops() -> dict[str, dict]:
    out = {}
    for solver in ("ipopt", "pmp", "pmp-rt", "pmp-cgmres"):
        out[solver] = run_case(CaseConfig(solver=solver, policy=logistic(1.0)))[0]
    return out


def test_closed_loop_pmp_equals_ipopt(closed_loops: dict[str, dict]) -> None:
    ours, ref = closed_loops["pmp"], closed_loops["ipopt"]
    assert ours["failures"] == 0 and ours["violations"] == 0
    assert ours["convergence_time_s"] == pytest.approx(ref["convergence_time_s"])
    assert abs(ours["path_rms_m"] / ref["path_rms_m"] - 1) < CLOSED_LOOP_PATH_RMS_REL
    assert abs(ours["speed_mean"] - ref["speed_mean"]) < CLOSED_LOOP_SURGE_ABS


def test_closed_loop_realtime_variant_is_close(closed_loops: dict[str, dict]) -> None:
    ours, ref = closed_loops["pmp-rt"], closed_loops["pmp"]
    assert ours["failures"] == 0 and ours["violations"] == 0
    assert ours["convergence_time_s"] is not None
    assert abs(ours["path_rms_m"] / ref["path_rms_m"] - 1) < REALTIME_PATH_RMS_REL


def test_closed_loop_cgmres_converges_and_counts_stalls(closed_loops: dict[str, dict]) -> None:
    ours = closed_loops["pmp-cgmres"]
    assert ours["convergence_time_s"] is not None
    assert ours["violations"] == 0
    assert ours["stalls"] > 0  # v_s sits on its bounds early on: the known weakness


def test_riccati_step_equals_dense_step(paper: Problem) -> None:
    """Where the reduced Hessian is positive definite, the O(N) step is the dense one."""
    riccati = python_twin(_pmp(make_solver("pmp", paper, compiled=False)), paper)
    dense = python_twin(_pmp(make_solver("pmp", paper, compiled=False, linear_solver="dense")),
                        paper)  # fmt: skip
    width = np.tile(paper.ub - paper.lb, paper.N)
    for xi0 in STATES[:6]:
        u = riccati.solve(xi0, 0.5).x.ravel() * (1 - 1e-3) + 1e-3 * np.tile([0, 0, 0, 1.0], 10)
        a, b = riccati.newton_step(xi0, u, 0.5), dense.newton_step(xi0, u, 0.5)
        F1, d1, phi1, F2, d2, phi2 = a.F, a.d, a.phi, b.F, b.d, b.phi
        assert d1 is not None and d2 is not None
        assert np.allclose(F1, F2, rtol=1e-9, atol=1e-12)
        assert phi1 == pytest.approx(phi2, rel=1e-12)
        assert np.max(np.abs(d1 - d2) / width) < 1e-9 * max(1.0, np.max(np.abs(d2) / width))


def test_gauss_newton_riccati_step_equals_the_dense_gauss_newton_step(paper: Problem) -> None:
    """The Gauss-Newton Riccati step solves ``(2 J^T J + gamma d^2 b) d = -F`` with J the
    Jacobian of every weighted residual of the rollout with respect to U (stated here
    from the problem's residual functions, independently of the stage blocks)."""
    solver = python_twin(_pmp(make_solver("pmp", paper, compiled=False)), paper)
    N, nu = paper.N, paper.nu
    U = ca.SX.sym("U", nu, N)
    xi0_sym, alpha = ca.SX.sym("xi0", paper.nx), 0.5
    s_r, v_sr = paper.speed_reference(xi0_sym[6])
    X, R = [xi0_sym], []
    for k in range(N):
        R.append(paper.stage_residual(X[k], U[:, k], s_r[k], v_sr[k], alpha))
        X.append(paper.step(X[k], U[:, k]))
    R.append(paper.terminal_residual(X[N], U[:, N - 1], s_r[N], v_sr[N], alpha))
    from solvers.pmp.barrier import barrier

    b = sum(barrier(U[:, k], paper.lb, paper.ub) for k in range(N))
    J = ca.jacobian(ca.vertcat(*R), ca.vec(U))
    H = ca.Function("H", [xi0_sym, U], [2 * J.T @ J + ca.hessian(-GAMMA * b, ca.vec(U))[0]])
    width = np.tile(paper.ub - paper.lb, N)
    for xi0 in STATES[:4]:
        u = solver.solve(xi0, alpha).x.ravel() * 0.9 + 0.1 * np.tile([0, 0, 0, 1.0], N)
        step = solver._direction(xi0, u, alpha, 0.0, gauss_newton=True)
        F, d = step.F, step.d
        assert d is not None
        ref = np.linalg.solve(np.asarray(H(xi0, u.reshape(N, nu).T)), -F)
        assert np.max(np.abs(d - ref) / width) < 1e-9 * max(1.0, np.max(np.abs(ref) / width))


@pytest.mark.parametrize("N", [40, 80])
def test_cold_start_at_long_horizons_reaches_ipopt_optimum(N: int) -> None:
    """Where the exact Newton matrix is indefinite the step is the Gauss-Newton one (not
    the exact matrix shifted by mu): measured from the paper's initial state at N = 80,
    the shifted Newton hit its 100-iteration cap at 1.7x IPOPT's cost; the Gauss-Newton
    fallback converges (36 iterations; N = 40: 23)."""
    problem = paper_with_horizon(N)
    xi0 = initial_state(problem)
    ours = make_solver("pmp", problem, compiled=False).solve(xi0, 0.5)
    ref = make_solver("ipopt", problem).solve(xi0, 0.5)
    assert ours.status is Status.SUCCESS, ours.message
    assert ours.info["gauss_newton_steps"] > 0
    j_ours = problem.evaluate(xi0, ours.x, 0.5)[0]
    assert abs(j_ours - ref.fun) <= 1e-6 * ref.fun
    width = problem.ub - problem.lb
    assert np.max(np.abs(ours.x[0] - ref.x[0]) / width) < BARRIER_FIRST_INPUT_FRAC
