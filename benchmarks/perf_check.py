"""The CI performance gate: the quick suite and the micro-benchmarks against a baseline.

Two kinds of figures, gated differently:

- deterministic figures of every quick-suite run (median iterations per step, failures,
  convergence time, path RMS, speed RMS, constraint margin) depend on the code, not on the
  machine: they are gated tightly and one-sidedly (getting better passes);
- timings depend on the machine: each is divided by a calibration workload timed in the
  same process (CasADi calls and small dense factorisations, the solvers' own mix; for a
  micro-benchmark right before and after it), and the ratio may grow by at most
  ``TIMING_TOLERANCE`` over the baseline's. Micro-benchmarks count their fastest round,
  suite runs the median step of each run (then the median over runs).

``--update-baseline --reason TEXT`` accepts the current figures on purpose.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg.lapack as lapack

from benchmarks.cases import respell_label
from benchmarks.environment import ROOT, git_commit, machine, package_versions
from benchmarks.io import atomic_write_text
from benchmarks.mutations import apply_mutations
from formulations.errors import ConfigError

BASELINE = ROOT / "benchmarks" / "baselines" / "perf.json"
TIMING_TOLERANCE = 1.5
CONFIRMATIONS = 2
"""A timing outside its gate is measured again up to this many times and its best value
kept: on this 2-core machine single measurements spiked to 1.55x their baseline (once in
five unchanged runs), while a real slowdown is slow on every measurement."""
DETERMINISTIC = ("iterations_median", "failures", "convergence_time_s", "path_rms_m",
                 "speed_rms", "constraint_margin")  # fmt: skip


def calibrate(repeats: int = 7) -> float:
    """Fastest of ``repeats`` timings (s) of a fixed workload: 4000 calls of a CasADi
    function and 400 Cholesky solves of a 40 x 40 matrix, in Python loops like the
    solvers'. The minimum, like every timing of the gate: noise only ever adds time."""
    import casadi as ca

    x = ca.SX.sym("x", 7)
    expr = x
    for _ in range(20):
        expr = ca.sin(expr) * 1.01 + ca.cos(expr[::-1]) * 0.5
    f = ca.Function("calibration", [x], [expr])
    rng = np.random.default_rng(0)
    M = rng.normal(size=(40, 40))
    A = M @ M.T + 40 * np.eye(40)
    b = rng.normal(size=40)
    xv = np.linspace(0, 1, 7)
    times = []
    for _ in range(repeats):
        tic = time.perf_counter()
        for _ in range(4000):
            f(xv)
        for _ in range(400):
            c, _ = lapack.dpotrf(A)
            lapack.dpotrs(c, b)
        times.append(time.perf_counter() - tic)
    return min(times)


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
    from benchmarks.suite import run_suite

    ratios: dict[str, list[float]] = {}
    deterministic: dict[str, dict[str, float | None]] = {}
    for case in cases:
        before = calibrate(repeats=3)
        table = run_suite([case], out / "quick", workers=1, rerun=True)
        local = min(before, calibrate(repeats=3)) * calibration_scale
        row = table[table.key == case.label()].iloc[0]
        deterministic[case.label()] = {fig: _num(row[fig]) for fig in DETERMINISTIC}
        ratios.setdefault(case.solver_label(), []).append(float(row.solve_median_ms) / 1e3 / local)
    return deterministic, {f"suite:{k}": float(np.median(v)) for k, v in ratios.items()}


def measure_micro(nodes: list[str] | None, solvers: list[str] | None, calibration_scale: float,
                  out: Path) -> dict[str, float]:  # fmt: skip
    """Run the micro-benchmarks (all, or the given test names): fastest round divided by
    the calibration timed around each benchmark."""
    import pytest

    json_path = out / "micro.json"
    targets = [str(ROOT / "benchmarks" / "perf" / "test_micro.py")]
    if nodes:
        targets = [f"{targets[0]}::{n}" for n in nodes]
    env = os.environ.copy()
    if solvers is not None:
        os.environ["MOMPC_PERF_SOLVERS"] = ",".join(solvers)
    try:
        code = pytest.main([
            *targets, "-q", "-p", "no:cacheprovider", "-o", "addopts=", "--benchmark-only",
            f"--benchmark-json={json_path}", "-W", "ignore",
        ])  # fmt: skip
    finally:
        os.environ.clear()
        os.environ.update(env)
    if code != 0:
        raise RuntimeError(f"micro-benchmarks failed (pytest exit {int(code)})")
    timing = {}
    for bench in json.loads(json_path.read_text())["benchmarks"]:
        local = bench.get("extra_info", {}).get("calibration_s")
        timing[f"micro:{bench['name']}"] = bench["stats"]["min"] / (local * calibration_scale)
    return timing


def measure(solvers: list[str] | None, micro: bool, calibration_scale: float,
            out: Path) -> dict[str, Any]:  # fmt: skip
    """Run the quick suite and the micro-benchmarks; return the figures to gate."""
    cases = quick_cases(solvers)
    deterministic, timing = measure_suite(cases, calibration_scale, out)
    if micro:
        timing.update(measure_micro(None, solvers, calibration_scale, out))
    return {"calibration_s": calibrate() * calibration_scale, "deterministic": deterministic,
            "timing": timing}  # fmt: skip


def quick_cases(solvers: list[str] | None) -> list[Any]:
    from benchmarks.suite_config import load_suite_config

    return [c for c in load_suite_config("quick").cases if solvers is None or c.solver in solvers]


def remeasure(names: list[str], solvers: list[str] | None, calibration_scale: float,
              out: Path) -> dict[str, float]:  # fmt: skip
    """New timings of the named figures only (a suspected regression is measured again)."""
    labels = {n.removeprefix("suite:") for n in names if n.startswith("suite:")}
    nodes = [n.removeprefix("micro:") for n in names if n.startswith("micro:")]
    timing: dict[str, float] = {}
    if labels:
        cases = [c for c in quick_cases(solvers) if c.solver_label() in labels]
        timing.update(measure_suite(cases, calibration_scale, out)[1])
    if nodes:
        timing.update(measure_micro(nodes, solvers, calibration_scale, out))
    return timing


def _respell_figure(name: str) -> str:
    """A figure's name with its run key or solver label spelt as now."""
    if name.startswith("suite:"):
        return "suite:" + respell_label(name.removeprefix("suite:"))
    return name if name.startswith("micro:") else respell_label(name)


def _respelt(figures: dict[str, Any]) -> dict[str, Any]:
    """``figures`` keyed by labels spelt as now: a baseline recorded under the long option
    names (``sqp[qp_solver=daqp]``) gates the same runs (``sqp[qp=daqp]``)."""
    return {_respell_figure(k): v for k, v in figures.items()}


def compare(current: dict[str, Any], baseline: dict[str, Any]) -> list[Gate]:
    gates = []
    base_deterministic = _respelt(baseline.get("deterministic", {}))
    base_timing = _respelt(baseline.get("timing", {}))
    for key, figs in sorted(current["deterministic"].items()):
        base = base_deterministic.get(key)
        if base is None:
            continue
        for fig in DETERMINISTIC:
            gates.append(_deterministic_gate(f"{key} {fig}", fig, figs.get(fig), base.get(fig)))
    for name, ratio in sorted(current["timing"].items()):
        base_ratio = base_timing.get(name)
        if base_ratio is None:
            continue
        bound = base_ratio * TIMING_TOLERANCE
        gates.append(Gate(f"{name} time / calibration", ratio, base_ratio, f"<= {bound:.4g}",
                          ratio <= bound, "timing"))  # fmt: skip
    return gates


def markdown(gates: list[Gate], current: dict[str, Any], baseline: dict[str, Any]) -> str:
    def f(v: float | None) -> str:
        return "-" if v is None else f"{v:.6g}"

    lines = [
        "# Performance check", "",
        f"Calibration workload: {current['calibration_s'] * 1e3:.1f} ms now, "
        f"{baseline.get('calibration_s', math.nan) * 1e3:.1f} ms in the baseline "
        f"({baseline.get('machine', {}).get('cpu', '?')}, {baseline.get('date', '?')}: "
        f"{baseline.get('reason', '')}). Timings are gated as ratios to it, tolerance "
        f"{TIMING_TOLERANCE}x.", "",
        "Every gated figure: current, baseline and allowed values.", "",
        "| figure | kind | current | baseline | allowed | verdict |", "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for g in gates:
        verdict = "ok" if g.ok else "REGRESSION"
        lines.append(
            f"| {g.name} | {g.kind} | {f(g.current)} | {f(g.baseline)} | {g.allowed} | {verdict} |"
        )
    return "\n".join(lines) + "\n"


def write_baseline(current: dict[str, Any], reason: str) -> None:
    record = {
        "reason": reason, "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "commit": git_commit(), "machine": machine(), "versions": package_versions(),
        "calibration_s": current["calibration_s"], "tolerance": TIMING_TOLERANCE,
        "deterministic": current["deterministic"], "timing": current["timing"],
    }  # fmt: skip
    atomic_write_text(BASELINE, json.dumps(record, indent=2, sort_keys=True) + "\n")


def perf_check(solvers: list[str] | None = None, micro: bool = True,
               update_baseline: bool = False, reason: str = "", out: Path | None = None,
               calibration_scale: float = 1.0, baseline_path: Path = BASELINE) -> int:  # fmt: skip
    """Measure, compare with the baseline, print and write the table; 0 if nothing regressed."""
    mutations = apply_mutations()
    if mutations:
        print(f"perf-check: mutations active: {', '.join(mutations)}", file=sys.stderr)
    if update_baseline and not reason.strip():
        raise ConfigError("--update-baseline needs --reason TEXT (why the change is accepted)")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) if out is None else out
        work.mkdir(parents=True, exist_ok=True)
        current = measure(solvers, micro, calibration_scale, work)
        if update_baseline:
            # a baseline is a best case: measure every timing twice, keep the faster
            for name, value in remeasure(list(current["timing"]), solvers, calibration_scale,
                                         work).items():  # fmt: skip
                current["timing"][name] = min(current["timing"][name], value)
            write_baseline(current, reason)
            print(f"perf-check: baseline written to {baseline_path}", file=sys.stderr)
            return 0
        if not baseline_path.is_file():
            raise ConfigError(
                f"perf-check: no baseline at {baseline_path} (run with --update-baseline)"
            )
        baseline = json.loads(baseline_path.read_text())
        gates = compare(current, baseline)
        for _ in range(CONFIRMATIONS):  # noise passes on a second look; a regression stays
            suspects = [g.name.removesuffix(" time / calibration") for g in gates
                        if g.kind == "timing" and not g.ok]  # fmt: skip
            if not suspects:
                break
            print(f"perf-check: measuring again: {', '.join(suspects)}", file=sys.stderr)
            for name, value in remeasure(suspects, solvers, calibration_scale, work).items():
                current["timing"][name] = min(current["timing"][name], value)
            gates = compare(current, baseline)
        table = markdown(gates, current, baseline)
        atomic_write_text(work / "perf-check.md", table)
    print(table)
    bad = [g for g in gates if not g.ok]
    if bad:
        for g in bad:
            print(f"REGRESSION: {g.name}: {g.current} (allowed {g.allowed})", file=sys.stderr)
        return 1
    print(f"perf-check: {len(gates)} figures within their gates", file=sys.stderr)
    return 0
