"""No failed solve for ipopt, pmp, sqp and sqp-rti on any named scenario (logistic beta = 1):
the transients, where every failure seen so far occurred, over the first STEPS periods.

A declared exception is an expected failure (strict: it fails once the solves succeed) with
its solver's measured ``failure_reason``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks.harness.closed_loop import run_closed_loop
from formulations.errors import ConfigError
from formulations.problem import build_problem
from formulations.scenario import NAMED_SCENARIOS, load_scenario
from formulations.weights import LogisticWeight
from solvers.registry import DECLARED_FAILURES, REGISTRY, make_solver, read_declared_failures
from tests.conftest import experiment_of

SOLVERS = ("ipopt", "pmp", "sqp", "sqp-rti")
STEPS = 20
"""Sampling periods a run: the far starts' transients (circle-centre's failed solves were at
steps 2 and 3; the full 200 steps add none on any scenario)."""
DECLARED = {("sqp-rti", "vehicle-supply"), ("sqp-rti", "vehicle-otter")}
"""(solver, scenario) whose failed solves the solver's registry entry explains (its
``failure_reason_on`` holds the scenario's reason)."""


def _cases() -> list[object]:
    cases: list[object] = []
    for scenario in NAMED_SCENARIOS:
        for solver in SOLVERS:
            marks = []
            if (solver, scenario) in DECLARED:
                reason = REGISTRY[solver].failure_reason_on[scenario]
                marks.append(pytest.mark.xfail(strict=True, reason=reason))
            cases.append(pytest.param(solver, scenario, marks=marks, id=f"{solver}-{scenario}"))
    return cases


@pytest.mark.slow
@pytest.mark.parametrize(("solver_name", "scenario_name"), _cases())
def test_no_failed_solve_on_a_named_scenario(solver_name: str, scenario_name: str) -> None:
    problem = build_problem(load_scenario(scenario_name))
    solver = make_solver(solver_name, problem)
    log = run_closed_loop(problem, experiment_of(problem), solver, LogisticWeight(1.0), steps=STEPS)
    failed = [(k, s) for k, s in enumerate(log.status) if s != "success"]
    assert log.failures == 0, f"failed solves (step, status): {failed}"


def test_every_declared_exception_has_a_measured_reason() -> None:
    """Each declared exception's solver states its measured reason for the scenario."""
    for solver, scenario in DECLARED:
        assert scenario in NAMED_SCENARIOS
        assert REGISTRY[solver].failure_reason_on[scenario]


def test_the_declared_failures_are_data_of_registered_solvers(tmp_path: Path) -> None:
    """Every table of the declarations file names a registered solver, whose entry carries
    the file's text; a table with another key is refused."""
    doc = read_declared_failures(DECLARED_FAILURES)
    assert set(doc) <= set(REGISTRY) and doc
    for name, entry in doc.items():
        for key, text in entry.items():
            assert getattr(REGISTRY[name], key) == text and text
    for name in set(REGISTRY) - set(doc):
        assert REGISTRY[name].failure_reason == REGISTRY[name].nonconformance == ""
        assert REGISTRY[name].failure_reason_on == {}
    bad = tmp_path / "bad.toml"
    bad.write_text('[pmp]\nreason = "typo of failure_reason"\n')
    with pytest.raises(ConfigError, match=r"\[pmp\] takes only failure_reason and nonconformance"):
        read_declared_failures(bad)
    bad.write_text("[pmp.failure_reason_on]\npaper = 3\n")
    with pytest.raises(ConfigError, match=r"a failure_reason_on table of strings by scenario"):
        read_declared_failures(bad)
