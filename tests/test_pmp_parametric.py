"""The PMP's compiled functions take the runtime parameters theta as an input: scenarios
that differ only in theta (the feed-forward switch, the vehicle's coefficients) set up on
the same graphs and the same compiled library, and solve as a fresh set-up does."""

from __future__ import annotations

import dataclasses
import os
import shutil

import numpy as np
import pytest

import solvers.compiled as compiled
from formulations import graph_memo
from formulations.paths import Sinusoid
from formulations.problem import Problem, build_problem
from formulations.scenario import Scenario, load_scenario
from formulations.vehicle import VehicleParams
from solvers.pmp.barrier import barrier_model
from solvers.pmp.newton import PmpNewtonSolver
from solvers.pmp.riccati import build_riccati_newton
from solvers.registry import make_solver

needs_gcc = pytest.mark.skipif(
    shutil.which(os.environ.get("CC", "gcc")) is None or os.environ.get("MOMPC_NO_COMPILE") == "1",
    reason="needs a C compiler",
)
STEPS = 3


def _variants() -> dict[str, Scenario]:
    paper = load_scenario("paper")
    other = Sinusoid(amplitude=1.5, wavenumber=0.8)
    return {"paper": paper, "sinusoid": dataclasses.replace(paper, name="sinusoid", path=other),
            "heavier": dataclasses.replace(paper, name="heavier",
                                           vehicle=VehicleParams(m=150.0))}  # fmt: skip


def _forget() -> None:
    graph_memo.clear()
    compiled._LOADED.clear()
    compiled._KEYS.clear()


def _solver(name: str, problem: Problem) -> PmpNewtonSolver:
    solver = make_solver(name, problem)
    assert isinstance(solver, PmpNewtonSolver)
    return solver


def _solves(solver: PmpNewtonSolver, problem: Problem) -> np.ndarray:
    """A cold solve and STEPS warm-started ones from the paper's initial state (every
    variant's), each from the previous solution's predicted next state: their inputs and
    states."""
    xi0 = np.array(load_scenario("paper").experiment.initial_state)
    result = solver.solve(xi0, 0.5)
    rows = [np.hstack([result.x.ravel(), result.states.ravel()])]
    for _ in range(STEPS):
        result = solver.solve(result.states[1], 0.5, warm_start=result)
        rows.append(np.hstack([result.x.ravel(), result.states.ravel()]))
    return np.array(rows)


def test_theta_variants_share_the_graphs() -> None:
    """The graphs are memoised on the structure, not on theta's values."""
    problems = {k: build_problem(s) for k, s in _variants().items()}
    models = {k: barrier_model(p) for k, p in problems.items()}
    assert models["paper"] == models["sinusoid"] == models["heavier"]
    newton = {k: build_riccati_newton(m) for k, m in models.items()}
    assert newton["paper"] is newton["sinusoid"] is newton["heavier"]
    assert not np.array_equal(problems["paper"].theta, problems["sinusoid"].theta)
    assert not np.array_equal(problems["paper"].theta, problems["heavier"].theta)


@needs_gcc
@pytest.mark.parametrize("name", ["pmp", "pmp-rt"])
def test_theta_variants_share_one_library_and_solve_as_afresh(name: str) -> None:
    """pmp set up on paper, then another sinusoid and a heavier vehicle: one library for all three;
    each solves exactly as a set-up in a fresh process state does, and differently from
    the others (theta reaches the compiled code)."""
    _forget()
    problems = {k: build_problem(s) for k, s in _variants().items()}
    shared = {k: _solver(name, p) for k, p in problems.items()}
    libraries = {s.library for s in shared.values()}
    assert len(libraries) == 1 and None not in libraries, libraries
    runs = {k: _solves(s, problems[k]) for k, s in shared.items()}
    for key in ("sinusoid", "heavier"):
        assert not np.allclose(runs[key], runs["paper"], rtol=0, atol=1e-6), key
        _forget()
        fresh = build_problem(_variants()[key])
        np.testing.assert_array_equal(_solves(_solver(name, fresh), fresh), runs[key])
