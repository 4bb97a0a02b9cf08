"""The acados peers: IPOPT's open-loop optimum from the seeded states (acados-sqp), IPOPT's
closed loop (acados-sqp to the converged solvers' tolerance; acados-rti without a failed
solve), their generated code in the compile cache, and acados's C output kept out."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip("acados_template")

from benchmarks.harness.cases import CaseConfig
from benchmarks.harness.closed_loop import run_closed_loop
from benchmarks.policies.policy_spec import logistic
from formulations.problem import Problem
from solvers import compile_cache
from solvers.base import Solver, Status
from solvers.peers.acados_build import build_library
from solvers.peers.acados_ocp import AcadosSolver
from solvers.registry import make_solver
from solvers.sqp.backends import hpipm_backend
from tests.conftest import experiment_of, paper_with_horizon, seeded_states
from tests.tolerances import (
    CLOSED_LOOP_VS_IPOPT_M,
    DISTINCT_MINIMA_MAX,
    SQP_COST_REL,
    SQP_FIRST_INPUT_FRAC,
)

STATES = [np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), *seeded_states(12)]
LOOP_STEPS = 30


@pytest.fixture(scope="module")
def acados_sqp(paper: Problem) -> Solver:
    return make_solver("acados-sqp", paper)


def test_sqp_reaches_ipopt_optimum_from_seeded_states(paper: Problem, ipopt: Solver,
                                                      acados_sqp: Solver) -> None:  # fmt: skip
    """Cost within 1e-6 relative and first input within 1e-4 of its range of IPOPT's, from
    cold starts, where both find the same local minimum (at most two may differ)."""
    width = paper.ub - paper.lb
    distinct = []
    for i, xi0 in enumerate(STATES):
        ref = ipopt.solve(xi0, 0.5)
        ours = acados_sqp.solve(xi0, 0.5)
        assert ours.status is Status.SUCCESS, (i, ours.message)
        assert np.all(ours.x >= paper.lb) and np.all(ours.x <= paper.ub), i
        assert ours.info["core_time_s"] > 0.0
        j_ours, j_ref = paper.evaluate(xi0, ours.x, 0.5)[0], paper.evaluate(xi0, ref.x, 0.5)[0]
        assert ours.fun == pytest.approx(j_ours, rel=1e-9)  # acados's cost is the problem's
        if abs(j_ours - j_ref) > 1e-3 * j_ref:
            distinct.append(i)
            continue
        assert abs(j_ours - j_ref) <= SQP_COST_REL * j_ref, (i, j_ours, j_ref)
        assert np.max(np.abs(ours.x[0] - ref.x[0]) / width) < SQP_FIRST_INPUT_FRAC, i
    assert len(distinct) <= DISTINCT_MINIMA_MAX, distinct


def test_rti_step_is_the_gauss_newton_qp_from_the_guess(paper: Problem) -> None:
    """One real-time iteration moves the cold guess towards IPOPT's optimum: its cost falls
    below the guess's, inputs inside their bounds, one iteration."""
    solver = make_solver("acados-rti", paper)
    xi0 = STATES[1]
    result = solver.solve(xi0, 0.5)
    guess = np.tile([0.0, 0.0, 0.0, 0.0], (paper.N, 1))
    guess[:, 3] = np.clip(float(paper.speed_reference(xi0[6])[1][0]), paper.lb[3], paper.ub[3])
    assert result.status is Status.SUCCESS and result.nit == 1
    assert paper.evaluate(xi0, result.x, 0.5)[0] < paper.evaluate(xi0, guess, 0.5)[0]
    assert np.all(result.x >= paper.lb) and np.all(result.x <= paper.ub)


def _loop(problem: Problem, name: str, **options: Any) -> Any:
    policy = CaseConfig(
        solver="ipopt", policy=logistic(1.0), scenario=problem.spec.name
    ).policy.build()
    return run_closed_loop(problem, experiment_of(problem),
                           make_solver(name, problem, **options), policy,
                           steps=LOOP_STEPS)  # fmt: skip


@pytest.fixture(scope="module")
def ipopt_loop(paper: Problem) -> Any:
    return _loop(paper, "ipopt")


def test_sqp_closed_loop_is_ipopts(paper: Problem, ipopt_loop: Any) -> None:
    log = _loop(paper, "acados-sqp")
    assert all(s == "success" for s in log.status)
    assert np.max(np.abs(log.states - ipopt_loop.states)) < CLOSED_LOOP_VS_IPOPT_M
    assert all(i["core_time_s"] > 0.0 for i in log.info)


def test_rti_closed_loop_has_no_failed_solve(paper: Problem, ipopt_loop: Any) -> None:
    log = _loop(paper, "acados-rti")
    assert all(s == "success" for s in log.status)
    assert np.all(log.iterations == 1)
    # a real-time iteration follows the converged loop closely, not exactly
    assert np.max(np.abs(log.states[:, :2] - ipopt_loop.states[:, :2])) < 0.1


def test_generated_solver_is_built_into_the_compile_cache(paper: Problem) -> None:
    solver = AcadosSolver(rti=True, hessian="gauss-newton", regularize="NO_REGULARIZE")
    library = build_library(paper, solver.config(paper.N))
    assert library.parent == compile_cache.CACHE and library.is_file()


def test_acados_prints_nothing(paper: Problem, capfd: pytest.CaptureFixture[str]) -> None:
    """Set-up (code generation, build, creation) and a solve that fails (a QP solver
    stopped after one iteration) print nothing on the process's stdout and stderr."""
    solver = AcadosSolver(qp_iter_max=1, max_iter=2, name="acados-sqp")
    solver.setup(paper)
    result = solver.solve(STATES[0], 0.5)
    assert result.status is not Status.SUCCESS
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_acados_hpipm_is_not_the_casadi_wheels(paper: Problem) -> None:
    """acados's HPIPM (its private copy, renamed) and the casadi wheel's (the suite's HPIPM
    backend) are both loaded in one process, each from its own file."""
    make_solver("sqp", paper, qp_solver="hpipm")
    make_solver("acados-rti", paper)
    with open("/proc/self/maps") as fh:
        maps = fh.read()
    assert "libhpipa.so" in maps
    assert "casadi/libhpipm.so" in maps


def test_each_sqp_on_hpipm_takes_its_build(paper: Problem) -> None:
    """``sqp-rti[qp=hpipm]`` links acados's HPIPM (the X64_INTEL_HASWELL build) in mode
    ``speed`` where that build runs, else the casadi wheel's in mode ``robust``;
    ``sqp[qp=hpipm]`` always the casadi wheel's in mode ``robust``; their settings say so."""
    rti = make_solver("sqp-rti", paper, qp_solver="hpipm").settings()
    exact = make_solver("sqp", paper, qp_solver="hpipm").settings()
    fast = hpipm_backend.haswell_available()
    assert (rti["qp_build"], rti["qp_mode"]) == (
        ("haswell", "speed") if fast else ("generic", "robust")
    )
    assert (exact["qp_build"], exact["qp_mode"]) == ("generic", "robust")


@pytest.mark.skipif(
    not hpipm_backend.haswell_available(),
    reason="acados's HPIPM build needs AVX2 and FMA, which this CPU lacks",
)
def test_both_hpipm_builds_reach_the_same_step(
    paper: Problem, monkeypatch: pytest.MonkeyPatch
) -> None:
    """On the same real-time step both builds reach the same QP solution (their BLASFEO
    kernels round differently), loaded in one process each from its own file."""
    steps = {}
    for build in hpipm_backend.BUILDS:
        monkeypatch.setattr(
            hpipm_backend,
            "for_sqp",
            lambda rti, b=build: hpipm_backend.HpipmBackend(mode="speed", build=b),
        )
        solver = make_solver("sqp-rti", paper, qp_solver="hpipm")
        result = solver.solve(STATES[0], 0.5)
        assert result.status is Status.SUCCESS, (build, result.message)
        steps[build] = result.x
    assert np.max(np.abs(steps["generic"] - steps["haswell"])) < 1e-10
    with open("/proc/self/maps") as fh:
        maps = fh.read()
    assert "hpipm_ocp_qp_haswell" in maps and "hpipm_ocp_qp_generic" in maps


QPOASES_AT_N20 = (
    "qpOASES on the fully condensed exact Hessian (no regularisation) fails from N = 20: "
    "the condensed Hessian is indefinite beyond the active set's null space (measured: "
    "every warm-started step of the paper's closed loop fails), so acados-sqp takes "
    "PROJECT_REDUC_HESS on HPIPM there (docs/solvers.md)"
)


@pytest.mark.xfail(reason=QPOASES_AT_N20, strict=True)
def test_sqp_on_qpoases_at_n20() -> None:
    problem = paper_with_horizon(20)
    log = _loop(problem, "acados-sqp", qp_solver="FULL_CONDENSING_QPOASES", cold_phase="none")
    assert sum(s != "success" for s in log.status) == 0


def test_sqp_at_n20_converges_in_closed_loop() -> None:
    """The configuration acados-sqp takes at N = 20 (PROJECT_REDUC_HESS on HPIPM) solves
    every step of the short closed loop, on IPOPT's trajectory."""
    problem = paper_with_horizon(20)
    log = _loop(problem, "acados-sqp")
    ref = _loop(problem, "ipopt")
    assert all(s == "success" for s in log.status)
    assert np.max(np.abs(log.states - ref.states)) < CLOSED_LOOP_VS_IPOPT_M
