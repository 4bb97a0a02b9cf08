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
from benchmarks.studies.certified_set import (
    CertifiedSet,
    Instance,
    content_hash,
    load_set,
    write_set,
)
from benchmarks.studies.conformance import Candidate, check, select
from benchmarks.studies.precision import summarise, sweep
from benchmarks.studies.solver_contracts import CONTRACT_TOLERANCES
from reports.render import render_report
from solvers.reference import SolverRef
from solvers.registry import CONTRACTS, REGISTRY

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = "examples/single_shooting.py:SingleShootingSolver"
EXAMPLE_LABEL = "single-shooting"
"""The name the example declares: its label in verdicts, tables and the report."""
WRONG = "tests.plugins.wrong_solvers"
PER_CLASS = 1
"""Instances per class in the every-solver test: one of each class of :func:`judged`, at
the first sampling instant (the far starts, where the bounds are active and the local
minima are), to keep the test suite fast; ``make bench-full`` judges them all."""
VEHICLE_WEIGHTING = "logistic 1"
"""The one weighting whose named-vehicle instances the tests judge (the Falcon's: all four),
so that the vehicles cost these tests about a minute; ``make bench-full`` judges every
class."""


def judged(inst: Instance) -> bool:
    """Whether the tests judge this instance of the shipped set."""
    return not inst.scenario.startswith("vehicle-") or inst.weighting == VEHICLE_WEIGHTING


CLASSES = len({i.klass for i in load_set().instances if judged(i)})
"""Instance classes (scenario / weighting) the tests judge."""


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=900)  # fmt: skip


@pytest.fixture(scope="module")
def set_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped set reduced to the :func:`judged` instances, as a certified-set file."""
    doc = dict(load_set().document)
    doc["instances"] = [i for i in doc["instances"] if not i["scenario"].startswith("vehicle-")
                        or i["weighting"] == VEHICLE_WEIGHTING]  # fmt: skip
    doc["sha256"] = content_hash(doc)
    path = tmp_path_factory.mktemp("set") / "certified.json"
    write_set(path, doc)
    return path


@pytest.fixture(scope="module")
def cset(set_file: Path) -> CertifiedSet:
    return load_set(set_file)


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
    rows, loops, verdict = check(Candidate(SolverRef(name)), cset, per_class=PER_CLASS)
    assert len(rows) == len({i.klass for i in cset.instances}) and len(loops) == 2
    declared = REGISTRY[name].nonconformance
    if declared and verdict.conforms:  # the subset may miss the declared instances
        verdict = check(Candidate(SolverRef(name)), cset)[2]
    if declared:
        assert not verdict.conforms, f"{name} conforms now: remove its declaration"
    else:
        assert verdict.conforms, verdict.line()


@pytest.mark.parametrize(
    ("plugin", "expected"),
    [
        ("PerturbedFirstInput", f"{CLASSES} of {CLASSES} instances: claims success where the "
         "answer is wrong (worst "),
        ("ClaimsWarmStart", f"{CLASSES} of {CLASSES} instances: claims success where the "
         "answer is wrong (worst "),
    ],
)  # fmt: skip
def test_a_wrong_plugin_fails_conformance_saying_why(set_file: Path, plugin: str,
                                                     expected: str) -> None:  # fmt: skip
    proc = cli("conformance", "--solver", f"{WRONG}:{plugin}", "--per-class", "1", "--set",
               str(set_file))  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    verdict = [line for line in proc.stderr.splitlines() if line.startswith("verdict: ")]
    assert len(verdict) == 1 and "does not conform (contract converged)" in verdict[0]
    assert expected in verdict[0], verdict[0]
    assert "off the optimum: cost gap" in verdict[0]


def test_the_perturbed_first_input_is_measured(set_file: Path) -> None:
    """The 1 % shift of the first surge thrust shows as a first-input error of 1e-2."""
    cset = load_set(set_file)
    wrong = Candidate(SolverRef(f"{WRONG}:PerturbedFirstInput"))
    rows, _, verdict = check(wrong, cset, per_class=1, closed_loops=False)
    errors = pd.DataFrame(rows).first_input_err
    assert np.allclose(errors, 1e-2, rtol=1e-3), errors.describe()
    assert not verdict.conforms


def test_the_example_plugin_conforms_and_is_stored(set_file: Path, tmp_path: Path) -> None:
    """The outside solver of examples/ through the tested certified set and both loops."""
    proc = cli("conformance", "--solver", EXAMPLE, "--set", str(set_file), "--out",
               str(tmp_path))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert f"verdict: {EXAMPLE_LABEL} conforms (contract converged)" in proc.stderr
    verdicts = pd.read_csv(tmp_path / "conformance_verdicts.csv")
    assert list(verdicts.solver) == [EXAMPLE_LABEL] and bool(verdicts.conforms.iloc[0])
    total = len(load_set(set_file).instances)
    assert verdicts.instances.iloc[0] == total and verdicts.accuracy.iloc[0] == "tol=1e-12"
    assert len(pd.read_csv(tmp_path / "conformance.csv")) == total
    assert len(pd.read_csv(tmp_path / "conformance_loops.csv")) == 2


def test_the_barrier_sweep_is_monotone_in_gamma(cset: CertifiedSet) -> None:
    """On the central path the cost of the barrier minimiser rises with the barrier weight
    (for g1 < g2 the two optimality inequalities add up to f(U(g1)) <= f(U(g2))): per
    instance that stays on one minimum, the cost gap is non-decreasing in gamma. On the
    paper's scenarios and the current's (12 instances: the uncompiled solver, one cold
    solve per instance and gamma, about a second each)."""
    instances = [i for i in select(cset.instances, 1)
                 if i.scenario in ("paper", "paper-ff", "current")]  # fmt: skip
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
    assert checked >= 9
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


def test_the_report_shows_conformance_and_precision(set_file: Path, tmp_path: Path) -> None:
    config = tmp_path / "c.toml"
    config.write_text(f'solvers = ["ipopt", "{EXAMPLE}"]\nscenarios = ["paper"]\nsteps = 10\n'
                      'policies = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    run_suite(list(load_suite_config(config).cases), tmp_path, workers=1)
    done = cli("conformance", "--solver", f"ipopt,{WRONG}:ClaimsWarmStart", "--per-class", "1",
               "--set", str(set_file), "--out", str(tmp_path), "--no-fail")  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert cli("precision", "--solvers", f"ipopt,{EXAMPLE}", "--per-class", "1", "--set",
               str(set_file), "--out", str(tmp_path)).returncode == 0  # fmt: skip
    md_path, _ = render_report(tmp_path)
    md = md_path.read_text()
    assert "## Solver checks: conformance and work-precision" in md
    assert "| claims-warm-start | converged | does not conform: " in md
    assert "| ipopt | converged | conforms" in md
    assert "| ipopt | tol=1e-10 |" in md and f"| {EXAMPLE_LABEL} | tol=1e-12 |" in md
    assert "figures/precision.png" in md
    assert "| ipopt | 1 | " in md and "| tol=1e-08 |" in md  # the speed table's setting
