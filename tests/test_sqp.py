"""SQP: the hand-built QP against cvxpy, optimality against IPOPT, closed loop, backends."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.policies.policy_spec import fixed, logistic
from formulations.problem import Problem
from solvers.base import Solver, Status
from solvers.registry import make_solver
from solvers.sqp.backends.cvxpy_backend import CvxpyBackend
from solvers.sqp.backends.osqp_backend import OsqpBackend
from solvers.sqp.backends.qpsolvers_backend import QpsolversBackend
from solvers.sqp.convexify import convexify, convexify_function
from solvers.sqp.solver import SqpSolver
from solvers.sqp.transcription import QpTranscription
from tests.conftest import experiment_of, initial_state, paper_with_horizon, seeded_states
from tests.tolerances import (
    CLOSED_LOOP_PATH_RMS_REL,
    CLOSED_LOOP_SURGE_ABS,
    QP_MULTIPLIER_REL,
    QP_STEP_FRAC,
    REALTIME_PATH_RMS_REL,
    SQP_COST_REL,
    SQP_FIRST_INPUT_FRAC,
)

STATES = seeded_states(20)


def _perturbed_qp(paper: Problem, ipopt: Solver, seed: int, hessian: str, noise: float
                  ) -> tuple[QpTranscription, Any]:  # fmt: skip
    """The QP at a perturbed optimum of a seeded state (some inputs pushed onto bounds)."""
    qp = QpTranscription(paper, hessian=hessian)  # type: ignore[arg-type]
    xi0 = STATES[seed]
    ref = ipopt.solve(xi0, 0.5)
    rng = np.random.default_rng(seed)
    states = ref.states + rng.normal(0, noise, ref.states.shape)
    inputs = np.clip(ref.x + rng.normal(0, 1, ref.x.shape) * [5, 5, 5, 0.02], paper.lb, paper.ub)
    return qp, qp.linearise(qp.pack(states, inputs), xi0, 0.5)


def _same_qp_solution(qp: QpTranscription, data: Any, ref: Any, ours: Any) -> Any:
    """Solve with both backends; assert the same step (fraction of range) and multipliers."""
    for backend in (ref, ours):
        backend.setup(qp, data)
    a, b = ref.solve(data), ours.solve(data)
    assert a.ok and b.ok
    width = np.ones(qp.n)
    width[qp.w_index] = np.tile(qp.problem.ub - qp.problem.lb, qp.N)
    assert np.max(np.abs(a.d - b.d) / width) < QP_STEP_FRAC
    assert np.max(np.abs(a.y - b.y)) < QP_MULTIPLIER_REL * np.max(np.abs(a.y))
    return b


@pytest.mark.parametrize("seed", range(4))
def test_hand_built_qp_equals_cvxpy_statement(paper: Problem, ipopt: Solver, seed: int) -> None:
    """At perturbed optima (some inputs on their bounds), OSQP on the hand-built matrices
    and Clarabel on the stage-wise cvxpy statement give the same step and multipliers."""
    qp, data = _perturbed_qp(paper, ipopt, seed, "gauss-newton", 1e-2)
    _same_qp_solution(qp, data, CvxpyBackend(), OsqpBackend())


@pytest.mark.parametrize("hessian", ["gauss-newton", "exact"])
@pytest.mark.parametrize("seed", range(3))
def test_condensed_qp_equals_the_sparse_qp(
    paper: Problem, ipopt: Solver, seed: int, hessian: str
) -> None:
    """Eliminating the states (DAQP on the condensed QP) gives the step and multipliers of
    the multiple-shooting QP (solved sparse by proxqp at 1e-10), at perturbed optima with
    inputs on their bounds."""
    from solvers.sqp.backends.daqp_condensed import CondensedDaqpBackend

    qp, data = _perturbed_qp(paper, ipopt, seed, hessian, 1e-3)
    b = _same_qp_solution(qp, data, QpsolversBackend(solver="proxqp"), CondensedDaqpBackend())
    # and the recovered step satisfies the QP's rows
    assert np.max(np.abs(qp.A_times(data, b.d)[: qp.n_eq] - data.lower[: qp.n_eq])) < 1e-9


@pytest.mark.parametrize("N", [1, 3, 10])
def test_condensing_recursion_equals_the_hessian_of_the_rolled_out_cost(N: int) -> None:
    """The condensed Hessian and gradient (the cost-to-go recursion) equal, on random
    unsymmetric stage blocks, the Hessian and gradient at dw = 0 of the cost with the states
    rolled out, by CasADi's AD."""
    from solvers.sqp.backends.daqp_condensed import condensing_functions

    nx, nu = 7, 4
    n = nx + nu
    condense, _ = condensing_functions(N, nx, nu)
    H, HT = ca.SX.sym("H", n * n * N), ca.SX.sym("HT", n * n)
    A, B = ca.SX.sym("A", nx * nx * N), ca.SX.sym("B", nx * nu * N)
    q, b, dw = ca.SX.sym("q", N * n + nx), ca.SX.sym("b", nx * (N + 1)), ca.SX.sym("dw", N * nu)
    x, cost = b[:nx], ca.SX(0.0)
    for k in range(N):
        z = ca.vertcat(x, dw[k * nu : (k + 1) * nu])
        Hk = ca.reshape(H[k * n * n : (k + 1) * n * n], n, n)
        cost += 0.5 * ca.bilin(Hk, z, z) + ca.dot(q[k * n : (k + 1) * n], z)
        Ak = ca.reshape(A[k * nx * nx : (k + 1) * nx * nx], nx, nx)
        Bk = ca.reshape(B[k * nx * nu : (k + 1) * nx * nu], nx, nu)
        x = Ak @ x + Bk @ dw[k * nu : (k + 1) * nu] + b[(k + 1) * nx : (k + 2) * nx]
    zT = ca.vertcat(x, dw[(N - 1) * nu :])
    cost += 0.5 * ca.bilin(ca.reshape(HT, n, n), zT, zT) + ca.dot(q[N * n :], x)
    hess, grad = ca.hessian(cost, dw)
    reference = ca.Function("rolled_out", [H, HT, A, B, q, b, dw], [hess, grad])
    rng = np.random.default_rng(N)
    args = [rng.standard_normal(n * n * N), rng.standard_normal(n * n),
            0.4 * rng.standard_normal(nx * nx * N), rng.standard_normal(nx * nu * N),
            rng.standard_normal(N * n + nx), rng.standard_normal(nx * (N + 1))]  # fmt: skip
    Hc, hc = (np.asarray(v) for v in condense(*args))
    H_ref, g_ref = (np.asarray(ca.densify(v)) for v in reference(*args, np.zeros(N * nu)))
    assert np.max(np.abs(Hc - H_ref)) <= 1e-12 * max(1.0, np.max(np.abs(H_ref)))
    assert np.max(np.abs(hc - g_ref)) <= 1e-12 * max(1.0, np.max(np.abs(g_ref)))


@pytest.fixture(scope="module")
def sqp(paper: Problem) -> SqpSolver:
    solver = make_solver("sqp", paper)
    assert isinstance(solver, SqpSolver)
    return solver


def test_reaches_ipopt_optimum_from_seeded_states(paper: Problem, sqp: SqpSolver,
                                                  ipopt: Solver) -> None:  # fmt: skip
    width = paper.ub - paper.lb
    distinct = []
    for i, xi0 in enumerate(STATES):
        ours, ref = sqp.solve(xi0, 0.5), ipopt.solve(xi0, 0.5)
        assert ours.status is Status.SUCCESS, (i, ours.message)
        assert ours.info["kkt"] <= sqp.kkt_tol and ours.info["feasibility"] <= sqp.feas_tol
        j_ours = paper.evaluate(xi0, ours.x, 0.5)[0]
        j_ref = paper.evaluate(xi0, ref.x, 0.5)[0]
        if abs(j_ours - j_ref) > 1e-3 * j_ref:
            distinct.append(i)  # another local minimum: both are KKT points
            continue
        assert abs(j_ours - j_ref) <= SQP_COST_REL * j_ref, i
        assert np.max(np.abs(ours.x[0] - ref.x[0]) / width) < SQP_FIRST_INPUT_FRAC, i
    assert len(distinct) <= 2, distinct


PD_ONLY = pytest.mark.xfail(
    reason="quadprog needs a positive definite P; the convexified exact-Hessian QP is only "
    "semidefinite in the states",
    strict=True,
)
# scs reaches the line search's accuracy since the inputs are passed scaled by their
# ranges (before, qpsolvers reported 'not found' in a Gauss-Newton QP)
EXPECTED = {("quadprog", "exact"): PD_ONLY}
BACKENDS = [
    pytest.param(b, h, marks=EXPECTED[(b, h)]) if (b, h) in EXPECTED else (b, h)
    for b in ("daqp", "proxqp", "clarabel", "piqp", "quadprog", "highs", "scs", "daqp-condensed")
    for h in ("exact", "gauss-newton")
]


@pytest.mark.parametrize(("backend", "hessian"), BACKENDS)
def test_qpsolvers_backends_reach_the_same_optimum(
    paper: Problem, backend: str, hessian: str
) -> None:
    import qpsolvers

    if backend not in (*qpsolvers.available_solvers, "daqp-condensed"):
        pytest.fail(f"{backend} is not installed although pyproject.toml asks for it")
    xi0 = STATES[0]
    ref = make_solver("sqp", paper).solve(xi0, 0.5)
    ours = make_solver("sqp", paper, qp_solver=backend, hessian=hessian).solve(xi0, 0.5)
    assert ours.status is Status.SUCCESS, ours.message
    cost_ref = paper.evaluate(xi0, ref.x, 0.5)[0]
    assert paper.evaluate(xi0, ours.x, 0.5)[0] == pytest.approx(cost_ref, rel=1e-7)


def test_daqp_on_the_sparse_qp_converges_in_closed_loop() -> None:
    """DAQP on the unscaled sparse QP stalled (steps of 1e-8 of the input range, 181 of 200
    solves at the iteration cap on paper-ff, alpha = 0.99); with the inputs scaled, the
    first 10 steps converge as with OSQP."""
    case = CaseConfig(
        solver="sqp",
        policy=fixed(0.99),
        scenario="paper-ff",
        steps=10,
        solver_options={"qp_solver": "daqp"},
    )
    summary = run_case(case)[0]
    assert summary["failures"] == 0 and summary["iterations_median"] <= 8


@pytest.fixture(scope="module")
def closed_loops() -> dict[str, dict]:
    return {s: run_case(CaseConfig(solver=s, policy=logistic(1.0)))[0]
            for s in ("ipopt", "sqp", "sqp-rti")}  # fmt: skip


def test_closed_loop_sqp_equals_ipopt(closed_loops: dict[str, dict]) -> None:
    ours, ref = closed_loops["sqp"], closed_loops["ipopt"]
    assert ours["failures"] == 0 and ours["violations"] == 0
    assert ours["convergence_time_s"] == pytest.approx(ref["convergence_time_s"])
    assert abs(ours["path_rms_m"] / ref["path_rms_m"] - 1) < CLOSED_LOOP_PATH_RMS_REL
    assert abs(ours["speed_mean"] - ref["speed_mean"]) < CLOSED_LOOP_SURGE_ABS


def test_closed_loop_rti_converges(closed_loops: dict[str, dict]) -> None:
    ours, ref = closed_loops["sqp-rti"], closed_loops["ipopt"]
    assert ours["failures"] == 0 and ours["violations"] == 0
    assert ours["convergence_time_s"] is not None
    assert abs(ours["path_rms_m"] / ref["path_rms_m"] - 1) < REALTIME_PATH_RMS_REL


def test_rti_reinitialises_drifted_shooting_nodes() -> None:
    """From a far start (3 m, any heading) the RTI iterates' defects explode without the
    single-shooting re-initialisation (measured: yaw-rate defects 7 -> 8000 rad/s in four
    steps, then QPs declared infeasible); with it few QPs fail and the run succeeds."""
    from benchmarks.harness.cases import CaseConfig, run_case

    far = {"scenario": "circle-centre", "policy": logistic(1.0), "seed": 0,
           "initial_offset_m": 3.0, "initial_heading": "any"}  # fmt: skip
    safe = run_case(CaseConfig(solver="sqp-rti", **far))[0]  # type: ignore[arg-type]
    assert safe["success"] and safe["failures"] <= 3 and safe["violations"] == 0
    raw = run_case(CaseConfig(solver="sqp-rti", solver_options={"reinit_defect": float("inf")},
                              **far))[0]  # type: ignore[arg-type]  # fmt: skip
    assert raw["failures"] >= 2 * safe["failures"] + 4  # measured: 9 against 2


@pytest.mark.parametrize("seed", range(3))
def test_gauss_newton_phase_qp_is_the_gauss_newton_transcription(
    paper: Problem, ipopt: Solver, seed: int
) -> None:
    """The Gauss-Newton QP an exact transcription switches to (cold-start phase) equals the
    QP of the separate Gauss-Newton transcription at the same point (to round-off: the
    exact transcription's graph is flat at N = 10, the Gauss-Newton one looped)."""
    exact, data = _perturbed_qp(paper, ipopt, seed, "exact", 1e-2)
    gn = QpTranscription(paper, hessian="gauss-newton")
    assert data.z is not None and data.xi0 is not None
    ref = gn.linearise(data.z, data.xi0, 0.5)
    ours = exact.gauss_newton(data)
    scale = np.max(np.abs(ref.P_data))
    assert np.max(np.abs(ours.P_data - ref.P_data)) <= 1e-12 * scale
    assert np.max(np.abs(ours.q - ref.q)) <= 1e-12 * np.max(np.abs(ref.q))
    assert ours.correction is None
    assert np.max(np.abs(ours.A_data - ref.A_data)) <= 1e-12 * np.max(np.abs(ref.A_data))


@pytest.mark.parametrize("N", [40, 80])
def test_cold_start_at_long_horizons_reaches_ipopt_optimum(N: int) -> None:
    """From the cold start at N = 40 and 80 the exact-Hessian SQP stalled (measured: N = 80
    still at 20x IPOPT's cost after 100 iterations); its Gauss-Newton phase reaches IPOPT's
    optimum (measured: 13 iterations at both). Interpreted CasADi: no long compile."""
    problem = paper_with_horizon(N)
    xi0 = initial_state(problem)
    ours = make_solver("sqp", problem, compiled=False).solve(xi0, 0.5)
    ref = make_solver("ipopt", problem).solve(xi0, 0.5)
    assert ours.status is Status.SUCCESS, ours.message
    assert ours.info["gauss_newton_qps"] > 0 and ours.nit < 40
    assert abs(ours.fun - ref.fun) <= SQP_COST_REL * ref.fun
    width = problem.ub - problem.lb
    assert np.max(np.abs(ours.x[0] - ref.x[0]) / width) < SQP_FIRST_INPUT_FRAC


def test_warm_started_solves_use_the_exact_hessian_at_once(paper: Problem, sqp: SqpSolver) -> None:
    """A warm start is near a KKT point: no Gauss-Newton QP, and a few iterations."""
    xi0 = STATES[3]
    first = sqp.solve(xi0, 0.5)
    again = sqp.solve(xi0, 0.6, warm_start=first, shift=False)
    assert first.info["gauss_newton_qps"] > 0
    assert again.status is Status.SUCCESS and again.info["gauss_newton_qps"] == 0
    assert again.nit <= 5


def test_convexification_shifts_only_the_inputs_held_on_a_bound() -> None:
    """A stage whose negative curvature lies in an input the last QP held on its bound is
    made definite by shifting that input alone (the QP's solution on that face is the
    exact one), and reports no indefiniteness; without the held input it must shift
    every input and says so."""
    nx, nu, N = 2, 2, 2
    n = nx + nu
    H = np.stack([np.eye(n), np.eye(n)])
    H[0, nx, nx] = -5.0  # input 0 of stage 0: negative curvature
    T = np.eye(n)
    A = np.stack([np.eye(nx)] * N)
    B = np.stack([np.zeros((nx, nu))] * N)
    c = np.zeros((N, nx))
    held = np.zeros((N, nu), dtype=bool)
    held[0, 0] = True
    blocks, *_, indefinite = convexify(H, T, A, B, c, nx, np.ones(nu), held)
    assert not indefinite
    assert blocks[0, nx, nx] > 0.0 and blocks[0, nx + 1, nx + 1] == pytest.approx(1.0)
    blocks, *_, indefinite = convexify(H, T, A, B, c, nx, np.ones(nu))
    assert indefinite
    assert blocks[0, nx + 1, nx + 1] > 1.0


@pytest.mark.parametrize("N", [1, 2, 7])
def test_compiled_convexification_is_the_numpy_sweep(N: int) -> None:
    """The CasADi sweep (stages reordered by index gathers, the terminal cross term moved
    into the last stage) gives :func:`convexify`'s blocks, linear terms, P_{k+1}, P_0 and
    T_xw on random stages whose input blocks stay definite, in the flat layouts of the
    linearisation."""
    nx, nu = 3, 2
    n = nx + nu
    rng = np.random.default_rng(N)
    root = rng.standard_normal((N, n, n))
    H = root @ root.transpose(0, 2, 1) + 0.1 * np.eye(n)
    T = (lambda r: r @ r.T)(rng.standard_normal((n, n)))
    A = rng.standard_normal((N, nx, nx))
    B = rng.standard_normal((N, nx, nu))
    c = rng.standard_normal((N, nx))
    blocks, terminal, lin, P_next, T_xw, P_0, indefinite = convexify(H, T, A, B, c, nx)
    assert not indefinite and not terminal.any()
    col = lambda X: np.ascontiguousarray(X.transpose(0, 2, 1)).ravel()  # noqa: E731
    out = convexify_function(N, nx, nu)(col(H), T.T.ravel(), col(A), col(B), c.ravel())
    got_blocks, got_lin, got_P, got_Txw, pivot, got_P0 = (np.asarray(o).ravel() for o in out)
    assert np.max(np.abs(got_P0 - P_0.T.ravel())) <= 1e-12 * np.max(np.abs(P_0))
    scale = np.max(np.abs(blocks))
    assert np.max(np.abs(got_blocks - col(blocks))) <= 1e-12 * scale
    assert np.max(np.abs(got_lin - lin.ravel())) <= 1e-12 * np.max(np.abs(lin))
    assert np.max(np.abs(got_P - col(P_next))) <= 1e-12 * np.max(np.abs(P_next))
    assert np.array_equal(got_Txw, T_xw.T.ravel()) and float(pivot[0]) > 0.0


def test_rti_steps_are_projected_onto_the_input_boxes(paper: Problem) -> None:
    """A backend meets the boxes only to its tolerance: the RTI's step (its plan) has its
    inputs projected onto ``lb - w <= d_w <= ub - w`` (OSQP's unpolished retry once left
    F_r 2e-5 of its range outside, which reached the plant as a violation)."""
    solver = make_solver("sqp-rti", paper)
    assert isinstance(solver, SqpSolver) and solver._qp is not None
    qp = solver._qp
    xi0 = initial_state(paper)
    states = np.tile(xi0, (paper.N + 1, 1))
    inputs = np.tile(paper.ub, (paper.N, 1))  # every input on its upper bound
    data = qp.linearise(qp.pack(states, inputs), xi0, 0.5)
    d = np.zeros(qp.n)
    d[qp.w_index] = 1e-3  # outside: the box allows d_w <= 0
    stepped = solver._into_box(data, d)
    assert np.all(stepped[qp.w_index] == 0.0)
    assert np.array_equal(stepped[qp.x_index], d[qp.x_index])


def test_backends_get_only_the_options_they_read_and_refuse_other_hessians() -> None:
    """A backend's declared options reach it and its settings; an undeclared one does not
    (sqp-rti's ADMM cap is OSQP's alone); a Hessian a backend does not take is refused at
    construction, before any run."""
    from formulations.errors import ConfigError

    rti = SqpSolver(rti=True, hessian="gauss-newton", qp_max_iter=4000)
    daqp = SqpSolver(rti=True, hessian="gauss-newton", qp_max_iter=4000, qp_solver="daqp")
    assert rti.settings()["qp_max_iter"] == 4000
    assert "qp_max_iter" not in daqp.settings()
    assert SqpSolver(qp_solver="cvxpy", hessian="gauss-newton").qp_solver == "cvxpy"
    with pytest.raises(ConfigError, match="qp_solver 'cvxpy' takes gauss-newton, not 'exact'"):
        SqpSolver(qp_solver="cvxpy")


def _circle_centre_transient(exact_by_riccati: bool) -> tuple[list[str], float]:
    """circle-centre (3 m off the path), logistic beta = 1, the first 4 steps of ``sqp``:
    (the solves' statuses, the exact QPs taken by the Riccati active set)."""
    from benchmarks.harness.closed_loop import run_closed_loop
    from formulations.problem import build_problem
    from formulations.scenario import load_scenario
    from formulations.weights import LogisticWeight

    problem = build_problem(load_scenario("circle-centre"))
    solver = make_solver("sqp", problem)
    assert isinstance(solver, SqpSolver) and solver._exact_qp is not None
    if not exact_by_riccati:  # the Python loop's and the C engine's Riccati active set gone
        solver._exact_qp = None
        solver._engine = solver._make_engine()
        assert solver._engine is not None
        assert "Gauss-Newton QP by the backend" in solver.settings()["shifted_convexification"]
    else:
        assert solver.settings()["shifted_convexification"].startswith("the exact QP by the")
    exact: list[float] = []
    solve = solver.solve

    def counted(*args: Any, **kwargs: Any) -> Any:
        result = solve(*args, **kwargs)
        exact.append(result.info["exact_riccati_qps"])
        return result

    solver.solve = counted  # type: ignore[method-assign]
    log = run_closed_loop(problem, experiment_of(problem), solver, LogisticWeight(1.0), steps=4)
    return list(log.status), sum(exact)


def test_the_exact_qp_by_riccati_where_the_sweep_fails_on_a_free_input() -> None:
    """Where the convexification sweep finds a block indefinite on the inputs the last QP
    left free (circle-centre's steps 2 and 3), the exact QP by the Riccati active set,
    whose test is the reduced Hessian of the inputs its own solution leaves free, converges
    in a few iterations; with the Gauss-Newton QP there instead the two solves run to the
    100-iteration cap (KKT residual about 1e-7 against 1e-8)."""
    statuses, exact = _circle_centre_transient(True)
    assert statuses == ["success"] * 4 and exact > 0
    statuses, exact = _circle_centre_transient(False)
    assert statuses[2:] == ["iteration_limit"] * 2 and exact == 0


def test_unconvexified_needs_a_shifted_linearisation(paper: Problem, sqp: SqpSolver) -> None:
    """At a converged point of the paper's start no block needs a shift: no exact blocks kept,
    and no unconvexified QP."""
    xi0 = initial_state(paper)
    result = sqp.solve(xi0, 0.5)
    assert sqp._qp is not None and isinstance(result.warm, np.ndarray)
    data = sqp._qp.linearise(sqp._qp.pack(result.states, result.x), xi0, 0.5, result.warm)
    assert not data.shifted and data.exact_blocks is None
    with pytest.raises(ValueError, match="not shifted"):
        sqp._qp.unconvexified(data)
