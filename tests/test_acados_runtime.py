"""One generated acados solver per structure and configuration: the runtime parameters
``theta`` are stage parameters (paper, another sinusoid and another vehicle share one library and
each solves its own problem), and the options set on the created solver (tolerances, line
search, Levenberg-Marquardt, partial condensing horizon) act as the same options generated
into the code."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

pytest.importorskip("acados_template")

from formulations.paths import Sinusoid
from formulations.problem import Problem, build_problem
from formulations.scenario import load_scenario
from formulations.vehicle import VehicleParams
from solvers.base import Solver, SolveResult, Status
from solvers.peers import acados_build, acados_ocp
from solvers.peers.acados_build import build_library
from solvers.peers.acados_ocp import AcadosSolver
from solvers.registry import check_solver_name, make_solver

XI0 = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
ALPHA = 0.5


def _variants() -> list[Problem]:
    paper = load_scenario("paper")
    heavier = dataclasses.replace(paper, name="paper-m150", vehicle=VehicleParams(m=150.0))
    other = dataclasses.replace(
        paper, name="sinusoid", path=Sinusoid(amplitude=1.5, wavenumber=0.8)
    )
    return [build_problem(s) for s in (paper, other, heavier)]


def _libraries(solver: Solver) -> tuple[str, ...]:
    """The set-up solver's library paths (main, then the cold phase's)."""
    assert isinstance(solver, AcadosSolver) and solver._main is not None
    cold = () if solver._cold is None else (str(solver._cold.library),)
    return (str(solver._main.library), *cold)


@pytest.mark.parametrize("name", ["acados-rti", "acados-sqp"])
def test_scenarios_that_differ_in_theta_share_one_library(name: str) -> None:
    """paper, another sinusoid and paper with a 150 kg vehicle: the same libraries; each solve is
    its own problem's (acados's cost is the problem's own at acados's answer), the answers
    differ, and a fresh set-up (the process's memo of built libraries emptied) solves the
    same to the last bit."""
    problems = _variants()
    solvers = [make_solver(name, p) for p in problems]
    libraries = {_libraries(s) for s in solvers}
    assert len(libraries) == 1
    results = [s.solve(XI0, ALPHA) for s in solvers]
    for problem, result in zip(problems, results, strict=True):
        assert result.status is Status.SUCCESS
        j1, j2 = problem.horizon_costs(result.states.T, result.x.T, XI0[6])
        own = ALPHA * float(j1) + (1.0 - ALPHA) * float(j2)  # on acados's own states
        assert result.fun == pytest.approx(own, rel=1e-9)
    assert np.max(np.abs(results[0].x - results[1].x)) > 1.0
    assert np.max(np.abs(results[0].x - results[2].x)) > 1.0
    acados_build._BUILT.clear()
    fresh = make_solver(name, problems[2])
    assert _libraries(fresh) in libraries
    again = fresh.solve(XI0, ALPHA)
    assert np.array_equal(again.x, results[2].x) and again.fun == results[2].fun


def test_precision_sweep_uses_one_library_per_phase(paper: Problem) -> None:
    """Every tolerance of acados-sqp's accuracy sweep: the same main and cold-phase
    libraries, and the tolerance acts (fewer iterations at the loosest than the tightest)."""
    points = check_solver_name("acados-sqp").accuracy_points()
    solvers = [make_solver("acados-sqp", paper, **point) for point in points]
    assert len({_libraries(s) for s in solvers}) == 1
    iterations = [s.solve(XI0, ALPHA).nit for s in solvers]
    assert iterations[0] < iterations[-1], iterations


@pytest.mark.parametrize("options", [
    {"tol": 1e-4, "globalization": "MERIT_BACKTRACKING", "levenberg_marquardt": 1e-3,
     "cold_phase": "none", "name": "acados-sqp"},
    {"rti": True, "hessian": "gauss-newton", "cond_n": 4, "qp_warm_start": 1,
     "name": "acados-rti"},
])  # fmt: skip
def test_options_set_at_run_time_act_as_generated_ones(paper: Problem, options: dict[str, Any]
                                                       ) -> None:  # fmt: skip
    """The options set on the shared library's solver and the same options generated into
    another library (no option set): the same solves from the same states, to the last
    bit, cold and then warm."""
    shared = AcadosSolver(**options)
    shared.setup(paper)
    reference = AcadosSolver(**options)
    reference.setup(paper)
    config, runtime = reference.config(paper.N), reference.runtime(paper.N)
    folded = build_library(paper, config, runtime)
    assert shared._main is not None and folded != shared._main.library
    reference._main = acados_ocp._Generated(folded, "reference", config, None, paper.N)
    reference._main.set_parameters(reference._ptr[1])
    warm: dict[str, SolveResult] = {}
    for state in (XI0, XI0 + 0.05):
        ours = shared.solve(state, ALPHA, warm.get("ours"))
        ref = reference.solve(state, ALPHA, warm.get("ref"))
        assert ours.status is Status.SUCCESS and ours.nit == ref.nit
        assert np.array_equal(ours.x, ref.x) and np.array_equal(ours.states, ref.states)
        warm = {"ours": ours, "ref": ref}
