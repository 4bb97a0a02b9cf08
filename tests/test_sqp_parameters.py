"""The SQP's compiled functions take the runtime parameters ``theta`` as an input: scenarios
that differ only in theta (the feed-forward switch, the vehicle's coefficients) set up on
one library, and a solve after another scenario's set-up equals a fresh set-up's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import solvers.compiled as compiled
from formulations import graph_memo
from formulations.paths import Sinusoid
from formulations.problem import Problem, build_problem
from formulations.scenario import load_scenario
from solvers.registry import make_solver
from solvers.sqp.solver import SqpSolver


def _variants() -> list[Problem]:
    """paper, paper on another sinusoid and paper with a heavier prediction vehicle (m = 150 kg)."""
    paper = load_scenario("paper")
    heavy = dataclasses.replace(paper, vehicle=dataclasses.replace(paper.vehicle, m=150.0))
    other = dataclasses.replace(paper, path=Sinusoid(amplitude=1.5, wavenumber=0.8))
    return [build_problem(s) for s in (paper, other, heavy)]


def _forget() -> None:
    graph_memo.clear()
    compiled._LOADED.clear()
    compiled._KEYS.clear()


def _set_up(name: str, problem: Problem, options: dict[str, str]) -> SqpSolver:
    solver = make_solver(name, problem, **options)
    assert isinstance(solver, SqpSolver)
    return solver


def _solve(problem: Problem, solver: SqpSolver) -> np.ndarray:
    xi0 = problem.augment(np.array([0.2, 0.4, 0.1, 0.3, 0.0, 0.0, 0.0]))
    result = solver.solve(xi0, 0.5)
    return np.hstack([result.x.ravel(), result.states.ravel(), [result.nit]])


@pytest.mark.parametrize("solver", ["sqp", "sqp-rti", "sqp[qp=riccati]"])
def test_variants_share_one_library_and_solve_as_a_fresh_set_up(solver: str) -> None:
    name, _, rest = solver.partition("[")
    options = {"qp_solver": rest.rstrip("]").partition("=")[2]} if rest else {}
    problems = _variants()
    assert len({id(p.parametric) for p in problems}) == 1
    solvers = [_set_up(name, p, options) for p in problems]  # set up in turn
    libraries = {s.library for s in solvers}
    assert len(libraries) == 1 and None not in libraries, libraries
    solves = [_solve(p, s) for p, s in zip(problems, solvers, strict=True)]
    # theta reaches the compiled functions: the variants' solves differ
    assert not np.allclose(solves[0], solves[1]) and not np.allclose(solves[0], solves[2])
    for problem, solve in zip(problems, solves, strict=True):
        _forget()  # nothing memoised: the graphs and their C generated again
        fresh = _set_up(name, problem, options)
        assert fresh.library in libraries
        np.testing.assert_array_equal(_solve(problem, fresh), solve)
