"""The solving weight policies: eq. (22)'s stabilizing weight and lexicographic MO-MPC."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.harness.closed_loop import run_closed_loop
from benchmarks.policies.kinds import POLICIES, POLICY_PARAMETERS
from benchmarks.policies.policy_spec import PolicySpec
from benchmarks.policies.solving import (
    InstantSolves,
    LexicographicWeight,
    StabilizingWeight,
)
from formulations.errors import ConfigError
from formulations.problem import Problem
from formulations.weights import LogisticWeight
from solvers.registry import make_solver
from solvers.warmstart import shift
from tests.conftest import experiment_of, initial_state, seeded_states
from tests.tolerances import LEX_J2_REL, VALUE_BOUND_REL

STEPS = 40


@pytest.fixture(scope="module")
def pmp(paper: Problem):  # type: ignore[no-untyped-def]
    return make_solver("pmp", paper)


@pytest.fixture(scope="module")
def stabilizing_log(paper: Problem, pmp):  # type: ignore[no-untyped-def]
    return run_closed_loop(
        paper, experiment_of(paper), pmp, StabilizingWeight(beta=10.0), steps=STEPS
    )


def test_value_function_is_concave_in_alpha(paper: Problem, pmp) -> None:  # type: ignore[no-untyped-def]
    """The property the weight search relies on: V*(xi, .) lies above its chords."""
    for xi in seeded_states(4, seed=3):
        xi = paper.wrap_heading(xi)
        grid = np.linspace(0.5, 1.0, 6)
        solves = InstantSolves(paper, pmp, xi, None)
        v = np.array([solves.at(a).value(a) for a in grid])  # type: ignore[union-attr]
        chords = 0.5 * (v[:-2] + v[2:])
        assert np.all(v[1:-1] >= chords * (1 - 1e-9)), (v, chords)


def test_stabilizing_weight_keeps_the_value_below_the_bound(stabilizing_log) -> None:  # type: ignore[no-untyped-def]
    log = stabilizing_log
    v = log.alpha * log.predicted_J1 + (1 - log.alpha) * log.predicted_J2
    bound = log.shifted_value
    assert np.isnan(bound[0]) and np.all(np.isfinite(bound[1:]))
    assert np.all(v[1:] <= bound[1:] * (1 + VALUE_BOUND_REL) + VALUE_BOUND_REL)
    assert log.failures == 0


def test_plain_logistic_weight_breaks_the_bound(paper: Problem, pmp) -> None:  # type: ignore[no-untyped-def]
    """The reference the stabilizing weight is measured against does exceed the bound."""
    log = run_closed_loop(paper, experiment_of(paper), pmp, LogisticWeight(10.0), steps=STEPS)
    v = log.alpha * log.predicted_J1 + (1 - log.alpha) * log.predicted_J2
    assert np.sum(v[1:] > log.shifted_value[1:] * (1 + VALUE_BOUND_REL)) >= 3


def test_stabilizing_alpha_is_the_closest_feasible(paper: Problem, pmp, stabilizing_log) -> None:  # type: ignore[no-untyped-def]
    """Where alpha differs from the target, every alpha between them (on a grid) has an
    optimal value above the bound: no feasible weight closer to the target was missed."""
    log = stabilizing_log
    moved = [k for k in range(1, STEPS) if abs(log.alpha[k] - log.info[k]["alpha_target"]) > 1e-3]
    assert moved, "the bound never bit: the test would not test anything"
    for k in moved[:: max(1, len(moved) // 4)]:
        xi = paper.wrap_heading(log.states[k])
        target, bound = log.info[k]["alpha_target"], log.info[k]["value_bound"]
        # the previous solution as the closed loop had it: re-solve the previous instant
        solves = InstantSolves(paper, pmp, xi, None)
        between = np.linspace(target, log.alpha[k], 7)[:-1]
        for a in between:
            point = solves.at(float(a))
            assert point is not None
            gap = abs(a - log.alpha[k])
            if gap > 2e-3:  # Newton stops within alpha_tol of the boundary
                assert point.value(float(a)) > bound, (k, a, point.value(float(a)), bound)


def test_bound_is_the_shifted_previous_solution(paper: Problem, pmp) -> None:  # type: ignore[no-untyped-def]
    policy = StabilizingWeight(beta=10.0)
    xi0 = initial_state(paper)
    first = policy.decide(paper, pmp, xi0, None)
    assert first.info["value_bound"] == np.inf and first.result is not None
    xi1 = paper.wrap_heading(paper.rollout(xi0, first.result.x)[1])
    expected = paper.evaluate(xi1, shift(paper, first.result, xi1)[1], first.alpha)[0]
    assert policy.bound(paper, xi1, first.result) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("name", ["pmp", "sqp"])
def test_lexicographic_by_weight_matches_the_direct_constraint(
    paper: Problem,
    ipopt,
    name: str,  # type: ignore[no-untyped-def]
) -> None:
    """IPOPT with the J1 <= J1* + eps row against the weighted-sum root search of a solver
    without such a row: the same J2 and a J1 at (not over) the bound."""
    solver = make_solver(name, paper)
    for xi in [initial_state(paper), *seeded_states(3, seed=11)]:
        xi = paper.wrap_heading(xi)
        direct = LexicographicWeight(method="constraint").decide(paper, ipopt, xi, None)
        by_weight = LexicographicWeight(method="weight").decide(paper, solver, xi, None)
        assert direct.result is not None and by_weight.result is not None
        _, j1_d, j2_d = paper.evaluate(xi, direct.result.x, 0.0)
        _, j1_w, j2_w = paper.evaluate(xi, by_weight.result.x, 0.0)
        j1_max = direct.info["j1_max"]
        assert by_weight.info["j1_max"] == pytest.approx(j1_max, rel=1e-6)
        assert j1_d <= j1_max * (1 + 1e-6) and j1_w <= j1_max * (1 + 1e-6)
        assert abs(j2_w - j2_d) <= LEX_J2_REL * j2_d, (j2_w, j2_d)
        # the equivalent weights agree too (alpha = mu / (1 + mu))
        assert by_weight.alpha == pytest.approx(direct.alpha, abs=0.02)


def test_lexicographic_second_stage_beats_the_front(paper: Problem, ipopt) -> None:  # type: ignore[no-untyped-def]
    """No weighted-sum point that meets the J1 bound has a lower J2."""
    xi = initial_state(paper)
    decision = LexicographicWeight().decide(paper, ipopt, xi, None)
    assert decision.result is not None
    j2_lex = paper.evaluate(xi, decision.result.x, 0.0)[2]
    solves = InstantSolves(paper, ipopt, xi, None)
    for a in np.linspace(0.3, 1.0, 8):
        point = solves.at(float(a))
        assert point is not None
        if decision.info["j1_max"] >= point.J1:
            assert j2_lex <= point.J2 * (1 + 1e-7)


def test_pmp_has_no_constraint_row(paper: Problem, pmp) -> None:  # type: ignore[no-untyped-def]
    xi = initial_state(paper)
    with pytest.raises(ConfigError, match="use method = weight"):
        LexicographicWeight(method="constraint").decide(paper, pmp, xi, None)


def test_policies_through_a_case() -> None:
    """The case layer: labels, summary fields, several solves per step recorded."""
    case = CaseConfig(
        solver="pmp", policy=PolicySpec.of("stabilizing", beta=10.0, slack=0.05), steps=5
    )
    assert case.label() == "pmp/stabilizing(beta=10,slack=0.05)/paper"
    summary, _, _ = run_case(case)
    assert summary["beta"] == 10.0 and summary["slack"] == 0.05
    assert summary["solves_per_step"] >= 1.0
    assert {"value_increases", "weight_increases", "value_increase_max"} <= set(summary)
    lex, _, _ = run_case(
        CaseConfig(solver="ipopt", policy=PolicySpec.of("lexicographic", eps=0.1), steps=3)
    )
    assert lex["eps"] == 0.1 and lex["solves_per_step"] == 2.0


@pytest.mark.parametrize(("kind", "params", "message"), [
    ("stabilizing", {"beta": -1.0}, "beta"),
    ("stabilizing", {"beta": 10.0, "slack": 1.5}, "slack"),
    ("lexicographic", {"eps": 0.0}, "eps"),
    ("logistic", {"beta": 1.0, "colour": 2.0}, "colour: not a policy option"),
])  # fmt: skip
def test_bad_policy_parameters(kind: str, params: dict[str, float], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        PolicySpec(kind, params)


RULES = [(kind, option) for kind in POLICIES for option in POLICY_PARAMETERS]


@pytest.mark.parametrize(("kind", "option"), RULES, ids=[f"{k}-{o}" for k, o in RULES])
def test_each_policy_takes_its_options_and_refuses_the_others(kind: str, option: str) -> None:
    """The rule every entry point applies (command line, configs, cases): an option the
    policy takes is used (a required one must be given), any other is an error."""
    spec = POLICIES[kind]
    needed = {o: 0.5 for o in spec.required}
    value = {"alpha": 0.3, "beta": 3.0, "eps": 0.1, "slack": 0.02}[option]
    if option in spec.takes:
        case = CaseConfig(solver="pmp", policy=PolicySpec(kind, {**needed, option: value}))
        assert case.policy.get(option) == value and case.identity()[option] == value
        for other in set(POLICY_PARAMETERS) - set(spec.takes):
            assert case.policy.get(other) is None and other not in case.identity()
            assert case.policy.columns()[other] is None
    else:
        with pytest.raises(ConfigError, match=f"^{option}: does not apply to policy {kind}"):
            PolicySpec(kind, {**needed, option: value})
    for required in spec.required:
        with pytest.raises(ConfigError, match=f"^{required}: required with policy {kind}"):
            PolicySpec(kind)
    for optional, default in spec.defaults.items():
        assert PolicySpec(kind, needed).get(optional) == default
