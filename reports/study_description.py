"""The report's description of the study, generated from the runs themselves: what was
compared, the problem in brief, and the answer to "which weighting?".

Every number is computed here from the stored runs; the templates only render.
"""

from __future__ import annotations

from dataclasses import fields

import pandas as pd

from benchmarks.harness.outcome import NO_SCORES
from benchmarks.harness.scores import input_labels
from benchmarks.policies.kinds import POLICIES, SOLVING_POLICIES
from formulations.named_vehicles import NAMED_VEHICLES
from formulations.scenario import Scenario
from formulations.vehicle import Vehicle, VehicleParams, n_inputs
from formulations.vehicle_identity import CUSTOM, vehicle_name
from reports.answer_scope import no_reference_text, weighting_scenarios
from reports.common import (
    PAPER_SCENARIOS,
    family_of,
    noun,
    plural,
    reference_label,
    role,
    run_success,
    scenario_order,
    study_median_ms,
)
from solvers.plugins import is_plugin

POLICY_ORDER = {kind: i for i, kind in enumerate(POLICIES)}
"""The order in which the study's weightings are listed (the policy registry's)."""


def weighting_list(t: pd.DataFrame) -> list[str]:
    """The study's weightings: fixed, logistic, then the weight policies, by value."""
    order = t.assign(kind=t.policy.map(POLICY_ORDER).fillna(len(POLICY_ORDER)))
    ordered = order.sort_values(["kind", "alpha", "beta", "weighting"], kind="stable")
    return list(dict.fromkeys(ordered.weighting))


def _durations(t: pd.DataFrame, scenarios: dict[str, Scenario]) -> str:
    """``20 s (200 steps of 0.1 s)`` for the runs' lengths (all of them if they differ)."""
    parts = []
    for name in scenario_order(t.scenario):
        sc = scenarios.get(name)
        steps = sorted({int(s) for s in t[t.scenario == name].steps.dropna()})
        if sc is None or not steps:
            continue
        parts += [f"{n * sc.dt:g} s ({n} steps of {sc.dt:g} s)" for n in steps]
    unique = list(dict.fromkeys(parts))
    return " or ".join(unique) if unique else "-"


def _horizons(t: pd.DataFrame, scenarios: dict[str, Scenario]) -> str:
    values = sorted({scenarios[s].horizon for s in t.scenario.unique() if s in scenarios})
    return ", ".join(str(v) for v in values) or "-"


def _standing(t: pd.DataFrame) -> int:
    """How many of the nominal runs ``t`` are deadline runs whose deadline never acted."""
    return int(t.deadline_ms.notna().sum()) if "deadline_ms" in t else 0


def _deadline_text(t: pd.DataFrame) -> str:
    """:func:`_standing` in words ("" for none)."""
    n = _standing(t)
    return f"{n} of them from the deadline study, whose deadline never acted" if n else ""


def _deadline_runs_text(t: pd.DataFrame, deadline_runs: int, acted: int) -> str:
    """Where the ``deadline_runs`` runs in deadline mode went: the real-time section has
    them all; some stand among the nominal runs ``t``, some repeat a case that ran free
    too, and ``acted`` are there only, their deadline having acted."""
    standing = _standing(t)
    repeats = deadline_runs - standing - acted
    parts = [f"those {standing}"] if standing else []
    if repeats > 0:
        parts.append(f"{repeats} that repeat cases run without a deadline too")
    if acted:
        parts.append(f"{acted} whose deadline acted")
    return "all in the real-time section" + (f": {', '.join(parts)}" if parts else "")


def solver_kinds(t: pd.DataFrame, solvers: list[str]) -> str:
    """How the solvers ``solvers`` (labels) divide: "7 registered and their QP-backend
    variants, and 1 plugin; " ("" when every label is a registered solver of its own): a
    plugin (a ``solver`` named ``where:Class``) counts apart from the registered."""
    if "solver" not in t:
        return ""
    plugin_rows = t.solver.astype(str).map(is_plugin)
    registered = t.solver[~plugin_rows].nunique()
    registered_labels = t.solver_label[~plugin_rows].nunique()
    plugin_labels = t.solver_label[plugin_rows].nunique()
    if registered_labels == len(solvers) and registered_labels == registered:
        return ""
    own = f"{registered} registered" if registered else ""
    if registered_labels > registered:
        own += " and their QP-backend variants" + ("," if plugin_labels else "")
    plugins = plural(plugin_labels, "plugin") if plugin_labels else ""
    return (f"{own} and {plugins}" if own and plugins else own or plugins) + "; "


def weighting_glosses(t: pd.DataFrame) -> str:
    """What each weight policy of the study is, as the policy declares it
    (:attr:`benchmarks.policies.kinds.PolicyKind.gloss`), in one sentence; "" without."""
    kinds = [k for k in POLICIES if k in set(t.policy)]
    glosses = [POLICIES[k].gloss for k in kinds if POLICIES[k].gloss]
    return f"The weightings' labels: {'; '.join(glosses)}." if glosses else ""


def _solver_names(labels: list[str], t: pd.DataFrame) -> str:
    """``ipopt (interior-point), pmp (barrier-pmp) and sqp (sqp)``: the labels with the
    family each declares."""
    families = {str(k): family_of(g) for k, g in t.groupby("solver_label")}
    named = [f"{x} ({families[x]})" if families.get(x) else x for x in labels]
    return ", ".join(named[:-1]) + f" and {named[-1]}" if len(named) > 1 else named[0]


def _which_solvers(solvers: list[str], t: pd.DataFrame) -> str:
    """``one solver of each family`` where ``solvers`` are that (their declared families
    distinct and every family of the study's), else ``fewer solvers``."""
    families = {str(k): family_of(g) for k, g in t.groupby("solver_label")}
    theirs = [families.get(s, "") for s in solvers]
    if all(theirs) and len(set(theirs)) == len(theirs) == len(set(families.values())):
        return "one solver of each family"
    return "fewer solvers"


def weighting_coverage(t: pd.DataFrame) -> str:
    """Which weightings ran for which solvers, with the runs each group makes, where not
    every solver ran every weighting ("" where they did): the weightings of one solver set
    together, and why a group of weight policies that decide an instant by several solves
    ran for fewer solvers (each solver's family as it declares it)."""
    every = sorted(set(t.solver_label))
    groups: dict[tuple[str, ...], list[str]] = {}
    for w in weighting_list(t):
        groups.setdefault(tuple(sorted(set(t[t.weighting == w].solver_label))), []).append(w)
    if len(groups) == 1 and next(iter(groups)) == tuple(every):
        return ""
    parts = []
    for solvers, ws in sorted(groups.items(), key=lambda g: -len(g[0])):
        runs = int(t.weighting.isin(ws).sum())
        kinds = set(t[t.weighting.isin(ws)].policy)
        who = ("every solver" if list(solvers) == every
               else f"{_solver_names(list(solvers), t)} only")  # fmt: skip
        why = ""
        if list(solvers) != every and all(POLICIES[k].solving for k in kinds if k in POLICIES):
            why = (", weight policies that decide each instant by several solves, run for "
                   + _which_solvers(list(solvers), t))  # fmt: skip
        parts.append(f"{', '.join(ws)} for {who}{why}: {plural(runs, 'run')}")
    return "; ".join(parts)


def what_was_compared(t: pd.DataFrame, mc: pd.DataFrame, scenarios: dict[str, Scenario],
                      deadline_runs: int = 0, acted: int = 0) -> str:  # fmt: skip
    """One paragraph: the solvers (peers, reference), scenarios, weightings, run length and
    horizon, and the number of runs (``deadline_runs`` nominal runs in deadline mode, some
    of which may stand in ``t`` for cases without a free run; ``acted`` of those could
    not, their deadline having acted), all read from the stored runs (``scenarios`` as the
    store kept them)."""
    solvers = sorted(t.solver_label.unique())
    by_role = {lbl: role(g) for lbl, g in t.groupby("solver_label")}
    peers = [s for s in solvers if by_role[s] in ("peer", "reference")]
    ref = reference_label(t)
    names = scenario_order(t.scenario)
    paper = [s for s in names if s in PAPER_SCENARIOS]
    others = [s for s in names if s not in PAPER_SCENARIOS]
    weightings = weighting_list(t)
    variants = solver_kinds(t, solvers)
    text = (f"{plural(len(solvers), 'solver')} ({variants}{plural(len(peers), 'peer')}"
            + (f", the reference {ref} among them" if ref else "") + ") in closed loop "
            "against a simulated "
            f"plant: {plural(len(t), 'nominal run')}"
            + (f" (the weightings: {coverage})" if (coverage := weighting_coverage(t)) else "")
            + (f" ({_deadline_text(t)})" if _deadline_text(t) else "")
            + (f", {plural(deadline_runs, 'run')} in deadline mode"
               f" ({_deadline_runs_text(t, deadline_runs, acted)})" if deadline_runs else "")
            + (f" and {plural(len(mc), 'Monte-Carlo run')}" if len(mc) else "") + ". "
            + (f"The paper's {noun(len(paper), 'scenario')} {', '.join(paper)}"
               if paper else ("Scenarios " if len(others) > 1 else "Scenario "))
            + (f" and {len(others)} beyond the paper ({', '.join(others)})" if others and paper
               else (", ".join(others) if others else ""))
            + ("" if coverage else f"; weightings {', '.join(weightings)}")
            + f"; runs of {_durations(t, scenarios)}, "
            f"horizon N = {_horizons(t, scenarios)}.")  # fmt: skip
    return text


def _bounds_text(sc: Scenario) -> str:
    parts = []
    for _, label, lo, hi in input_labels(sc):  # "F_u (N)" -> "F_u in [lo, hi] N"
        name, unit = label[:-1].split(" (", 1)
        parts.append(f"{name} in [{lo:g}, {hi:g}]" + ("" if unit == "1" else f" {unit}"))
    return ", ".join(parts)


def _penalty_text(sc: Scenario) -> str:
    return ("|w|^2_R as printed" if sc.input_penalty == "absolute"
            else "the deviation from the feed-forward input")  # fmt: skip


def _changed(vehicle: Vehicle) -> str:
    """The coefficients that differ from the Falcon's, ``m 139.2, I_z 15.72``; "" if none
    (a matrix vehicle: ``matrix model, inputs ...``)."""
    if not isinstance(vehicle, VehicleParams):
        return f"matrix model, inputs {', '.join(vehicle.inputs)}"
    falcon = VehicleParams()
    return ", ".join(f"{f.name} {getattr(vehicle, f.name):g}" for f in fields(vehicle)
                     if getattr(vehicle, f.name) != getattr(falcon, f.name))  # fmt: skip


def describe_vehicle(vehicle: Vehicle) -> str:
    """The vehicle as its coefficients say: a named vehicle by its name and source
    (``the named vehicle falcon (Saab SeaEye Falcon ROV)``), a scenario's own diagonal
    model by what differs from the Falcon's, a scenario's own matrix model by its
    inputs (``a matrix-model vehicle with 2 inputs (F_1, F_2)``)."""
    name = vehicle_name(vehicle)
    if name != CUSTOM:
        named = NAMED_VEHICLES[name]
        inputs = "" if isinstance(vehicle, VehicleParams) else f", {n_inputs(vehicle)} inputs"
        return f"the named vehicle {name} ({named.source.split(',')[0]}{inputs})"
    if not isinstance(vehicle, VehicleParams):
        return (f"a matrix-model vehicle with {n_inputs(vehicle)} inputs "
                f"({', '.join(vehicle.inputs)}), the scenario's own")  # fmt: skip
    return (f"a vehicle of the scenario's own coefficients ({_changed(vehicle)}; the "
            "Falcon's otherwise)")  # fmt: skip


def _vehicle_text(sc: Scenario) -> str:
    """The scenario's vehicle as its resolved scenario has it (SI units, docs/problem.md),
    and the simulated plant's where it differs."""
    text = f"; the vehicle: {describe_vehicle(sc.vehicle)}"
    if sc.plant_vehicle != sc.vehicle:
        text += f"; the simulated plant's: {describe_vehicle(sc.plant_vehicle)}"
    return text


def _plant_text(sc: Scenario) -> str:
    """What only the simulated plant has (current, measurement noise, thrust saturation,
    the controller's current estimate), "" if nothing."""
    p, parts = sc.plant, []
    if any(p.current):
        turn = f", turning at {p.current_turn_rate:g} rad/s" if p.current_turn_rate else ""
        parts.append(f"an ocean current of ({p.current[0]:g}, {p.current[1]:g}) m/s{turn} in "
                     "the plant only")  # fmt: skip
    if any(p.noise_std):
        parts.append("measurement noise (std " + ", ".join(f"{v:g}" for v in p.noise_std[:6])
                     + " on x, y, psi, u, v, r)")  # fmt: skip
    if p.thrust_limit is not None:
        parts.append(f"the plant's thrusters saturating at {p.thrust_limit:g} N")
    if sc.estimate_current:
        parts.append("the controller estimating the current from its measurements")
    return f"; {'; '.join(parts)}" if parts else ""


def problem_brief(t: pd.DataFrame, scenarios: dict[str, Scenario]) -> list[str]:
    """Paragraphs on the problem as the stored runs posed it: per scenario its path, start,
    duration, horizon, bounds and input penalty; then the objectives and the weightings."""
    lines = []
    for name in scenario_order(t.scenario):
        sc = scenarios.get(name)
        if sc is None:
            lines.append(f"Scenario {name}: its resolved scenario is not in the store.")
            continue
        x0 = ", ".join(f"{v:g}" for v in sc.initial_state[:3])
        duration = _durations(t[t.scenario == name], scenarios)
        lines.append(
            f"Scenario {name}: the {sc.path.describe()}, from (x, y, psi) = ({x0}), for "
            f"{duration}; horizon N = {sc.horizon} Euler stages of {sc.dt:g} s; inputs "
            f"{_bounds_text(sc)}; input penalty {_penalty_text(sc)}; desired surge "
            f"{sc.surge_ref:g} m/s{_vehicle_text(sc)}{_plant_text(sc)}."
        )
    weightings = weighting_list(t)
    lines.append(
        "The controller minimises alpha J1 + "
        "(1 - alpha) J2: J1 penalises the distance to the zero-path-error manifold (path "
        "convergence), J2 the distance to a reference moving at the desired surge (speed "
        f"assignment); alpha per run: {', '.join(weightings)} (fixed alpha, or the paper's "
        "logistic weight of the path error with slope beta, or a weight policy). Scores come "
        "from the simulated plant (RK4), never from the controller's predictions."
    )
    return lines


SURGE_RESOLUTION = 0.01
"""Mean surges within this share of u_r of the closest to u_r hold it as closely: of those,
the trade-off names the one closest to the path (and says the resolution)."""
RECOMMEND_SURGE_SHARE = 0.5
"""The answer to "which weighting?" recommends only weightings whose mean surge over the
second half is at least this share of u_r: below it the speed-assignment objective is
lost, whatever the path error (such runs can still be a success, which asks only that
the vehicle moves along the path)."""


def weighting_answer(t: pd.DataFrame, scenarios: dict[str, Scenario]) -> str:
    """The answer to "which weighting?" (which follows the path best), from the reference
    solver's runs, one clause per paper scenario (their costs differ, so do their answers;
    a study without them: one per scenario of its own) and per scenario of a vehicle they
    do not cover (:func:`reports.answer_scope.weighting_scenarios`, which also names the
    scenarios left out, as do the ones without reference runs): among the weightings whose runs are
    all a success (converged and moving along the path, docs/outputs.md) and that hold at
    least :data:`RECOMMEND_SURGE_SHARE` of u_r (when any does), the lowest path RMS with the
    mean surge it costs, and the trade-off in one line (the weighting whose surge is
    closest to u_r, with its path RMS); the weightings left out are named; "" without those
    runs."""
    ref = reference_label(t)
    names, left_out = weighting_scenarios(t)
    runs = t[(t.solver_label == ref) & t.scenario.isin(names) & (~t.status.isin(NO_SCORES))]
    clauses = [c for name in names if name in scenarios
               and (c := _weighting_clause(runs[runs.scenario == name], name,
                                           scenarios[name].surge_ref))]  # fmt: skip
    if ref is None or not clauses:
        return ""
    return (f"From {ref}'s runs (the reference; each figure one weighting's median): "
            + " ".join(clauses) + no_reference_text(t, names, ref) + left_out)  # fmt: skip


def _solving_cost(runs: pd.DataFrame, weighting: str) -> str:
    """``, a policy of several solves an instant (...)`` when ``weighting`` is one of the
    solving policies: its solves a step and its step time over the same solver's logistic
    10 step, both as the study measured them; "" otherwise."""
    mine = runs[runs.weighting == weighting]
    if mine.empty or "policy" not in mine or mine.policy.iloc[0] not in SOLVING_POLICIES:
        return ""
    base = runs[(runs.policy == "logistic") & (runs.beta.astype(float) == 10.0)]
    ratio = (study_median_ms(mine.iloc[0]) / study_median_ms(base.iloc[0])
             if len(base) else float("nan"))  # fmt: skip
    solves = float(mine.solves_per_step.median()) if "solves_per_step" in mine else float("nan")
    parts = [f"{solves:.1f} solves a step"] if solves == solves else []
    parts += [f"{ratio:.1f}x the logistic 10 step"] if ratio == ratio else []
    return f", a policy of several solves an instant ({', '.join(parts)})" if parts else ""


def _weighting_clause(runs: pd.DataFrame, name: str, u_r: float) -> str:
    """The answer on one scenario's runs (medians per weighting), or ""."""
    per = (
        runs.assign(ok=run_success(runs))
        .groupby("weighting")
        .agg(rms=("path_rms_mm", "median"), surge=("speed_mean", "median"), ok=("ok", "all"))
    )
    per = per.dropna(subset=["surge"])
    if per.empty:
        return ""
    if {"policy", "alpha", "beta"} <= set(runs.columns):  # the study's order of weightings
        order = {w: i for i, w in enumerate(weighting_list(runs))}
        per = per.sort_index(key=lambda idx: idx.map(order))
    good = per[per.ok & per.rms.notna()]
    left_out = [str(w) for w in per.index if w not in good.index]
    out = (f" Left out, their runs not all a success: {', '.join(left_out)}."
           if left_out else "")  # fmt: skip
    brisk = good[good.surge >= RECOMMEND_SURGE_SHARE * u_r]
    slow = [str(w) for w in good.index if w not in brisk.index]
    holding = ""
    if slow and not brisk.empty:
        holding = f" and hold at least {RECOMMEND_SURGE_SHARE:.0%} of u_r"
        out += (
            f" {'Also left' if left_out else 'Left'} out, slower than "
            f"{RECOMMEND_SURGE_SHARE:.0%} of u_r (they "
            f"follow the path by barely moving along it): "
            + ", ".join(f"{w} ({good.surge[w]:.2f} m/s)" for w in slow)
            + "."
        )
        good = brisk
    if good.empty:
        return (f"On {name}, no weighting's runs are all a success (converged and moving "
                f"along the path), so none is recommended.{out}")  # fmt: skip
    best = str(good.rms.idxmin())
    off = (good.surge - u_r).abs()
    near = good[off <= off.min() + SURGE_RESOLUTION * u_r]
    closest = str(near.rms.idxmin())
    among = (
        f"of the {plural(len(good), 'weighting')} whose runs are a success (converged, "
        f"moving along the path){holding}, "
        if len(per) > 1
        else ""
    )
    share = good.surge[best] / u_r
    text = (f"On {name}, {among}{best} follows the path closest: "
            f"{good.rms[best]:.2f} mm path RMS at a mean surge of {good.surge[best]:.2f} m/s "
            f"({share:.0%} of u_r = {u_r:g} m/s){_solving_cost(runs, best)}")  # fmt: skip
    if len(per) == 1:
        return text + f", the study's only weighting.{out}"
    if closest == best:
        return text + f", and none of them holds the surge closer to u_r: no trade-off.{out}"
    tied = f" (to {SURGE_RESOLUTION:.0%} of u_r)" if len(near) > 1 else ""
    surge, rms = good.surge[closest], good.rms[closest]
    return (text + f"; the trade-off: {closest} holds the surge closest to u_r{tied}, "
            f"{surge:.2f} m/s, at {rms:.2f} mm.{out}")  # fmt: skip
