"""Micro-benchmarks under pytest-benchmark: one warm-started solve per solver, model and
derivative evaluations, one closed-loop step (the cases of
:mod:`benchmarks.gate.micro.cases`). Rounds are pedantic with untimed setup; ``extra_info``
carries the iterations and the cost of a warm solve."""

from __future__ import annotations

from typing import Any

import pytest

from benchmarks.gate.micro import cases
from formulations.problem import Problem


def _time(benchmark: Any, case: cases.MicroCase) -> None:
    def setup() -> tuple[tuple[Any, ...], dict[str, Any]]:
        return case.setup(), {}

    result = benchmark.pedantic(case.call, setup=setup, rounds=case.rounds, iterations=1)
    benchmark.extra_info.update(case.info(result))


@pytest.mark.parametrize("name", cases.gated_solvers())
def test_warm_solve(benchmark: Any, paper: Problem, name: str) -> None:
    _time(benchmark, cases.warm_solve(paper, name))


def test_model_step(benchmark: Any, paper: Problem) -> None:
    _time(benchmark, cases.model_step(paper))


def test_model_jacobian(benchmark: Any, paper: Problem) -> None:
    _time(benchmark, cases.model_jacobian(paper))


@pytest.mark.parametrize("name", cases.closed_loop_solvers())
def test_closed_loop_step(benchmark: Any, paper: Problem, name: str) -> None:
    _time(benchmark, cases.closed_loop_step(paper, name))
