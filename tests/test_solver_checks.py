"""Conformance and work-precision: every registered solver's verdict, deliberately wrong
plugins caught with the reason, the example plugin conforming, monotone precision sweeps
where the method guarantees it, and the report sections."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmarks.harness.suite import run_suite
from benchmarks.harness.suite_config import load_suite_config
from benchmarks.studies.certified_set import CertifiedSet, load_set
from benchmarks.studies.conformance import Candidate, check, select
from benchmarks.studies.contracts import CONTRACT_TOLERANCES
from benchmarks.studies.precision import summarise, sweep
from reports.render import render_report
from solvers.registry import CONTRACTS, REGISTRY

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = "examples/single_shooting.py:SingleShootingSolver"
WRONG = "tests.plugins.wrong_solvers"
PER_CLASS = 1
"""Instances per class in the every-solver test: 20 of the 80 (one of each scenario and
weighting, at the first sampling instant: the far starts, where the bounds are active and
the local minima are), to keep the test suite fast; ``make bench`` judges all 80."""


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=900)  # fmt: skip


@pytest.fixture(scope="module")
def cset() -> CertifiedSet:
    return load_set()


def test_every_contract_has_tolerances() -> None:
    assert set(CONTRACT_TOLERANCES) == set(CONTRACTS)
    assert {spec.contract for spec in REGISTRY.values()} <= set(CONTRACTS)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n, s in REGISTRY.items() if s.available()])
def test_every_registered_solver_conforms_or_is_declared_not_to(
    cset: CertifiedSet, name: str
) -> None:
    """The verdict agrees with the registry: conforms, or does not and says why (a declared
    solver that starts to conform fails here too: its declaration is then out of date)."""
    rows, loops, verdict = check(Candidate(name, {}), cset, per_class=PER_CLASS)
    assert len(rows) == 20 and len(loops) == 2
    declared = REGISTRY[name].nonconformance
    if declared and verdict.conforms:  # the subset may miss the declared instances
        verdict = check(Candidate(name, {}), cset)[2]
    if declared:
        assert not verdict.conforms, f"{name} conforms now: remove its declaration"
    else:
        assert verdict.conforms, verdict.line()


@pytest.mark.parametrize(
    ("plugin", "expected"),
    [
        ("PerturbedFirstInput", "20 of 20 instances: claims success where the answer is "
         "wrong (worst "),
        ("ClaimsWarmStart", "20 of 20 instances: claims success where the answer is wrong "
         "(worst "),
    ],
)  # fmt: skip
def test_a_wrong_plugin_fails_conformance_saying_why(plugin: str, expected: str) -> None:
    proc = cli("conformance", "--solver", f"{WRONG}:{plugin}", "--per-class", "1")
    assert proc.returncode == 1, proc.stderr
    verdict = [line for line in proc.stderr.splitlines() if line.startswith("verdict: ")]
    assert len(verdict) == 1 and "does not conform (contract converged)" in verdict[0]
    assert expected in verdict[0], verdict[0]
    assert "off the optimum: cost gap" in verdict[0]


def test_the_perturbed_first_input_is_measured() -> None:
    """The 1 % shift of the first surge thrust shows as a first-input error of 1e-2."""
    cset = load_set()
    rows, _, verdict = check(Candidate(f"{WRONG}:PerturbedFirstInput", {}), cset, per_class=1,
                             closed_loops=False)  # fmt: skip
    errors = pd.DataFrame(rows).first_input_err
    assert np.allclose(errors, 1e-2, rtol=1e-3), errors.describe()
    assert not verdict.conforms


def test_the_example_plugin_conforms_and_is_stored(tmp_path: Path) -> None:
    """The outside solver of examples/ through the whole certified set and both loops."""
    proc = cli("conformance", "--solver", EXAMPLE, "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert f"verdict: {EXAMPLE} conforms (contract converged)" in proc.stderr
    verdicts = pd.read_csv(tmp_path / "conformance_verdicts.csv")
    assert list(verdicts.solver) == [EXAMPLE] and bool(verdicts.conforms.iloc[0])
    assert verdicts.instances.iloc[0] == 80 and verdicts.accuracy.iloc[0] == "tol=1e-12"
    assert len(pd.read_csv(tmp_path / "conformance.csv")) == 80
    assert len(pd.read_csv(tmp_path / "conformance_loops.csv")) == 2


def test_the_barrier_sweep_is_monotone_in_gamma(cset: CertifiedSet) -> None:
    """On the central path the cost of the barrier minimiser rises with the barrier weight
    (for g1 < g2 the two optimality inequalities add up to f(U(g1)) <= f(U(g2))): per
    instance that stays on one minimum, the cost gap is non-decreasing in gamma."""
    instances = select(cset.instances, 1)
    rows = sweep("pmp", {"compiled": False}, cset, instances)
    assert rows.point.nunique() == 5
    checked = 0
    for _, g in rows.groupby("id"):
        g = g.sort_values("accuracy_value")
        if (g.status != "success").any() or g.minimum.nunique() > 1:
            continue
        gaps = g.cost_gap.to_numpy()
        assert np.all(np.diff(gaps) >= -1e-12 * np.maximum(np.abs(gaps[1:]), 1e-9)), g
        checked += 1
    assert checked >= 15
    summary = summarise(rows).sort_values("accuracy_value")
    assert np.all(np.diff(summary.cost_gap_median.to_numpy()) > 0)


def test_the_converged_sweep_ends_tighter_than_it_starts(cset: CertifiedSet) -> None:
    """No guarantee per instance for a tolerance knob; at the ends of the sweep the
    tightest setting's errors are no larger than the loosest's (IPOPT's tol)."""
    rows = sweep("ipopt", {}, cset, select(cset.instances, 1))
    summary = summarise(rows).sort_values("order")
    loose, tight = summary.iloc[0], summary.iloc[-1]
    assert tight.cost_gap_max <= loose.cost_gap_max
    assert tight.first_input_max <= loose.first_input_max
    assert (summary.not_success == 0).all()


def test_the_report_shows_conformance_and_precision(tmp_path: Path) -> None:
    config = tmp_path / "c.toml"
    config.write_text(f'solvers = ["ipopt", "{EXAMPLE}"]\nscenarios = ["paper"]\nsteps = 10\n'
                      'weights = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    run_suite(list(load_suite_config(config).cases), tmp_path, workers=1)
    assert cli("conformance", "--solver", f"ipopt,{WRONG}:ClaimsWarmStart", "--per-class", "1",
               "--out", str(tmp_path), "--no-fail").returncode == 0  # fmt: skip
    assert cli("precision", "--solvers", f"ipopt,{EXAMPLE}", "--per-class", "1", "--out",
               str(tmp_path)).returncode == 0  # fmt: skip
    md_path, _ = render_report(tmp_path)
    md = md_path.read_text()
    assert "## Solver checks: conformance and work-precision" in md
    assert f"| {WRONG}:ClaimsWarmStart | converged | does not conform: " in md
    assert "| ipopt | converged | conforms" in md
    assert "| ipopt | tol=1e-10 |" in md and f"| {EXAMPLE} | tol=1e-12 |" in md
    assert "figures/precision.png" in md
    assert "| ipopt | 1 | " in md and "| tol=1e-08 |" in md  # the speed table's setting
