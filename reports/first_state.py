"""Whether the converged solvers found the same optimum at the study's first state.

At t = 0 every solver of a case (scenario, weighting, seed) solves the same open-loop
problem from the same measured state with the same alpha (a fixed weight, or the logistic
weight of that state); later states differ with the closed loops. The trace's first row
holds each solver's predicted objectives J1 and J2 of its returned inputs (recomputed on
the Euler rollout, docs/outputs.md), so its cost ``alpha J1 + (1 - alpha) J2`` compares
directly. A solver whose declared contract promises an optimum (``converged`` or
``barrier``, :mod:`benchmarks.studies.solver_contracts`) and whose first solve returned
``success`` counts; a real-time one (one iteration an instant) promises none and is left
out. Two of them with costs further apart than the contract allows (its ``allowed_gap``:
1e-6 relative, plus the barrier's bias for a barrier solver) stopped at different
stationary points of one problem. Where the study's folder holds the certified
multi-start at those states (``python -m benchmarks minima``,
:mod:`benchmarks.studies.first_minima`), each cost is matched to the certified minima
found; the report itself runs no solver.

Never names a solver: the contract comes from each solver's declaration.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.policies.kinds import PLAIN_POLICIES
from benchmarks.studies.first_minima import FIRST_MINIMA_CSV
from benchmarks.studies.solver_contracts import tolerances
from formulations.errors import ConfigError
from formulations.scenario import Scenario
from reports.common import declared, plural, reference_label, scenario_order
from solvers.registry import check_solver_name

Traces = Callable[[str], pd.DataFrame | None]
OPTIMUM_CONTRACTS = ("converged", "barrier")
"""The contracts whose solve promises an optimum (the others are not compared)."""
N_INPUTS = 4
"""Inputs per stage of a scenario that is not known (the Falcon's F_u, F_v, F_r, v_s): a
barrier's bias is counted per bound of each; a known scenario's is its ``nu``."""


def _contract(runs: pd.DataFrame) -> str:
    """The contract the runs' solver declares; where its name no longer resolves (a
    plugin gone from the path), ``real-time`` if it declared itself real-time, else
    ``converged``."""
    name = str(runs.solver.iloc[0]) if "solver" in runs else str(runs.solver_label.iloc[0])
    try:
        return check_solver_name(name).contract
    except ConfigError:
        return "real-time" if declared(runs, "solver_realtime") else "converged"


def _gamma(settings: Any) -> float:
    """The barrier weight in a run's stored settings (0 where there is none)."""
    if isinstance(settings, str):
        try:
            settings = json.loads(settings)
        except json.JSONDecodeError:
            return 0.0
    value = settings.get("gamma") if isinstance(settings, dict) else None
    return float(value) if isinstance(value, (int, float)) else 0.0


def first_costs(t: pd.DataFrame, traces: Traces) -> pd.DataFrame:
    """One row per fixed or logistic run whose first solve promised and claimed an optimum:
    scenario, weighting, seed, solver label, contract, alpha, cost at t = 0 and the
    barrier weight gamma."""
    rows = []
    plain = t[t.policy.isin(PLAIN_POLICIES) & (t.status != "error")]
    for label, g in plain.groupby("solver_label"):
        contract = _contract(g)
        if contract not in OPTIMUM_CONTRACTS:
            continue
        for r in g.itertuples():
            trace = traces(str(r.hash))
            if trace is None or trace.empty or "predicted_J1" not in trace:
                continue
            first = trace.iloc[0]
            cost = first.alpha * first.predicted_J1 + (1 - first.alpha) * first.predicted_J2
            if str(first.status) != "success" or not math.isfinite(cost):
                continue
            rows.append({"scenario": r.scenario, "weighting": r.weighting,
                         "seed": getattr(r, "seed", 0), "solver_label": str(label),
                         "contract": contract, "alpha": float(first.alpha), "cost": float(cost),
                         "gamma": _gamma(getattr(r, "solver_settings", None))})  # fmt: skip
    return pd.DataFrame(rows, columns=["scenario", "weighting", "seed", "solver_label",
                                       "contract", "alpha", "cost", "gamma"])  # fmt: skip


def disagreements(t: pd.DataFrame, traces: Traces, scenarios: dict[str, Scenario]
                  ) -> list[dict[str, Any]]:  # fmt: skip
    """Per case where the converged solvers' first costs differ by more than a contract
    allows: scenario, weighting, the cheapest solver(s) and their cost, and the others
    above it (label, relative excess), largest first, and ``each`` solver's (cost,
    allowed gap); cases in the study's order."""
    costs = first_costs(t, traces)
    out = []
    order = {s: i for i, s in enumerate(scenario_order(t.scenario))}
    for (scenario, weighting, _), g in costs.groupby(["scenario", "weighting", "seed"]):
        if g.solver_label.nunique() < 2:
            continue
        low = float(g.cost.min())
        sc = scenarios.get(str(scenario))
        bounds = sc.horizon * sc.nu if sc else N_INPUTS
        above: list[tuple[str, float]] = []
        each: dict[str, tuple[float, float]] = {}
        for label, contract, cost, gamma in zip(g.solver_label, g.contract, g.cost, g.gamma,
                                                strict=True):  # fmt: skip
            allowed = tolerances(str(contract)).allowed_gap(low, bounds, float(gamma))
            each[str(label)] = (float(cost), allowed)
            if float(cost) - low > allowed:
                above.append((str(label), (float(cost) - low) / max(abs(low), 1.0)))
        if above:
            lowest = sorted(set(g.solver_label) - {a for a, _ in above})
            out.append({"scenario": str(scenario), "weighting": str(weighting), "cost": low,
                        "lowest": lowest, "above": sorted(above, key=lambda a: -a[1]),
                        "each": each, "order": order.get(str(scenario), len(order))})  # fmt: skip
    return sorted(out, key=lambda d: (d["order"], d["weighting"]))


def below_reference(t: pd.DataFrame, traces: Traces, scenarios: dict[str, Scenario]
                    ) -> set[str]:  # fmt: skip
    """The solvers that at some first state reached a lower cost than the reference's,
    beyond their contract's tolerance, and at none a higher one: where the reference stopped
    at a worse local minimum, they found a better one (so their closed loops differ from
    the reference's for a reason that is not theirs)."""
    ref = reference_label(t)
    lower: set[str] = set()
    higher: set[str] = set()
    for d in disagreements(t, traces, scenarios):
        if ref not in d["each"]:
            continue
        ref_cost = d["each"][ref][0]
        for label, (cost, allowed) in d["each"].items():
            if label != ref and ref_cost - cost > allowed:
                lower.add(label)
            elif label != ref and cost - ref_cost > allowed:
                higher.add(label)
    return lower - higher


def stored_minima(root: Path | None) -> dict[tuple[str, str], list[float]]:
    """Per (scenario, weighting), the costs of the certified minima the multi-start found at
    the first state (``python -m benchmarks minima``), cheapest first; empty without its
    file in ``root``."""
    path = root / FIRST_MINIMA_CSV if root is not None else None
    if path is None or not path.is_file():
        return {}
    found = pd.read_csv(path)
    found = found[found.cost.notna()].sort_values("minimum")
    return {(str(s), str(w)): [float(c) for c in g.cost]
            for (s, w), g in found.groupby(["scenario", "weighting"])}  # fmt: skip


def _where(cost: float, allowed: float, minima: list[float]) -> str:
    """Which of the certified ``minima`` (cheapest first) a first cost is, in words."""
    for k, m in enumerate(minima):
        if abs(cost - m) <= allowed:
            return "at the cheapest" if k == 0 else f"at the {_ordinal(k + 1)} cheapest"
    if cost < minima[0] - allowed:
        return "below all of them (a point the starts did not reach, not certified)"
    return "at none of them"


def _ordinal(n: int) -> str:
    return {2: "2nd", 3: "3rd"}.get(n, f"{n}th")


def _certified_text(d: dict[str, Any], minima: list[float]) -> str:
    """``; the multi-start found 6 certified minima, ipopt and pmp at the cheapest, ...``."""
    groups: dict[str, list[str]] = {}
    for label, (cost, allowed) in sorted(d["each"].items()):
        groups.setdefault(_where(cost, allowed, minima), []).append(label)
    where = ", ".join(f"{' and '.join(labels)} {text}" for text, labels in groups.items())
    found = plural(len(minima), "certified minimum", "certified minima")
    return f"; the multi-start found {found}, {where}"


def disagreement_answer(t: pd.DataFrame, traces: Traces, scenarios: dict[str, Scenario],
                        root: Path | None = None) -> str:  # fmt: skip
    """The report's sentence on the first states: where converged solvers stopped at
    different costs, which and by how much, and, where ``root`` holds the multi-start at
    those states (:func:`stored_minima`), which certified minimum each reached; else that
    they agree (and on how many cases); "" when no case had two such solvers."""
    costs = first_costs(t, traces)
    cases = costs.groupby(["scenario", "weighting", "seed"]).solver_label.nunique()
    compared = int((cases >= 2).sum())
    if not compared:
        return ""
    found = disagreements(t, traces, scenarios)
    if not found:
        cases_text = f"each of the {compared} cases" if compared > 1 else "the one case"
        return (f"At the first state (t = 0) of {cases_text} with two or more "
                "solvers that promise an optimum, they reached the same cost (within their "
                "contracts' tolerance: 1e-6 relative, plus a barrier's bias).")  # fmt: skip
    minima = stored_minima(root)
    parts = []
    for d in found[:4]:
        others = ", ".join(f"{label} {gap:.1e} higher" for label, gap in d["above"])
        known = minima.get((d["scenario"], d["weighting"]))
        parts.append(f"on {d['scenario']} ({d['weighting']}) {', '.join(d['lowest'])} reached "
                     f"cost {d['cost']:.6g}, {others} (relative)"
                     + (_certified_text(d, known) if known else ""))  # fmt: skip
    more = f"; and {len(found) - 4} more cases" if len(found) > 4 else ""
    checked = all((d["scenario"], d["weighting"]) in minima for d in found)
    return (f"At the first state (t = 0), converged solvers disagree in {len(found)} of "
            f"{compared} cases: " + "; ".join(parts) + more + ". Each "
            "solve returned success on the same problem from the same state: they stopped "
            "at different local minima (the cheaper the better answer), and the closed "
            "loops differ from there on, which their path-RMS gap to the reference "
            "includes. "
            + ("The minima are the certified multi-start's at these states (`python -m "
               "benchmarks minima`: the certified set's starts and certificates)."
               if checked else
               "Not certified here: `python -m benchmarks minima --out DIR` runs the "
               "certified set's multi-start at these states, and the report then names "
               "each solver's minimum."))  # fmt: skip
