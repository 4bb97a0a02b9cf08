"""The CI performance gate: the quick suite and the micro-benchmarks against a baseline.

Two kinds of figures, gated differently:

- deterministic figures of every quick-suite run (median iterations per step, failures,
  convergence time, path RMS, speed RMS, constraint margin) depend on the code, not on the
  machine: they are gated tightly and one-sidedly (getting better passes) against the
  values stored in the baseline;
- timings depend on the machine, so they are measured *paired*: the working tree and the
  baseline's commit (extracted from git into a temporary folder) each run a timing worker,
  and the two take turns pass by pass on this machine (:mod:`benchmarks.gate.perf_paired`);
  each figure's ratio, working tree over reference, may not exceed its own tolerance,
  found from A/A sessions (HEAD against itself) when the baseline was recorded. Without
  the reference commit (a shallow clone) the timings fall back to the stored ratios to a
  calibration workload (:func:`benchmarks.gate.timing.calibrate`), tolerance
  ``STORED_TOLERANCE``.

``--update-baseline --reason TEXT`` accepts HEAD's figures on purpose (a clean tree: the
commit becomes the reference).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import statistics
import sys
import tempfile
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.gate.mutations import apply_mutations
from benchmarks.gate.perf_paired import (
    DEFAULT_TOLERANCE,
    PASSES,
    Paired,
    Tree,
    Worker,
    WorkerPair,
    floor_for,
    gate_timings,
    noise_tolerances,
    reference_tree,
)
from benchmarks.gate.timing import calibrate, fastest_passes, gated_cases, micro_units
from benchmarks.harness.environment import ROOT, git_commit, machine, package_versions
from benchmarks.harness.io import atomic_write_text
from formulations.errors import ConfigError

BASELINE = ROOT / "benchmarks" / "baselines" / "perf.json"
STORED_TOLERANCE = 1.5
"""Timing tolerance against stored ratios (another machine, other load: coarse)."""
CONFIRMATIONS = 2
"""A stored-ratio timing outside its gate is measured again up to this many times and
its best value kept (a real slowdown is slow on every measurement)."""
NOISE_SESSIONS = 3
"""A/A sessions (HEAD's tree against itself) recorded with a baseline."""
DETERMINISTIC = ("iterations_median", "failures", "convergence_time_s", "path_rms_m",
                 "speed_rms", "constraint_margin")  # fmt: skip


@dataclass
class Gate:
    """One gated figure: current and baseline values, the allowed bound and the verdict."""

    name: str
    current: float | None
    baseline: float | None
    allowed: str
    ok: bool
    kind: str


def _num(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _deterministic_gate(name: str, fig: str, cur: float | None, base: float | None) -> Gate:
    if base is None and cur is None:
        return Gate(name, cur, base, "both undefined", True, "deterministic")
    if fig == "constraint_margin":
        bound = (base or 0.0) - 1e-6
        ok = cur is not None and cur >= bound
        return Gate(name, cur, base, f">= {bound:.6g}", ok, "deterministic")
    if base is None:  # e.g. never converged before: anything defined is no worse
        return Gate(name, cur, base, "any", True, "deterministic")
    bound = {
        "iterations_median": base * 1.05 + 0.5,
        "failures": base,
        "convergence_time_s": base + 1e-6,
    }.get(fig, base * (1 + 1e-3) + 1e-9)
    ok = cur is not None and cur <= bound
    return Gate(name, cur, base, f"<= {bound:.6g}", ok, "deterministic")


def measure_suite(cases: list[Any], calibration_scale: float, out: Path
                  ) -> tuple[dict[str, dict[str, float | None]], dict[str, float]]:  # fmt: skip
    """Run ``cases`` one at a time, each between two calibrations: (deterministic figures
    per run key, median over runs of each solver's median step time / calibration)."""
    from benchmarks.harness.suite import run_suite

    ratios: dict[str, list[float]] = {}
    deterministic: dict[str, dict[str, float | None]] = {}
    for case in cases:
        before = calibrate(repeats=3)
        # the run's worker applies the mutations too
        table = run_suite([case], out / "quick", workers=1, rerun=True,
                          worker_setup=apply_mutations)  # fmt: skip
        local = min(before, calibrate(repeats=3)) * calibration_scale
        row = table[table.key == case.label()].iloc[0]
        deterministic[case.label()] = {fig: _num(row[fig]) for fig in DETERMINISTIC}
        ratios.setdefault(case.solver_label(), []).append(float(row.solve_median_ms) / 1e3 / local)
    return deterministic, {f"suite:{k}": float(np.median(v)) for k, v in ratios.items()}


def measure_micro(nodes: list[str] | None, solvers: list[str] | None, calibration_scale: float
                  ) -> dict[str, float]:  # fmt: skip
    """Time the micro-benchmarks (all, or the named ones) in this process, round robin:
    fastest pass over the fastest calibration timed before and after."""
    units = [u for u in micro_units(solvers)
             if not nodes or u.name.removeprefix("micro:") in nodes]  # fmt: skip
    before = calibrate(repeats=3)
    figures = fastest_passes(list(units), PASSES)
    local = min(before, calibrate(repeats=3)) * calibration_scale
    return {name: value / local for name, value in figures.items()}


def measure(solvers: list[str] | None, micro: bool, calibration_scale: float,
            out: Path) -> dict[str, Any]:  # fmt: skip
    """Run the quick suite and the micro-benchmarks; return the figures to gate."""
    cases = gated_cases(solvers)
    deterministic, timing = measure_suite(cases, calibration_scale, out)
    if micro:
        timing.update(measure_micro(None, solvers, calibration_scale))
    return {"calibration_s": calibrate() * calibration_scale, "deterministic": deterministic,
            "timing": timing}  # fmt: skip


def remeasure(names: list[str], solvers: list[str] | None, calibration_scale: float,
              out: Path) -> dict[str, float]:  # fmt: skip
    """New timings of the named figures only (a suspected regression is measured again)."""
    labels = {n.removeprefix("suite:") for n in names if n.startswith("suite:")}
    nodes = [n.removeprefix("micro:") for n in names if n.startswith("micro:")]
    timing: dict[str, float] = {}
    if labels:
        cases = [c for c in gated_cases(solvers) if c.solver_label() in labels]
        timing.update(measure_suite(cases, calibration_scale, out)[1])
    if nodes:
        timing.update(measure_micro(nodes, solvers, calibration_scale))
    return timing


def compare_deterministic(current: dict[str, Any], baseline: dict[str, Any]) -> list[Gate]:
    gates = []
    base_deterministic = baseline.get("deterministic", {})
    for key, figs in sorted(current["deterministic"].items()):
        base = base_deterministic.get(key)
        if base is None:
            continue
        for fig in DETERMINISTIC:
            gates.append(_deterministic_gate(f"{key} {fig}", fig, figs.get(fig), base.get(fig)))
    return gates


def compare_stored(current: dict[str, Any], baseline: dict[str, Any]) -> list[Gate]:
    """Timing ratios to the calibration against the baseline's stored ones."""
    gates = []
    base_timing = baseline.get("timing", {})
    for name, ratio in sorted(current["timing"].items()):
        base_ratio = base_timing.get(name)
        if base_ratio is None:
            continue
        bound = base_ratio * STORED_TOLERANCE
        gates.append(Gate(f"{name} time / calibration", ratio, base_ratio, f"<= {bound:.4g}",
                          ratio <= bound, "timing"))  # fmt: skip
    return gates


def compare_paired(paired: Paired, tolerances: dict[str, float]) -> list[Gate]:
    """Per figure, the median ratio of the working tree's pass to the reference's, against
    its tolerance."""
    gates = []
    for name in sorted(paired.candidate):
        ratio = paired.ratio(name)
        if ratio is None:
            continue
        tol = tolerances.get(name, DEFAULT_TOLERANCE)
        cand = statistics.median(paired.candidate[name])
        ref = statistics.median(paired.reference[name])
        gates.append(Gate(f"{name} time / reference", ratio, 1.0,
                          f"<= {tol:.3f} (median pass {cand * 1e3:.4g} / {ref * 1e3:.4g} ms, "
                          f"{len(paired.candidate[name])} pairs)", ratio <= tol,
                          "timing"))  # fmt: skip
    return gates


def markdown(gates: list[Gate], mode: str, baseline: dict[str, Any]) -> str:
    def f(v: float | None) -> str:
        return "-" if v is None else f"{v:.6g}"

    lines = [
        "# Performance check", "",
        f"Baseline: commit {str(baseline.get('commit', '?'))[:12]} "
        f"({baseline.get('machine', {}).get('cpu', '?')}, {baseline.get('date', '?')}: "
        f"{baseline.get('reason', '')}).", "", mode, "",
        "Every gated figure: current, baseline and allowed values.", "",
        "| figure | kind | current | baseline | allowed | verdict |", "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for g in gates:
        verdict = "ok" if g.ok else "REGRESSION"
        lines.append(
            f"| {g.name} | {g.kind} | {f(g.current)} | {f(g.baseline)} | {g.allowed} | {verdict} |"
        )
    return "\n".join(lines) + "\n"


def write_baseline(current: dict[str, Any], reason: str, path: Path = BASELINE) -> None:
    record = {
        "reason": reason, "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "commit": git_commit(), "machine": machine(), "versions": package_versions(),
        "calibration_s": current["calibration_s"], "tolerance": STORED_TOLERANCE,
        "noise_ratios": current["noise_ratios"], "tolerances": current["tolerances"],
        "deterministic": current["deterministic"], "timing": current["timing"],
    }  # fmt: skip
    atomic_write_text(path, json.dumps(record, indent=2, sort_keys=True) + "\n")


def _progress(text: str) -> None:
    print(f"perf-check: {text}", file=sys.stderr, flush=True)


def working_tree() -> Tree:
    """This checkout, with the process's mutations (if any) passed on to its worker."""
    mutation = os.environ.get("MOMPC_PERF_MUTATION", "")
    return Tree(ROOT, "working", {"MOMPC_PERF_MUTATION": mutation} if mutation else {})


def record_noise(current: dict[str, Any], solvers: list[str] | None, micro: bool) -> None:
    """Time NOISE_SESSIONS A/A sessions of the working tree as the gate times (a figure
    deviating beyond its floor either way is timed again); store their statistics and the
    tolerances they give."""
    here = Tree(ROOT, "working")
    ratios: dict[str, list[float]] = {}
    for k in range(NOISE_SESSIONS):
        _progress(f"A/A session {k + 1}/{NOISE_SESSIONS}")
        with Worker(here, solvers, micro) as a, Worker(here, solvers, micro) as b:
            pair = WorkerPair(a, b)
            paired = gate_timings(pair, floor_for, _progress, two_sided=True)
        for name in pair.names:
            ratio = paired.ratio(name)
            if ratio is not None:
                ratios.setdefault(name, []).append(ratio)
    current["noise_ratios"] = ratios
    current["tolerances"] = noise_tolerances(ratios)


def _update(current: dict[str, Any], solvers: list[str] | None, micro: bool, reason: str,
            calibration_scale: float, work: Path, baseline_path: Path) -> int:  # fmt: skip
    if "+dirty" in git_commit():
        raise ConfigError("--update-baseline: commit the code first (the baseline's commit "
                          "becomes the timing reference)")  # fmt: skip
    # the stored ratios are a best case: measure every timing twice, keep the faster
    for name, value in remeasure(list(current["timing"]), solvers, calibration_scale,
                                 work).items():  # fmt: skip
        current["timing"][name] = min(current["timing"][name], value)
    record_noise(current, solvers, micro)
    write_baseline(current, reason, baseline_path)
    _progress(f"baseline written to {baseline_path}")
    return 0


def _stored_timings(current: dict[str, Any], baseline: dict[str, Any],
                    solvers: list[str] | None, calibration_scale: float,
                    work: Path) -> list[Gate]:  # fmt: skip
    gates = compare_stored(current, baseline)
    for _ in range(CONFIRMATIONS):  # noise passes on a second look; a regression stays
        suspects = [g.name.removesuffix(" time / calibration") for g in gates
                    if g.kind == "timing" and not g.ok]  # fmt: skip
        if not suspects:
            break
        _progress(f"measuring again: {', '.join(suspects)}")
        for name, value in remeasure(suspects, solvers, calibration_scale, work).items():
            current["timing"][name] = min(current["timing"][name], value)
        gates = compare_stored(current, baseline)
    return gates


def _paired_timings(tree: Path, baseline: dict[str, Any], solvers: list[str] | None,
                    micro: bool, work: Path) -> list[Gate]:  # fmt: skip
    """The timing gates of the working tree paired with the reference ``tree`` pass by
    pass, each within the baseline's recorded tolerance (raised to its floor); the paired
    figures are kept in ``work``/paired.json."""
    tolerances = {
        n: max(t, floor_for(n))  # a floor raised since the recording
        for n, t in baseline.get("tolerances", {}).items()
    }
    with (Worker(working_tree(), solvers, micro) as cand,
          Worker(Tree(tree, "reference"), solvers, micro) as ref):  # fmt: skip
        paired = gate_timings(WorkerPair(cand, ref),
                              lambda n: float(tolerances.get(n, DEFAULT_TOLERANCE)),
                              _progress)  # fmt: skip
    record = {"candidate": paired.candidate, "reference": paired.reference}
    atomic_write_text(work / "paired.json", json.dumps(record, indent=1))
    return compare_paired(paired, tolerances)


def perf_check(solvers: list[str] | None = None, micro: bool = True,
               update_baseline: bool = False, reason: str = "", out: Path | None = None,
               calibration_scale: float = 1.0, baseline_path: Path = BASELINE,
               reference: str | None = None) -> int:  # fmt: skip
    """Measure, compare with the baseline, print and write the table; 0 if nothing regressed.

    ``reference``: the commit whose tree the timings are paired with (default: the
    baseline's), or ``"stored"`` for the stored ratios.
    """
    mutations = apply_mutations()
    if mutations:
        _progress(f"mutations active: {', '.join(mutations)}")
    if update_baseline and not reason.strip():
        raise ConfigError("--update-baseline needs --reason TEXT (why the change is accepted)")
    if not update_baseline and not baseline_path.is_file():
        raise ConfigError(
            f"perf-check: no baseline at {baseline_path} (run with --update-baseline)"
        )
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        work = Path(tmp) if out is None else out
        work.mkdir(parents=True, exist_ok=True)
        if update_baseline:
            current = measure(solvers, micro, calibration_scale, work)
            return _update(current, solvers, micro, reason, calibration_scale, work,
                           baseline_path)  # fmt: skip
        baseline = json.loads(baseline_path.read_text())
        commit = reference or str(baseline.get("commit", "")).split("+", 1)[0]
        tree = None if commit == "stored" else stack.enter_context(reference_tree(commit))
        # the in-process micro-benchmarks are needed for the stored ratios only
        current = measure(solvers, micro and tree is None, calibration_scale, work)
        gates = compare_deterministic(current, baseline)
        if tree is None:
            mode = (f"Timings: ratios to the calibration workload against the stored "
                    f"ones, tolerance {STORED_TOLERANCE}x (no reference tree).")  # fmt: skip
            gates += _stored_timings(current, baseline, solvers, calibration_scale, work)
        else:
            mode = (f"Timings: paired with commit {commit[:12]}, its timing worker and the "
                    f"working tree's taking turns pass by pass on this machine; the median "
                    f"ratio working / reference of back-to-back passes, tolerance per figure "
                    f"from the baseline's recorded A/A noise.")  # fmt: skip
            gates += _paired_timings(tree, baseline, solvers, micro, work)
        table = markdown(gates, mode, baseline)
        atomic_write_text(work / "perf-check.md", table)
    print(table)
    bad = [g for g in gates if not g.ok]
    if bad:
        for g in bad:
            print(f"REGRESSION: {g.name}: {g.current:.6g} (allowed {g.allowed})"
                  if g.current is not None else f"REGRESSION: {g.name}: undefined",
                  file=sys.stderr)  # fmt: skip
        return 1
    _progress(f"{len(gates)} figures within their gates")
    return 0
