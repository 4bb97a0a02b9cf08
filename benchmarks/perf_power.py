"""The performance gate's power study: how often it catches a slowdown, how often it cries wolf.

``python -m benchmarks perf-check --power [--runs R] [--out DIR]`` repeats the gate's
paired timing procedure (:func:`benchmarks.perf_paired.gate_timings`, the baseline's
tolerances) ``R`` times on this tree against itself, with every gated solver slowed by
each factor of ``LEVELS`` in turn (``MOMPC_PERF_MUTATION=slow=F:SOLVER``), and without a
change (factor 1). Per factor it counts, per gated figure, the runs whose verdict was a
regression: the detection rate (factor > 1) and the false-alarm rate (factor 1). Writes
DIR/power.json (every sample) and DIR/power.md. Suite figures only: the micro-benchmarks
time the same solve paths.

Within a run the reference samples are shared by the factors (R C1 C1.1 ... C1.5, then
R C1.5 ... C1; a second look: one R for the suspects of every factor, then each factor's
C), so one run costs 2 + 2 * len(factors) samples plus at most CONFIRMATIONS *
(1 + len(factors)); each factor's verdicts follow the gate's rule: the fastest sample of
each side, tolerance per figure, up to CONFIRMATIONS second looks.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmarks.environment import ROOT
from benchmarks.io import atomic_write_text
from benchmarks.perf_paired import (
    CONFIRMATIONS,
    DEFAULT_TOLERANCE,
    Paired,
    Tree,
    make_sampler,
)
from benchmarks.perf_sample import gated_cases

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
    """One run of the study: per factor, the gate's samples after its confirmations."""
    sample = make_sampler(solvers, micro=False)
    reference = Tree(ROOT, "reference")
    shared_ref: dict[str, list[float]] = {}
    per_factor = {f: Paired() for f in factors}
    for order in (factors, factors[::-1]):
        progress("sample reference")
        for name, value in sample(reference, []).items():
            shared_ref.setdefault(name, []).append(value)
        for f in order:
            progress(f"sample x{f:g}")
            per_factor[f].add(per_factor[f].candidate, sample(slowed_tree(f, solvers), []))
    for paired in per_factor.values():
        paired.reference = {k: list(v) for k, v in shared_ref.items()}
    for _ in range(CONFIRMATIONS):  # the gate's second looks, one reference sample shared
        suspects = {f: [n for n in sorted(p.candidate)
                        if (r := p.ratio(n)) is not None and r > tolerance(n)]
                    for f, p in per_factor.items()}  # fmt: skip
        suspects = {f: names for f, names in suspects.items() if names}
        if not suspects:
            break
        union = sorted({n for names in suspects.values() for n in names})
        progress(f"measuring again {', '.join(union)}")
        again = sample(reference, union)
        for f, names in suspects.items():
            paired = per_factor[f]
            paired.add(paired.reference, {n: again[n] for n in names if n in again})
            progress(f"sample x{f:g} again")
            paired.add(paired.candidate, sample(slowed_tree(f, solvers), names))
    return per_factor


def power_study(baseline: dict[str, Any], out: Path, runs: int = RUNS,
                solvers: list[str] | None = None,
                progress: Callable[[str], None] = lambda s: None) -> dict[str, Any]:  # fmt: skip
    """Run the study; return and write its record (see the module docstring)."""
    gated = sorted({c.solver for c in gated_cases(solvers)})
    tolerances: dict[str, float] = baseline.get("tolerances", {})

    def tolerance(name: str) -> float:
        return float(tolerances.get(name, DEFAULT_TOLERANCE))

    factors = [1.0, *LEVELS]
    record: dict[str, Any] = {"solvers": gated, "factors": factors, "runs": [],
                              "tolerances": tolerances}  # fmt: skip
    for k in range(runs):

        def run_progress(text: str, k: int = k) -> None:
            progress(f"run {k + 1}/{runs}: {text}")

        result = one_run(gated, tolerance, factors, run_progress)
        record["runs"].append({
            f"{f:g}": {"candidate": p.candidate, "reference": p.reference,
                       "flagged": [n for n in sorted(p.candidate)
                                   if (r := p.ratio(n)) is not None and r > tolerance(n)]}
            for f, p in result.items()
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
