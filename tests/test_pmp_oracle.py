"""The C controller is the PMP's implementation: its closed loops equal those of the Python
Newton loop kept as the oracle (tests/oracles/pmp_newton.py) to the last bit, for every
linear algebra and iteration the suite runs; its time budget, warm starts and the
ctypes boundary (the Structures against the header)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from benchmarks.harness.closed_loop import RunLog, run_closed_loop
from formulations.problem import Problem
from formulations.weights import LogisticWeight
from solvers.base import CORE_TIME, Status
from solvers.pmp.native import CONTROLLER_SOURCE, STRUCTS
from solvers.pmp.newton import PmpNewtonSolver
from solvers.registry import make_solver
from tests.conftest import experiment_of, initial_state
from tests.oracles.pmp_newton import python_twin

STEPS = 12


def _pair(problem: Problem, name: str, **options: object
          ) -> tuple[PmpNewtonSolver, PmpNewtonSolver]:  # fmt: skip
    solver = make_solver(name, problem, **options)
    assert isinstance(solver, PmpNewtonSolver)
    return solver, python_twin(solver, problem)


def _loop(problem: Problem, solver: PmpNewtonSolver) -> RunLog:
    return run_closed_loop(
        problem, experiment_of(problem), solver, LogisticWeight(1.0), steps=STEPS
    )


@pytest.mark.parametrize(
    ("name", "options"),
    [("pmp", {}), ("pmp-rt", {}), ("pmp", {"indefinite": "shift"}), ("pmp", {"lifted": False}),
     pytest.param("pmp", {"linear_solver": "dense"}, marks=pytest.mark.slow)],
)  # fmt: skip
def test_the_c_closed_loop_is_the_python_oracles(paper_ff: Problem, name: str,
                                                 options: dict[str, object]) -> None:  # fmt: skip
    """States, inputs, iterations and statuses of the C controller's closed loop equal the
    Python loop's bit for bit (paper-ff: the feed-forward's theta reaches the C)."""
    c, py = (_loop(paper_ff, s) for s in _pair(paper_ff, name, **options))
    assert np.array_equal(c.states, py.states) and np.array_equal(c.inputs, py.inputs)
    assert list(c.iterations) == list(py.iterations) and c.status == py.status


def test_a_solve_reports_what_the_python_solve_did(paper: Problem) -> None:
    """Cold, warm (shifted and not), and from a foreign warm start: the same inputs,
    states, objective, status, message, iterations, info and carried warm start."""
    c, py = _pair(paper, "pmp")
    xi0 = initial_state(paper)
    first = c.solve(xi0, 0.5)
    foreign = type(first)(first.x, first.states, first.fun, first.status, first.nit)
    for args in ((xi0, 0.5), (first.states[1], 0.5, first), (xi0, 0.7, first, False),
                 (first.states[1], 0.5, foreign)):  # fmt: skip
        a, b = c.solve(*args), py.solve(*args)
        assert np.array_equal(a.x, b.x) and np.array_equal(a.states, b.states)
        core = a.info.pop(CORE_TIME)
        assert 0.0 < core < 1.0  # the C's own clock
        assert (a.fun, a.status, a.message, a.nit, a.info) == (b.fun, b.status, b.message,
                                                              b.nit, b.info)  # fmt: skip
        assert (a.warm is None) == (b.warm is None)
        if a.warm is not None:
            assert np.array_equal(a.warm.K, b.warm.K) and a.warm.grid == b.warm.grid
            assert np.array_equal(a.warm.costates, b.warm.costates)


def test_a_time_budget_stops_at_the_last_accepted_iterate(paper: Problem) -> None:
    """Under a budget shorter than one iteration a cold solve takes its first step and
    returns it with status DEADLINE; without one it converges in more."""
    solver = make_solver("pmp", paper)
    assert isinstance(solver, PmpNewtonSolver)
    xi0 = initial_state(paper)
    free = solver.solve(xi0, 0.5)
    solver.set_time_budget(1e-7)
    bounded = solver.solve(xi0, 0.5)
    assert free.status is Status.SUCCESS and free.nit > 1
    assert bounded.status is Status.DEADLINE and bounded.nit == 1
    assert bounded.message == "time budget: last accepted iterate"
    assert np.all(bounded.x > paper.lb) and np.all(bounded.x < paper.ub)


def _header_structs(text: str, names: set[str]) -> dict[str, tuple[tuple[str, str, str], ...]]:
    """``typedef struct NAME { ... } NAME;`` of the header for each of ``names``: its
    members as (name, type, length expression), comments dropped."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    found = {}
    for name, body in re.findall(r"typedef struct (\w+) \{(.*?)\} \1;", text, flags=re.S):
        if name not in names:
            continue
        members = []
        for declaration in body.split(";"):
            words = declaration.split(None, 1)
            if len(words) < 2:
                continue
            for item in words[1].split(","):
                item = item.strip()
                shape = re.fullmatch(r"(\w+)(?:\[(.*)\])?", item)
                assert shape is not None, (name, item)
                members.append((shape.group(1), words[0], " ".join((shape.group(2) or "").split())))
        found[name] = tuple(members)
    return found


def test_the_structures_mirror_the_header() -> None:
    """Every struct the ctypes boundary passes has the header's members, in its order, of
    its types and lengths."""
    header = _header_structs(CONTROLLER_SOURCE.with_suffix(".h").read_text(), set(STRUCTS))
    for name, fields in STRUCTS.items():
        assert header[name] == fields, name
