"""The performance gate catches real regressions and passes an unchanged tree.

The end-to-end checks run the real perf-check command in a subprocess, restricted to the
pmp solver to keep them short, with the timings paired against HEAD's tree (on a clean
clone: the very code under test); mutations are the real defects of
:mod:`benchmarks.gate.mutations`, injected through the environment. The statistics of the paired
gate are checked on their own with fixed samples.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import benchmarks.gate.mutations as mutations
from benchmarks.gate.perf_paired import (
    CAP,
    FLOOR,
    MICRO_FLOOR,
    Paired,
    gate_timings,
    noise_tolerances,
)
from benchmarks.gate.perf_power import power_markdown, rates

ROOT = Path(__file__).resolve().parents[1]


def perf_check(*args: str, mutation: str | None = None) -> subprocess.CompletedProcess[str]:
    env = os.environ.copy()
    env.pop("MOMPC_PERF_MUTATION", None)
    if mutation:
        env["MOMPC_PERF_MUTATION"] = mutation
    return subprocess.run([sys.executable, "-m", "benchmarks", "perf-check", "--solvers", "pmp",
                           *args], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=900)  # fmt: skip


def flagged(proc: subprocess.CompletedProcess[str]) -> list[str]:
    return [line for line in proc.stderr.splitlines() if line.startswith("REGRESSION")]


def test_unchanged_tree_passes() -> None:
    proc = perf_check("--reference", "HEAD")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "| verdict |" in proc.stdout
    assert "suite:pmp time / reference" in proc.stdout  # the timings were paired, not stored
    assert "micro:test_warm_solve[pmp] time / reference" in proc.stdout


def test_passes_with_a_slower_calibration_against_stored_ratios() -> None:
    proc = perf_check("--calibration-scale", "1.7", "--no-micro", "--reference", "stored")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "time / calibration" in proc.stdout


def test_slowdown_in_the_solve_path_fails_and_names_the_solver() -> None:
    proc = perf_check("--reference", "HEAD", mutation="slow:pmp")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    # the solver figures flagged are pmp's timings (the model's microsecond benchmarks,
    # which name no solver, are outside what the mutation touches)
    lines = [line for line in flagged(proc) if "suite:" in line or "[" in line]
    assert any("suite:pmp time" in line for line in lines), flagged(proc)
    assert all("pmp" in line and "time" in line for line in lines), flagged(proc)


def test_a_30_percent_slowdown_fails() -> None:
    proc = perf_check("--reference", "HEAD", "--no-micro", mutation="slow=1.3:pmp")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert any(line.startswith("REGRESSION: suite:pmp time") for line in flagged(proc))


@pytest.mark.parametrize(("mutation", "figure"), [
    ("coldstart:pmp", "iterations_median"),
    ("detune:pmp", "path_rms_m"),
])  # fmt: skip
def test_worse_numbers_fail_the_deterministic_gate(mutation: str, figure: str) -> None:
    proc = perf_check("--no-micro", "--reference", "stored", mutation=mutation)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert any(line.startswith("REGRESSION: pmp/") and figure in line
               for line in flagged(proc)), proc.stderr  # fmt: skip


def test_update_needs_a_reason() -> None:
    proc = perf_check("--update-baseline", "--no-micro")
    assert proc.returncode == 2
    assert (
        proc.stderr.strip().splitlines()[-1].startswith("error: --update-baseline needs --reason")
    )


def test_a_missing_reference_commit_falls_back_to_the_stored_ratios() -> None:
    proc = perf_check("--no-micro", "--reference", "0" * 40)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "not in this clone" in proc.stderr and "time / calibration" in proc.stdout


@pytest.mark.parametrize("spec", ["slow=1:pmp", "slow=x:pmp", "slow=inf:pmp", "fast=2:pmp",
                                  "slow=1.2:nope", "slow"])  # fmt: skip
def test_bad_mutations_are_refused_in_one_line(spec: str) -> None:
    proc = perf_check("--no-micro", mutation=spec)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.strip().startswith("error: MOMPC_PERF_MUTATION"), proc.stderr


class _Clock:
    """A fake ``time`` module: perf_counter advances 1 ms a call, or as a solve says."""

    def __init__(self) -> None:
        self.now = 0.0

    def perf_counter(self) -> float:
        self.now += 1e-3
        return self.now


def test_slow_factor_stretches_the_solve_to_f_times_its_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    clock = _Clock()
    monkeypatch.setattr(mutations, "time", clock)

    def solve(self: Any, xi0: Any, alpha: float, warm: Any = None) -> Any:
        clock.now += 1.0  # the solve takes one second
        return "result"

    start = clock.perf_counter()
    result: Any = mutations._slowed(1.25, solve)(None, None, 0.5)
    assert result == "result"
    assert 1.25 <= clock.now - start <= 1.26


def test_solvers_sharing_a_class_are_each_mutated() -> None:
    code = ("from benchmarks.gate.mutations import apply_mutations; "
            "print(apply_mutations('slow=1.5:pmp,coldstart:pmp-rt'))")  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "['slow=1.5:pmp', 'coldstart:pmp-rt']"


def test_noise_tolerance_is_the_worst_deviation_either_way_within_floor_and_cap() -> None:
    tol = noise_tolerances({"calm": [1.0, 1.01, 0.99], "mid": [1.02, 1.0 / 1.08, 1.0],
                            "wild": [1.0, 2.0, 1.0], "micro:calm": [1.0, 1.0, 1.0]})  # fmt: skip
    assert tol["calm"] == FLOOR and tol["micro:calm"] == MICRO_FLOOR
    assert tol["mid"] == pytest.approx(1.08)  # a reference slower by 8 % counts too
    assert tol["wild"] == CAP


class _Sides:
    """Two fake trees: the candidate's first pass of ``suite:a`` is slow, then it is not."""

    def __init__(self) -> None:
        self.names = ["suite:a", "suite:b"]
        self.calls: list[tuple[str, str]] = []

    def one_pass(self, side: str, names: list[str]) -> dict[str, float]:
        (name,) = names
        self.calls.append((side, name))
        first = sum(c == ("candidate", name) for c in self.calls) == 1
        return {name: 1.3 if (side, name, first) == ("candidate", "suite:a", True) else 1.0}


def test_a_figure_outside_its_tolerance_is_measured_again_and_passes_if_noise() -> None:
    sides = _Sides()
    paired = gate_timings(sides, lambda n: 1.1, lambda s: None, passes=1)
    # one pass of each figure, the first tree alternating, then second looks at suite:a
    # until the median of its pairs' ratios is back within the tolerance (1.3, 1, 1)
    assert sides.calls == [("candidate", "suite:a"), ("reference", "suite:a"),
                           ("reference", "suite:b"), ("candidate", "suite:b"),
                           ("candidate", "suite:a"), ("reference", "suite:a"),
                           ("candidate", "suite:a"), ("reference", "suite:a")]  # fmt: skip
    assert paired.ratio("suite:a") == pytest.approx(1.0)
    assert paired.ratio("suite:b") == pytest.approx(1.0)


def test_a_slowdown_stays_flagged_after_its_second_looks() -> None:
    class Slow(_Sides):
        def one_pass(self, side: str, names: list[str]) -> dict[str, float]:
            self.calls.append((side, names[0]))
            return {names[0]: 1.2 if side == "candidate" else 1.0}

    sides = Slow()
    paired = gate_timings(sides, lambda n: 1.1, lambda s: None, passes=2, confirmations=2)
    assert len(paired.candidate["suite:a"]) == 6 and len(paired.candidate["suite:b"]) == 6
    assert paired.ratio("suite:a") == pytest.approx(1.2)


def test_an_a_a_session_looks_again_at_a_figure_deviating_either_way() -> None:
    class Fast(_Sides):
        def one_pass(self, side: str, names: list[str]) -> dict[str, float]:
            self.calls.append((side, names[0]))
            return {names[0]: 0.8 if (side, names[0]) == ("candidate", "suite:b") else 1.0}

    one_sided = gate_timings(Fast(), lambda n: 1.1, lambda s: None, passes=1)
    assert len(one_sided.candidate["suite:b"]) == 1  # faster is no alarm for the gate
    two_sided = gate_timings(Fast(), lambda n: 1.1, lambda s: None, passes=1, two_sided=True)
    assert len(two_sided.candidate["suite:b"]) == 3  # an A/A session confirms it as noise
    assert len(two_sided.candidate["suite:a"]) == 1
    assert noise_tolerances({"suite:b": [two_sided.ratio("suite:b") or 0.0]}) == {
        "suite:b": pytest.approx(1.15)}  # fmt: skip


def test_power_rates_count_flagged_runs_per_factor() -> None:
    run = {"1": {"candidate": {"suite:a": [1.0]}, "flagged": []},
           "1.2": {"candidate": {"suite:a": [1.2]}, "flagged": ["suite:a"]}}  # fmt: skip
    record = {"factors": [1.0, 1.2], "runs": [run, {**run, "1.2": {**run["1.2"], "flagged": []}}],
              "tolerances": {"suite:a": 1.1}}  # fmt: skip
    table = rates(record)
    assert table["1"]["suite:a"] == 0.0 and table["1.2"]["suite:a"] == 0.5
    assert "| suite:a | 1.100 | 0% | 50% |" in power_markdown(record)


def test_power_study_runs_as_one_command(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "perf-check", "--power",
                           "--runs", "1", "--factors", "1.5", "--solvers", "pmp-rt", "--out",
                           str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    record = json.loads((tmp_path / "power.json").read_text())
    assert record["solvers"] == ["pmp-rt"] and len(record["runs"]) == 1
    assert "suite:pmp-rt" in record["runs"][0]["1.5"]["flagged"]  # +50 % is always caught
    assert (tmp_path / "power.md").read_text().startswith("# The performance gate's power")


@pytest.mark.parametrize("factors", ["1", "0.5,1.2", "x", "inf"])
def test_power_study_refuses_factors_not_above_one(factors: str) -> None:
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "perf-check", "--power",
                           "--factors", factors], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert proc.returncode == 2 and proc.stderr.strip().startswith("error: --factors:"), proc.stderr


def test_paired_ratio_needs_both_trees() -> None:
    paired = Paired(candidate={"x": [2.0, 1.5, 1.1]}, reference={"x": [1.0, 1.2, 1.0]})
    # the median of the pairs' ratios (2, 1.25, 1.1), each pair timed back to back
    assert paired.ratio("x") == pytest.approx(1.25) and paired.ratio("y") is None
