"""The CasADi NLP solvers take the runtime parameters theta as an NLP parameter: scenarios
that differ only in theta (paper, another sinusoid, another vehicle) share one compiled library, and
each solve still uses its own scenario's numbers."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

import solvers.compiled as compiled
from formulations import graph_memo
from formulations.paths import Sinusoid
from formulations.problem import build_problem
from formulations.scenario import Scenario, load_scenario
from formulations.vehicle import VehicleParams
from solvers.peers.casadi_nlp import CasadiSqpSolver, FatropSolver
from solvers.peers.ipopt_casadi import IpoptSolver
from solvers.registry import make_solver

SOLVERS: dict[str, dict[str, Any]] = {
    "fatrop": {},
    "casadi-sqp": {},
    "ipopt": {"compiled": True},
}
NLP_SOLVERS = (FatropSolver, CasadiSqpSolver, IpoptSolver)
XI0 = np.array([0.3, 0.5, 0.2, 0.1, 0.0, 0.0, 0.0])


def _variants() -> dict[str, Scenario]:
    paper = load_scenario("paper")
    return {"paper": paper, "sinusoid": dataclasses.replace(
                paper, path=Sinusoid(amplitude=1.5, wavenumber=0.8)),
            "heavier": dataclasses.replace(paper, vehicle=VehicleParams(m=150.0))}  # fmt: skip


def _forget() -> None:
    graph_memo.clear()
    compiled._LOADED.clear()
    compiled._KEYS.clear()
    compiled._NLP_LIBRARIES.clear()


@pytest.mark.parametrize("name", list(SOLVERS))
def test_one_library_serves_every_theta_and_each_solve_uses_its_own(name: str) -> None:
    _forget()
    libraries, results = {}, {}
    for label, scenario in _variants().items():
        problem = build_problem(scenario)
        solver = make_solver(name, problem, **SOLVERS[name])
        assert isinstance(solver, NLP_SOLVERS)
        assert "gcc" in solver.settings()["evaluation"]
        libraries[label] = solver.library
        results[label] = solver.solve(XI0, 0.5)
        # the NLP's optimum is the cost of this scenario's own (theta-bound) functions
        fun = problem.evaluate(XI0, results[label].x, 0.5)[0]
        assert results[label].fun == pytest.approx(fun, rel=1e-7)
    assert libraries["paper"] is not None
    assert libraries["paper"] == libraries["sinusoid"] == libraries["heavier"]
    assert not np.allclose(results["paper"].x, results["sinusoid"].x, atol=1e-6)
    assert not np.allclose(results["paper"].x, results["heavier"].x, atol=1e-6)

    _forget()  # a fresh set-up on the heavier vehicle alone gives the same solve
    fresh = make_solver(name, build_problem(_variants()["heavier"]), **SOLVERS[name])
    assert isinstance(fresh, NLP_SOLVERS)
    again = fresh.solve(XI0, 0.5)
    assert fresh.library == libraries["paper"]
    np.testing.assert_array_equal(again.x, results["heavier"].x)
    assert again.nit == results["heavier"].nit


def test_the_j1_bounded_nlp_takes_theta_after_j1_max() -> None:
    problem = build_problem(_variants()["heavier"])
    solver = make_solver("ipopt", problem)
    j1_low = problem.evaluate(XI0, solver.solve(XI0, 1.0).x, 1.0)[1]
    free = solver.solve(XI0, 0.0)
    j1_high = problem.evaluate(XI0, free.x, 0.0)[1]
    j1_max = 0.5 * (j1_low + j1_high)
    bounded = solver.solve_bounded(XI0, 0.0, j1_max)  # type: ignore[attr-defined]
    _, j1, j2 = problem.evaluate(XI0, bounded.x, 0.0)
    assert j1 == pytest.approx(j1_max, rel=1e-5)  # the bound is active
    assert j2 > problem.evaluate(XI0, free.x, 0.0)[2]
