"""Micro-benchmark fixtures: the paper problem, and the mutations of the perf gate's tests."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from benchmarks.gate.mutations import apply_mutations
from benchmarks.gate.timing import calibrate
from formulations.problem import Problem, build_problem
from formulations.scenario import load_scenario

apply_mutations()


@pytest.fixture(autouse=True)
def _calibration(request: pytest.FixtureRequest) -> Iterator[None]:
    """Time the calibration workload right before and after each benchmark and record the
    faster in ``extra_info["calibration_s"]``: a benchmark's time over it compares across
    machines and moments (the machine's speed at that moment cancels)."""
    bench: Any = (
        request.getfixturevalue("benchmark") if "benchmark" in request.fixturenames else None
    )
    before = calibrate(repeats=3)
    yield
    after = calibrate(repeats=3)
    if bench is not None:
        bench.extra_info["calibration_s"] = min(before, after)


@pytest.fixture(scope="session")
def paper() -> Problem:
    return build_problem(load_scenario("paper"))
