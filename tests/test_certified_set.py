"""The shipped certified set: intact, its certificates hold, and it regenerates the same."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.policies.policy_spec import logistic
from benchmarks.studies.certificates import KKT_TOL, MULTIPLIER_FLOOR, Certifier
from benchmarks.studies.certified_set import (
    DATA,
    SAME_POINT_FRAC,
    CertifiedSet,
    Plan,
    certify_instances,
    load_set,
)
from benchmarks.studies.conformance import CLAIMS_SUCCESS, judge
from benchmarks.studies.solver_contracts import tolerances
from formulations.errors import ConfigError
from formulations.named_vehicles import NAMED_VEHICLES
from formulations.problem import Problem
from solvers.base import Status
from tests.tolerances import PERTURBATION_COST_REL, PERTURBATION_FRAC

MAX_BYTES = 400_000
"""A few hundred kB at most (shipped in the repository)."""
REGENERATED = ("circle-centre/fixed 0.9/k05", "paper-ff/logistic 1/k15",
               "vehicle-otter/logistic 1/k00")  # fmt: skip
"""One instance with several local minima, two with the logistic weight, one of them of a
vehicle without a sway input (the Otter, three inputs a stage)."""
KNOWN_LOCAL = "vehicle-otter/logistic 1/k00"
"""An instance of the Otter with local minima beside the global one (one of them reached
from its known start)."""


@pytest.fixture(scope="module")
def cset() -> CertifiedSet:
    return load_set()


@pytest.fixture(scope="module")
def problems(cset: CertifiedSet) -> dict[str, Problem]:
    return cset.problems()


def test_the_shipped_file_is_intact_and_says_how_it_was_made(cset: CertifiedSet) -> None:
    assert DATA.stat().st_size <= MAX_BYTES
    assert len(cset.instances) >= 60
    assert {i.scenario for i in cset.instances} == {
        "paper", "paper-ff", "circle-centre", "figure-eight", "current",
        *(f"vehicle-{v}" for v in NAMED_VEHICLES if v != "falcon"),
    }  # fmt: skip
    per_scenario = {s: sum(i.scenario == s for i in cset.instances) for s in cset.problems()}
    assert len(set(per_scenario.values())) == 1, per_scenario  # each vehicle as many
    fixed = {i.alpha for i in cset.instances if i.weighting.startswith("fixed")}
    assert fixed == {0.5, 0.9, 0.99}
    logistic = {round(i.alpha, 6) for i in cset.instances if i.weighting.startswith("logistic")}
    assert len(logistic) >= 10  # the logistic weight's values along the runs
    assert any(len(i.minima) > 1 for i in cset.instances)
    made = cset.document["generated_by"]
    assert made["command"].startswith("python -m benchmarks certify --out ")
    assert made["commit"] and "casadi" in made["versions"]
    assert set(cset.closed_loops) == {"paper", "paper-ff"}


def test_the_certificates_hold(cset: CertifiedSet, problems: dict[str, Problem]) -> None:
    """Recomputed from the stored inputs: KKT residual, active set, strict complementarity,
    positive definite reduced Hessian, the stored costs; the global minimum is the cheapest
    and the minima are distinct."""
    certifiers = {s: Certifier(p) for s, p in problems.items()}
    for inst in cset.instances:
        p = problems[inst.scenario]
        width = np.tile(p.ub - p.lb, (p.N, 1))
        for m in inst.minima:
            assert np.all(m.x >= p.lb) and np.all(m.x <= p.ub), inst.id
            fresh = certifiers[inst.scenario].certify(inst.state, m.x, inst.alpha)
            stored = m.certificate
            assert fresh.kkt_residual <= KKT_TOL and fresh.second_order, (inst.id, fresh)
            assert fresh.active_lower == stored.active_lower, inst.id
            assert fresh.active_upper == stored.active_upper, inst.id
            assert fresh.cost == pytest.approx(stored.cost, rel=1e-12), inst.id
            if fresh.active:
                assert fresh.multiplier_min is not None
                assert fresh.multiplier_min > MULTIPLIER_FLOOR, inst.id
        costs = [m.certificate.cost for m in inst.minima]
        assert costs == sorted(costs) and inst.minima[0].is_global, inst.id
        assert sum(m.is_global for m in inst.minima) == 1, inst.id
        for i, a in enumerate(inst.minima):
            for b in inst.minima[i + 1 :]:
                assert np.max(np.abs(a.x - b.x) / width) > SAME_POINT_FRAC, inst.id


def test_feasible_perturbations_do_not_lower_the_certified_optimum(
    cset: CertifiedSet, problems: dict[str, Problem]
) -> None:
    """A check without derivatives: random feasible moves around each global minimum."""
    rng = np.random.default_rng(16)
    for inst in cset.instances[::4]:
        p = problems[inst.scenario]
        best = inst.best
        width = p.ub - p.lb
        for _ in range(20):
            trial = np.clip(best.x + rng.normal(size=best.x.shape) * PERTURBATION_FRAC * width,
                            p.lb, p.ub)  # fmt: skip
            cost = p.evaluate(inst.state, trial, inst.alpha)[0]
            assert cost >= best.certificate.cost * (1 - PERTURBATION_COST_REL), inst.id


def test_regenerating_instances_reproduces_them(
    cset: CertifiedSet, problems: dict[str, Problem]
) -> None:
    """Two instances drawn and certified again (closed loop, multi-start, polish)."""
    fresh = {i.id: i for i in certify_instances(_stored_plan(cset), only=set(REGENERATED))}
    assert set(fresh) == set(REGENERATED)
    stored = {i.id: i for i in cset.instances}
    for ident in REGENERATED:
        a, b = fresh[ident], stored[ident]
        assert np.allclose(a.state, b.state, rtol=0, atol=1e-9)
        assert a.alpha == pytest.approx(b.alpha, rel=1e-12)
        assert len(a.minima) == len(b.minima), ident
        p = problems[a.scenario]
        for ma, mb in zip(a.minima, b.minima, strict=True):
            assert ma.certificate.cost == pytest.approx(mb.certificate.cost, rel=1e-10)
            assert np.max(np.abs(ma.x - mb.x) / (p.ub - p.lb)) <= SAME_POINT_FRAC


def _stored_plan(cset: CertifiedSet) -> Plan:
    """The plan recorded in the file (lists back to tuples)."""
    doc = cset.document["plan"]
    fields = {k: tuple(tuple(v) if isinstance(v, list) else v for v in value)
              if isinstance(value, list) else value for k, value in doc.items()}  # fmt: skip
    return Plan(**fields)


def test_the_reference_closed_loop_reproduces(cset: CertifiedSet) -> None:
    ref = cset.closed_loops["paper"]
    summary, _, _ = run_case(
        CaseConfig(solver="ipopt", policy=logistic(ref["beta"]), scenario="paper")
    )
    assert summary["path_rms_m"] == pytest.approx(ref["path_rms_m"], rel=1e-9)
    assert summary["speed_mean"] == pytest.approx(ref["speed_mean"], rel=1e-9)


def test_an_edited_file_is_rejected(tmp_path: Path) -> None:
    doc = json.loads(DATA.read_text())
    doc["instances"][0]["minima"][0]["certificate"]["cost"] *= 0.5
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match="does not match its sha256"):
        load_set(edited)
    with pytest.raises(ConfigError, match="file not found"):
        load_set(tmp_path / "none.json")


def test_the_certificates_tell_a_minimum_from_a_near_miss_on_each_vehicle(
    cset: CertifiedSet, problems: dict[str, Problem]
) -> None:
    """In range-scaled, cost-relative units the KKT test separates each vehicle's certified
    minimum from the same point with one free input moved by 1e-7 of its range, whatever
    the vehicle's force scale (the supply ship's normalised thrusts, the Otter's newtons)."""
    for v in (n for n in NAMED_VEHICLES if n != "falcon"):
        scenario = f"vehicle-{v}"
        certifier = Certifier(problems[scenario])
        for inst in (i for i in cset.instances if i.scenario == scenario):
            best = inst.best
            free = sorted(set(range(best.x.size)) - set(best.certificate.active_lower)
                          - set(best.certificate.active_upper))  # fmt: skip
            assert free, inst.id
            assert certifier.certify(inst.state, best.x, inst.alpha).holds(), inst.id
            near = best.x.copy().ravel()
            width = np.tile(problems[scenario].ub - problems[scenario].lb, problems[scenario].N)
            near[free[0]] += 1e-7 * width[free[0]]
            missed = certifier.certify(inst.state, near.reshape(best.x.shape), inst.alpha)
            assert missed.kkt_residual > 10 * KKT_TOL, (inst.id, missed.kkt_residual)


def test_the_otters_rare_local_minima_are_recorded(cset: CertifiedSet) -> None:
    """The Otter's instances took their own, larger multi-start (and one instance its known
    start): the set records local minima beside the global one on the Otter, each reached
    from few starts, the global one from nearly all."""
    plan = _stored_plan(cset)
    counts = dict(plan.scenario_starts)
    otter = [i for i in cset.instances if i.scenario == "vehicle-otter"]
    assert counts["vehicle-otter"] > 10 * plan.random_starts
    for inst in otter:
        known = sum(k == inst.id for k, _, _ in plan.known_starts)
        assert inst.starts == 2 + counts["vehicle-otter"] + known * plan.random_starts, inst.id
        assert inst.best.starts >= 0.9 * inst.converged, inst.id
    several = [i for i in otter if len(i.minima) > 1]
    assert len(several) >= len(otter) // 2
    assert len(next(i for i in otter if i.id == KNOWN_LOCAL).minima) >= 2
    others = [i for i in cset.instances if i.scenario != "vehicle-otter"]
    assert all(i.starts == 2 + plan.random_starts for i in others)


def test_an_answer_at_a_recorded_local_minimum_is_judged_a_local_minimum(
    cset: CertifiedSet, problems: dict[str, Problem]
) -> None:
    """A converged solver's answer at the Otter's recorded non-global minimum passes as
    ``local 2``; judged against the global minimum alone, the same answer claims success
    off the optimum."""
    inst = next(i for i in cset.instances if i.id == KNOWN_LOCAL)
    p = problems[inst.scenario]
    tol = tolerances("converged")
    local = inst.minima[1]
    assert local.certificate.cost > 1.05 * inst.best.certificate.cost
    row = judge(p, inst, local.x, Status.SUCCESS, tol, 0.0)
    assert row["passed"] and row["matched"] == "local 2", row
    alone = dataclasses.replace(inst, minima=inst.minima[:1])
    row = judge(p, alone, local.x, Status.SUCCESS, tol, 0.0)
    assert not row["passed"] and row["kind"] == CLAIMS_SUCCESS, row
