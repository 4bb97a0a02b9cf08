"""Micro-benchmark fixtures: the paper problem, and the mutations of the perf gate's tests."""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import Any

import pytest

from benchmarks.gate.mutations import apply_mutations
from benchmarks.gate.perf_sample import calibrate
from formulations.problem import Problem, build_problem
from formulations.scenario import load_scenario

apply_mutations()


@pytest.fixture(autouse=True)
def _calibration(request: pytest.FixtureRequest) -> Iterator[None]:
    """Time the calibration workload right before and after each benchmark, so that the
    gate's stored ratios divide by the machine's speed at that moment (drift over a run
    cancels). Not in a paired sample (``MOMPC_PERF_PAIRED``), which compares seconds."""
    bench: Any = (
        request.getfixturevalue("benchmark") if "benchmark" in request.fixturenames else None
    )
    if os.environ.get("MOMPC_PERF_PAIRED"):
        yield
        return
    before = calibrate(repeats=3)
    yield
    after = calibrate(repeats=3)
    if bench is not None:
        bench.extra_info["calibration_s"] = min(before, after)


@pytest.fixture(scope="session")
def paper() -> Problem:
    return build_problem(load_scenario("paper"))
