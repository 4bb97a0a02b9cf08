"""Graphs built once per process (formulations.graph_memo): shared where the problem's
functions are the same, and a run set up from them equals a run set up afresh."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

import solvers.compiled as compiled
from benchmarks.harness.closed_loop import run_closed_loop
from formulations import graph_memo
from formulations.paths import StraightLine
from formulations.problem import build_problem
from formulations.scenario import PlantDisturbance, load_scenario
from formulations.weights import LogisticWeight
from solvers.pmp.barrier import barrier_model
from solvers.pmp.riccati import build_riccati_newton
from solvers.registry import make_solver


def _forget() -> None:
    graph_memo.clear()
    compiled._LOADED.clear()
    compiled._KEYS.clear()
    compiled._NLP_LIBRARIES.clear()


def test_problems_that_differ_only_where_the_plant_reads_share_their_functions() -> None:
    paper = load_scenario("paper")
    elsewhere = dataclasses.replace(
        paper, name="other", initial_state=(1.0, -2.0, 0.3, 0.0, 0.0, 0.0, 0.0),
        duration_s=5.0, plant=PlantDisturbance(current=(0.2, 0.0)),
    )  # fmt: skip
    a, b = build_problem(paper), build_problem(elsewhere)
    assert a.step is b.step and a.objectives is b.objectives and a.graph_key == b.graph_key
    assert b.spec is elsewhere.spec  # the problem carries its scenario's spec, no plant
    assert build_riccati_newton(barrier_model(a)) is build_riccati_newton(barrier_model(b))
    other_path = build_problem(dataclasses.replace(paper, path=StraightLine()))
    assert other_path.objectives is not a.objectives
    assert build_riccati_newton(barrier_model(other_path)) is not build_riccati_newton(
        barrier_model(a)
    )
    longer = build_problem(dataclasses.replace(paper, horizon=12))
    assert longer.objectives is not a.objectives and longer.N == 12


def test_an_unhashable_argument_is_built_every_time() -> None:
    calls: list[int] = []

    @graph_memo.per_process
    def builder(values: object) -> ca.Function:
        calls.append(1)
        x = ca.SX.sym("x")
        return ca.Function("f", [x], [x])

    assert builder((1, 2)) is builder((1, 2)) and len(calls) == 1
    builder([1, 2])
    builder([1, 2])
    assert len(calls) == 3


def test_the_same_graphs_are_not_serialised_again(monkeypatch: pytest.MonkeyPatch) -> None:
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [ca.sin(x)])
    serialised: list[str] = []
    real = compiled._serialised_key

    def counting(tag: str, functions: list[ca.Function], level: str) -> tuple[str, ...] | None:
        serialised.append(tag)
        return real(tag, functions, level)

    monkeypatch.setattr(compiled, "_serialised_key", counting)
    first = compiled._memo_key("t", [f], "-O1")
    assert compiled._memo_key("t", [f], "-O1") == first and serialised == ["t"]
    twin = ca.Function("f", [x], [ca.sin(x)])  # same graph, another object: serialised
    assert compiled._memo_key("t", [twin], "-O1") == first and len(serialised) == 2


@pytest.mark.parametrize("solver", ["pmp", "pmp-rt", "sqp", "sqp-rti[qp=riccati]", "fatrop"])
def test_a_run_set_up_from_memoised_graphs_equals_one_set_up_afresh(solver: str) -> None:
    name, options = solver, {}
    if "[" in solver:
        name, _, rest = solver.partition("[")
        key, _, value = rest.rstrip("]").partition("=")
        options = {"qp_solver": value} if key == "qp" else {key: value}
    scenario = dataclasses.replace(
        load_scenario("paper"), initial_state=(0.2, 0.4, 0.1, 0.0, 0.0, 0.0, 0.0)
    )

    def run() -> np.ndarray:
        problem = build_problem(scenario)
        log = run_closed_loop(problem, scenario.experiment, make_solver(name, problem, **options),
                              LogisticWeight(1.0), steps=25)  # fmt: skip
        return np.hstack([log.states[1:], log.inputs, log.iterations[:, None]])

    _forget()
    afresh = run()
    memoised = run()
    np.testing.assert_array_equal(memoised, afresh)


def test_the_same_nlp_loads_its_library_without_generating_it_again(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    problem = build_problem(load_scenario("paper"))
    _forget()
    make_solver("fatrop", problem)  # generates the plugin's functions, finds the library
    generated: list[str] = []
    real = compiled.compile_library

    def counting(tag: str, *args: object, **kwargs: object) -> object:
        generated.append(tag)
        return real(tag, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(compiled, "compile_library", counting)
    again = make_solver("fatrop", problem)
    assert generated == [] and "gcc" in again.settings()["evaluation"]
