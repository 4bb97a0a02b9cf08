"""The performance gate's power study: how often it catches a slowdown, how often it cries wolf.

``python -m benchmarks perf-check --power [--runs R] [--out DIR]`` repeats the gate's
paired timing procedure (:func:`benchmarks.gate.perf_paired.gate_timings`, the baseline's
tolerances) ``R`` times on this tree against itself, with every gated solver slowed by
each factor of ``LEVELS`` in turn (``MOMPC_PERF_MUTATION=slow=F:SOLVER``), and without a
change (factor 1). Per factor it counts, per gated figure, the runs whose verdict was a
regression: the detection rate (factor > 1) and the false-alarm rate (factor 1). Writes
DIR/power.json (every pass) and DIR/power.md. Suite figures only: the micro-benchmarks
time the same solve paths.

Each factor of a run is one call of the gate's own timing procedure (its passes of both
trees in turn, then its second looks for the suspects), a slowed worker against one
unchanged reference worker kept for the whole run; the factors' order rotates from run to
run, so that a drift of the machine's load over a run spreads evenly over them.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmarks.gate.perf_paired import (
    DEFAULT_TOLERANCE,
    Paired,
    Tree,
    Worker,
    WorkerPair,
    gate_timings,
)
from benchmarks.gate.timing import gated_cases
from benchmarks.harness.environment import ROOT
from benchmarks.harness.io import atomic_write_text

LEVELS = (1.1, 1.2, 1.3, 1.5)
RUNS = 10


def slowed_tree(factor: float, solvers: list[str]) -> Tree:
    """This tree with every one of ``solvers`` slowed ``factor`` times (1: unchanged)."""
    if factor == 1.0:
        return Tree(ROOT, "unchanged")
    spec = ",".join(f"slow={factor:g}:{s}" for s in solvers)
    return Tree(ROOT, f"slow {factor:g}", {"MOMPC_PERF_MUTATION": spec})


def one_run(solvers: list[str], tolerance: Callable[[str], float], factors: list[float],
            progress: Callable[[str], None]) -> dict[float, Paired]:  # fmt: skip
    """One run of the study: per factor, the gate's own paired timing (its passes, then
    its second looks) of this tree slowed by the factor against a worker of this tree
    unchanged, the factors in the given order."""
    per_factor = {}
    with Worker(Tree(ROOT, "reference"), solvers, micro=False) as reference:
        for f in factors:

            def factor_progress(text: str, f: float = f) -> None:
                progress(f"x{f:g}: {text}")

            with Worker(slowed_tree(f, solvers), solvers, micro=False) as candidate:
                per_factor[f] = gate_timings(WorkerPair(candidate, reference), tolerance,
                                             factor_progress)  # fmt: skip
    return per_factor


def power_study(baseline: dict[str, Any], out: Path, runs: int = RUNS,
                solvers: list[str] | None = None,
                progress: Callable[[str], None] = lambda s: None,
                levels: tuple[float, ...] = LEVELS) -> dict[str, Any]:  # fmt: skip
    """Run the study with the slowdown factors ``levels`` (each > 1) and the unchanged
    tree; return and write its record (see the module docstring)."""
    gated = sorted({c.solver for c in gated_cases(solvers)})
    tolerances: dict[str, float] = baseline.get("tolerances", {})

    def tolerance(name: str) -> float:
        return float(tolerances.get(name, DEFAULT_TOLERANCE))

    factors = [1.0, *levels]
    record: dict[str, Any] = {"solvers": gated, "factors": factors, "runs": [],
                              "tolerances": tolerances}  # fmt: skip
    for k in range(runs):
        order = factors[k % len(factors) :] + factors[: k % len(factors)]  # drift spread evenly

        def run_progress(text: str, k: int = k) -> None:
            progress(f"run {k + 1}/{runs}: {text}")

        result = one_run(gated, tolerance, order, run_progress)
        record["runs"].append({
            f"{f:g}": {"candidate": p.candidate, "reference": p.reference,
                       "flagged": [n for n in sorted(p.candidate)
                                   if (r := p.ratio(n)) is not None and r > tolerance(n)]}
            for f, p in sorted(result.items())
        })  # fmt: skip
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "power.json", json.dumps(record, indent=1))
    atomic_write_text(out / "power.md", power_markdown(record))
    return record


def rates(record: dict[str, Any]) -> dict[str, dict[str, float]]:
    """factor -> figure -> share of runs flagged (plus ``all``: the mean over figures)."""
    out: dict[str, dict[str, float]] = {}
    runs = record["runs"]
    for f in record["factors"]:
        key = f"{f:g}"
        figures = sorted({n for run in runs for n in run[key]["candidate"]})
        shares = {n: sum(n in run[key]["flagged"] for run in runs) / len(runs) for n in figures}
        shares["all"] = sum(shares.values()) / max(1, len(figures))
        out[key] = shares
    return out


def power_markdown(record: dict[str, Any]) -> str:
    table = rates(record)
    keys = list(table)
    figures = [n for n in table[keys[0]] if n != "all"]
    n = len(record["runs"])
    lines = [
        "# The performance gate's power", "",
        f"{n} runs of the gate's paired timing, this tree against itself, every gated solver "
        "slowed by the factor (1: unchanged). Share of runs whose verdict was a regression: "
        "at factor 1 the false-alarm rate, above it the detection rate.", "",
        "| figure | tolerance | " + " | ".join(f"x{k}" for k in keys) + " |",
        "|---|---|" + "---|" * len(keys),
    ]  # fmt: skip
    tolerances = record["tolerances"]
    for name in [*figures, "all"]:
        tol = f"{tolerances[name]:.3f}" if name in tolerances else "-"
        lines.append(f"| {name} | {tol} | " +
                     " | ".join(f"{table[k].get(name, 0.0):.0%}" for k in keys) + " |")  # fmt: skip
    return "\n".join(lines) + "\n"
