"""The field's structure-exploiting solvers: FATROP, CasADi's SQP, the suite's SQP on HPIPM,
on qpOASES and on its own Riccati active set. Each must pass what ``pmp`` and ``sqp`` pass:
IPOPT's optimum from the seeded states, and IPOPT's closed-loop scores (the real-time
variants: converged, no failures, path RMS within 10 %). Plugins that cannot solve this
problem class are declared expected failures with the measured reason, and tried all the
same."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.harness.closed_loop import run_closed_loop
from benchmarks.policies.policy_spec import logistic
from formulations.problem import Problem
from formulations.weights import FixedWeight
from solvers.base import Solver, Status
from solvers.peers.casadi_nlp import QRQP_MAX_ITER
from solvers.registry import make_solver
from tests.conftest import experiment_of, seeded_states
from tests.tolerances import (
    CLOSED_LOOP_PATH_RMS_REL,
    CLOSED_LOOP_SURGE_ABS,
    DISTINCT_MINIMA_MAX,
    REALTIME_PATH_RMS_REL,
    SQP_COST_REL,
    SQP_FIRST_INPUT_FRAC,
)

STATES = [np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), *seeded_states(12)]
CONVERGED: dict[str, tuple[str, dict[str, Any]]] = {
    "fatrop": ("fatrop", {}),
    "casadi-sqp": ("casadi-sqp", {}),
    "casadi-sqp[qp=qpoases]": ("casadi-sqp", {"qp_solver": "qpoases"}),
    "sqp[qp=hpipm]": ("sqp", {"qp_solver": "hpipm"}),
    "sqp[qp=qpoases]": ("sqp", {"qp_solver": "qpoases"}),
    "sqp[qp=riccati]": ("sqp", {"qp_solver": "riccati"}),
}
REAL_TIME: dict[str, tuple[str, dict[str, Any]]] = {
    "sqp-rti[qp=hpipm]": ("sqp-rti", {"qp_solver": "hpipm"}),
    "sqp-rti[qp=qpoases]": ("sqp-rti", {"qp_solver": "qpoases"}),
    "sqp-rti[qp=riccati]": ("sqp-rti", {"qp_solver": "riccati"}),
}


@pytest.fixture(scope="module")
def references(paper: Problem, ipopt: Solver) -> list[Any]:
    return [ipopt.solve(xi0, 0.5) for xi0 in STATES]


@pytest.mark.parametrize("label", list(CONVERGED))
def test_reaches_ipopt_optimum_from_seeded_states(paper: Problem, references: list[Any],
                                                  label: str) -> None:  # fmt: skip
    """Cost within 1e-6 relative and first input within 1e-4 of its range of IPOPT's, at
    every state where both find the same local minimum (at most two may differ)."""
    name, options = CONVERGED[label]
    solver = make_solver(name, paper, **options)
    width = paper.ub - paper.lb
    distinct = []
    for i, (xi0, ref) in enumerate(zip(STATES, references, strict=True)):
        ours = solver.solve(xi0, 0.5)
        assert ours.status is Status.SUCCESS, (i, ours.message)
        assert np.all(ours.x >= paper.lb) and np.all(ours.x <= paper.ub), i
        j_ours = paper.evaluate(xi0, ours.x, 0.5)[0]
        j_ref = paper.evaluate(xi0, ref.x, 0.5)[0]
        if abs(j_ours - j_ref) > 1e-3 * j_ref:
            distinct.append(i)  # another local minimum
            continue
        assert abs(j_ours - j_ref) <= SQP_COST_REL * j_ref, (i, j_ours, j_ref)
        assert np.max(np.abs(ours.x[0] - ref.x[0]) / width) < SQP_FIRST_INPUT_FRAC, i
    assert len(distinct) <= DISTINCT_MINIMA_MAX, distinct


@pytest.fixture(scope="module")
def ipopt_loops() -> dict[str, dict[str, Any]]:
    return {s: run_case(CaseConfig(solver="ipopt", policy=logistic(1.0), scenario=s))[0]
            for s in ("paper", "paper-ff")}  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["paper", "paper-ff"])
@pytest.mark.parametrize("label", [*CONVERGED, *REAL_TIME])
def test_closed_loop_scores(ipopt_loops: dict[str, dict[str, Any]], label: str,
                            scenario: str) -> None:  # fmt: skip
    """Logistic beta = 1, 20 s: IPOPT's scores (the real-time variants: converged, no
    failed solve, path RMS within 10 % of IPOPT's)."""
    name, options = {**CONVERGED, **REAL_TIME}[label]
    ours = run_case(
        CaseConfig(solver=name, policy=logistic(1.0), scenario=scenario, solver_options=options)
    )[0]
    ref = ipopt_loops[scenario]
    assert ours["failures"] == 0 and ours["violations"] == 0
    assert ours["convergence_time_s"] is not None
    if label in REAL_TIME:
        assert abs(ours["path_rms_m"] / ref["path_rms_m"] - 1) < REALTIME_PATH_RMS_REL
        return
    assert ours["convergence_time_s"] == pytest.approx(ref["convergence_time_s"])
    assert abs(ours["path_rms_m"] / ref["path_rms_m"] - 1) < CLOSED_LOOP_PATH_RMS_REL
    assert abs(ours["speed_mean"] - ref["speed_mean"]) < CLOSED_LOOP_SURGE_ABS


CANNOT = {
    "hpipm": "CasADi's HPIPM interface reads the stage structure from the NLP's QP and "
    "refuses it: the terminal cost couples x_N with the last input (and the initial-state "
    "row precedes the first gap), so the detected stages do not add up (measured: 'sum(nx)"
    "+sum(nu) = must equal total size of variables (117)'). The suite's own SQP solves that "
    "by augmenting the last state (sqp[qp=hpipm]).",
    "osqp": "OSQP needs a convex QP and sqpmethod hands it the exact, indefinite Hessian "
    "(measured: 'Problem in osqp_update_P_A' at the first QP); with convexify_strategy="
    "eigen-clip it reaches IPOPT's cost to 5e-10 but needs 53-59 iterations a solve, and at "
    "tol_du = 1e-8 never stops (100 iterations).",
}


@pytest.mark.parametrize("qp", [pytest.param(q, marks=pytest.mark.xfail(reason=why, strict=True))
                                for q, why in CANNOT.items()])  # fmt: skip
def test_casadi_sqp_qp_plugins_that_cannot_solve_this_problem(paper: Problem, qp: str) -> None:
    solver = make_solver("casadi-sqp", paper, qp_solver=qp)
    xi0 = STATES[0]
    result = solver.solve(xi0, 0.5)
    assert result.status is Status.SUCCESS, result.message
    assert result.nit <= 20, result.nit


def test_casadi_sqp_qrqp_cap_changes_no_trajectory(paper_ff: Problem) -> None:
    """qrqp capped at QRQP_MAX_ITER against its own default of 1000, on the closed loop where
    sqpmethod fails some solves (paper-ff, alpha 0.99): the same decisions, the same
    failed solves."""
    logs = [run_closed_loop(paper_ff, experiment_of(paper_ff),
                            make_solver("casadi-sqp", paper_ff, qrqp_max_iter=cap),
                            FixedWeight(0.99))
            for cap in (QRQP_MAX_ITER, 1000)]  # fmt: skip
    capped, uncapped = logs
    assert list(capped.status) == list(uncapped.status)
    assert any(s != "success" for s in capped.status), "no failing solve: the cap untested"
    np.testing.assert_array_equal(capped.states, uncapped.states)


@pytest.mark.parametrize("hessian", ["gauss-newton", "exact"])
@pytest.mark.parametrize("backend", ["hpipm", "qpoases", "riccati"])
@pytest.mark.parametrize("seed", range(3))
def test_structured_qp_backends_equal_the_sparse_qp(
    paper: Problem, ipopt: Solver, seed: int, backend: str, hessian: str
) -> None:
    """HPIPM on the stage-wise QP (last state augmented), qpOASES on the condensed QP and
    the Riccati active set on the stage-wise QP give the multiple-shooting QP's step and
    multipliers (proxqp at 1e-10 on the sparse
    QP), at perturbed optima with inputs on their bounds."""
    from solvers.sqp.backends import make_backend
    from solvers.sqp.backends.qpsolvers_backend import QpsolversBackend
    from tests.test_sqp import _perturbed_qp, _same_qp_solution

    qp, data = _perturbed_qp(paper, ipopt, seed, hessian, 1e-3)
    _same_qp_solution(qp, data, QpsolversBackend(solver="proxqp"), make_backend(backend, False, {}))
