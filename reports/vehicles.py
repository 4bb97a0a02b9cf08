"""The leaderboard per vehicle: when the runs hold more than one prediction vehicle, one
table per vehicle (the Falcon first), each ranking the solvers on that vehicle's runs, with
a computed sentence on how the ranking changes from the Falcon's.

A run's vehicle is its row's ``vehicle`` (the name of the scenario's prediction vehicle,
:func:`formulations.vehicle_identity.vehicle_name`); a row stored before the column existed
takes it from its stored scenario. A solver that ran on a vehicle without a scored run
(every run an error, crashed, timed out) keeps a row with its status; the solvers the
Falcon's table ranks that did not run on a vehicle are named in its sentence.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.harness.outcome import NO_SCORES
from formulations.named_vehicles import NAMED_VEHICLES
from formulations.scenario import Scenario
from formulations.vehicle_identity import CUSTOM, vehicle_name
from reports.analysis import fastest_peer, leaderboard_points
from reports.common import common_runs, plural, role
from reports.leaderboard import GAP_HEADER, _timed_by_text, _yardstick_text, leaderboard

MOVES_SHOWN = 3
"""How many of the largest moves in rank the sentence names."""


def own_vehicle_label(scenario: str) -> str:
    """The label of a scenario's own vehicle (no named vehicle's coefficients): the
    scenario's name, with `` (own vehicle)`` where that name is a named vehicle's."""
    return f"{scenario} (own vehicle)" if scenario in NAMED_VEHICLES else scenario


def with_vehicles(t: pd.DataFrame, scenarios: dict[str, Scenario]) -> pd.DataFrame:
    """``t`` with every row's ``vehicle``: the stored one, else its scenario's prediction
    vehicle's name (a store from before the column); a vehicle of a scenario's own
    coefficients (stored as :data:`~formulations.vehicle_identity.CUSTOM`) is labelled by
    its scenario's name (:func:`own_vehicle_label`)."""
    derived = t.scenario.map({n: vehicle_name(sc.vehicle) for n, sc in scenarios.items()})
    stored = t["vehicle"] if "vehicle" in t else pd.Series(pd.NA, index=t.index, dtype=object)
    names = stored.where(stored.notna(), derived).fillna(CUSTOM).astype(str)
    own = t.scenario.astype(str).map(own_vehicle_label)
    return t.assign(vehicle=names.where(names != CUSTOM, own))


def _slug(name: str) -> str:
    """``name`` as an HTML anchor: runs of other characters than letters, digits, ``_``
    and ``-`` become one ``-`` (``falcon (own vehicle)``: ``falcon-own-vehicle``)."""
    return re.sub(r"[^\w-]+", "-", name).strip("-")


def vehicle_order(names: Any) -> list[str]:
    """The named vehicles in their declared order (the Falcon first), then the others
    alphabetically."""
    unique = {str(n) for n in names}
    return [n for n in NAMED_VEHICLES if n in unique] + sorted(unique - set(NAMED_VEHICLES))


def _ordinal(i: int) -> str:
    n = i + 1
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def kendall_tau(first: list[str], second: list[str]) -> float:
    """Kendall's rank correlation of two orders of the same labels (1: the same order, -1:
    reversed; nan for fewer than two)."""
    pos = {label: i for i, label in enumerate(second)}
    n = len(first)
    if n < 2:
        return math.nan
    concordant = sum(1 if pos[first[i]] < pos[first[j]] else -1
                     for i in range(n) for j in range(i + 1, n))  # fmt: skip
    return concordant / (n * (n - 1) / 2)


def ranking_change(base: list[dict[str, Any]], mine: list[dict[str, Any]], name: str,
                   base_name: str) -> str:  # fmt: skip
    """One sentence: how the order of ``mine`` (leaderboard points, fastest first) differs
    from ``base``'s (the Falcon's) over the solvers both rank: the fastest on each, the
    largest moves in rank, Kendall's tau; the solvers whose runs are all a success on the
    Falcon and not here; the ones ranked on the Falcon that did not run here."""
    ranked = {p["label"] for p in base}
    both = [p["label"] for p in mine if p["label"] in ranked]
    if not both:
        return f"No solver is ranked on both {base_name} and {name}."
    theirs = [p["label"] for p in base if p["label"] in set(both)]
    parts = [f"over the {plural(len(both), 'solver')} ranked on both (by median step time)"]
    if both == theirs:
        parts.append(f"the same order as on {base_name}, {both[0]} the fastest")
    else:
        fastest = (f"{both[0]} the fastest here" if both[0] == theirs[0] else
                   f"{both[0]} the fastest here, {theirs[0]} on {base_name}")  # fmt: skip
        moves = sorted(((theirs.index(label), both.index(label), label) for label in both),
                       key=lambda m: (-abs(m[1] - m[0]), m[1]))  # fmt: skip
        shown = [f"{label} {_ordinal(a)} -> {_ordinal(b)}"
                 for a, b, label in moves[:MOVES_SHOWN] if a != b]  # fmt: skip
        still = sum(1 for a, b, _ in moves if a == b)
        parts.append(f"{fastest}; largest moves {', '.join(shown)}; "
                     f"{plural(still, 'solver')} in the same place; Kendall's tau "
                     f"{kendall_tau(theirs, both):.2f}")  # fmt: skip
    on_base = {p["label"]: p["success"] for p in base}
    worse = sorted((p for p in mine if p["success"] < 1.0 and on_base.get(p["label"], 0.0) >= 1.0),
                   key=lambda p: p["success"])  # fmt: skip
    if worse:
        named = ", ".join(f"{p['label']} ({p['success']:.2f})" for p in worse[:MOVES_SHOWN])
        more = f" and {len(worse) - MOVES_SHOWN} more" if len(worse) > MOVES_SHOWN else ""
        parts.append(
            f"every run a success on {base_name} but not here (success rate, lowest "
            f"first): {named}{more}"
        )
    missing = [p["label"] for p in base if p["label"] not in {q["label"] for q in mine}]
    if missing:
        parts.append(f"ranked on {base_name}, not here: {', '.join(missing)}")
    return f"From {base_name} to {name}: " + "; ".join(parts) + "."


def _status_rows(runs: pd.DataFrame, header: list[str], ranked: set[str]) -> list[list[str]]:
    """A row per solver that ran on the vehicle without a ranked run: its runs' statuses
    and the first message, the other cells ``-``."""
    rows = []
    for label, g in runs.groupby("solver_label"):
        if str(label) in ranked:
            continue
        counts = g.status.astype(str).value_counts()
        statuses = ", ".join(f"{n} {s}" for s, n in counts.items())
        messages = g.message.dropna().astype(str) if "message" in g else pd.Series(dtype=str)
        first = f": {messages.iloc[0][:120]}" if len(messages) else ""
        row = ["-"] * len(header)
        row[0], row[1] = str(label), role(g)
        row[header.index("success")] = f"{run_rate(g):.2f}"
        row[header.index(GAP_HEADER)] = f"not ranked: {statuses}{first}"
        rows.append(row)
    return rows


def run_rate(g: pd.DataFrame) -> float:
    """Share of ``g``'s runs that are a success."""
    return float(g.success.to_numpy(bool).mean()) if len(g) else math.nan


def vehicle_leaderboards(t: pd.DataFrame, root: Path) -> list[dict[str, Any]] | None:
    """The leaderboard tables, one per vehicle, the Falcon (the first named vehicle) first;
    None when the runs hold one vehicle (the report's single leaderboard). Each table's
    ``change`` says how its ranking differs from the first table's (empty for the first);
    the first keeps the timing protocol's ratios, the others (not timed by it) the ratios
    of their own medians."""
    if "vehicle" not in t or t.vehicle.nunique() < 2:
        return None
    order = vehicle_order(t.vehicle)
    boards: list[dict[str, Any]] = []
    base_points: list[dict[str, Any]] = []
    for i, name in enumerate(order):
        runs = t[t.vehicle == name]
        board = leaderboard(runs, root)
        if board is None:
            board = {"title": f"no fixed or logistic runs with scores on {name}",
                     "header": [], "rows": [], "id": "", "note": ""}  # fmt: skip
        points = leaderboard_points(runs) if i else []
        ranked = {str(x) for x in common_runs(runs).solver_label}
        if board["header"]:
            board["rows"] = board["rows"] + _status_rows(runs, board["header"], ranked)
        scored = runs[~runs.status.isin(NO_SCORES)]
        count = f"{plural(len(runs), 'run')}, {len(runs) - len(scored)} without scores"
        board = {
            **board,
            "title": f"Vehicle {name} ({count}): {board['title']}",
            "id": "leaderboard" if i == 0 else f"leaderboard-{_slug(name)}",
            "vehicle": name,
        }
        if i == 0:
            base_points = leaderboard_points(runs)
            board["change"] = ""
        else:
            board["change"] = ranking_change(base_points, points, name, order[0])
            board["note"] = (f"the columns as in {order[0]}'s table; x fastest peer: the step "
                             f"time over that of {_yardstick_text(fastest_peer(runs), points)}"
                             "; not ranked: a solver without a scored fixed or logistic run "
                             "here, its runs' statuses and first message; "
                             + _timed_by_text(points).removesuffix("; "))  # fmt: skip
        boards.append(board)
    return boards
