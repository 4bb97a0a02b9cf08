"""What the report's opening answers cover when the runs hold more than the leaderboard
ranks: the answer to "which solver?" says which runs it is on (the leaderboard's
scenarios and vehicles) and gives a short answer for every other vehicle, from that
vehicle's own runs (the study's own step times: the timing protocol times the
leaderboard's runs only); the answer to "which weighting?" covers the paper's scenarios
and every scenario of a vehicle they do not have, and names the scenarios it leaves out
with why.

A run's vehicle is its row's ``vehicle`` (:func:`reports.vehicles.with_vehicles`); rows
without the column count as one vehicle.
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from benchmarks.harness.outcome import NO_SCORES
from reports.analysis import leaderboard_points
from reports.common import PAPER_SCENARIOS, common_runs, noun, reference_label, scenario_order
from reports.leaderboard import AGREEMENT, STUDY_TIMES, close_text, solver_answer
from reports.vehicles import vehicle_order

LEFT_NAMED = 3
"""How many left-out scenarios a sentence names before it counts them."""


def _vehicle_of(t: pd.DataFrame) -> pd.Series:
    """Each row's vehicle label ("" for rows without the column)."""
    if "vehicle" in t:
        return t.vehicle.astype(str)
    return pd.Series("", index=t.index, dtype=object)


def _names(kind: str, names: list[str]) -> str:
    """``scenario paper-ff`` / ``scenarios paper, paper-ff`` / ``5 scenarios``."""
    if len(names) > LEFT_NAMED:
        return f"{len(names)} {noun(2, kind)}"
    return f"{noun(len(names), kind)} {', '.join(names)}"


def _runs_text(t: pd.DataFrame) -> str:
    """``scenario paper-ff, vehicle falcon`` for runs ``t``."""
    text = _names("scenario", scenario_order(t.scenario))
    vehicles = vehicle_order(v for v in _vehicle_of(t) if v)
    return f"{text}, {_names('vehicle', vehicles)}" if vehicles else text


def _uncovered_vehicles(t: pd.DataFrame, covered: pd.DataFrame) -> list[str]:
    """The vehicles of ``t`` that no run of ``covered`` is on, in the report's order."""
    mine = set(_vehicle_of(covered))
    return [v for v in vehicle_order(_vehicle_of(t)) if v not in mine]


def _left_scenarios(t: pd.DataFrame, covered: set[str], vehicles: list[str]) -> list[str]:
    """The scenarios of ``t`` neither in ``covered`` nor on one of ``vehicles``."""
    on = _vehicle_of(t).isin(vehicles)
    return [s for s in scenario_order(t.scenario[~on]) if s not in covered]


def _vehicle_pick(runs: pd.DataFrame, vehicle: str, below: frozenset[str]) -> str:
    """The short answer on one vehicle's runs: its fastest solver whose closed loops match
    the reference's with every run a success (the study's own step times)."""
    where = f"On {vehicle} ({_runs_text(runs)}; its own leaderboard table)"
    if reference_label(runs) is None or not (runs.solver_label == reference_label(runs)).any():
        return f"{where}: no reference runs there, so no closed loop to match"
    points = [p for p in leaderboard_points(runs) if math.isfinite(p["median_ms"])]
    exact = [p for p in points if p["role"] != "reference" and p["success"] >= 1.0
             and (p["gap"] < AGREEMENT or p["label"] in below)]  # fmt: skip
    if not exact:
        return (f"{where}: no solver but the reference has closed loops matching the "
                "reference's with every run a success")  # fmt: skip
    pick: dict[str, Any] = exact[0]
    rough = "" if pick["protocol"] else f" ({STUDY_TIMES})"
    return (
        f"{where}: {pick['label']}, {pick['median_ms']:.3f} ms a step{rough}, its closed "
        f"loops matching the reference's with every run a success{close_text(pick, exact)}"
    )


def scoped_solver_answer(t: pd.DataFrame, root: Any, below: frozenset[str] = frozenset()
                         ) -> str:  # fmt: skip
    """:func:`reports.leaderboard.solver_answer` on the leaderboard's runs, saying which
    runs those are when ``t`` holds others, then one sentence per vehicle the leaderboard
    does not have and one naming the leaderboard vehicles' scenarios it leaves out."""
    text = solver_answer(t, root, below)
    board = common_runs(t)
    if not text or set(t.scenario) <= set(board.scenario):
        return text
    vehicles = _uncovered_vehicles(t, board)
    left = _left_scenarios(t, set(board.scenario), vehicles)
    after = [f"{_names('vehicle', vehicles)} after"] if vehicles else []
    out = [f"On the leaderboard's runs ({_runs_text(board)}{'; ' if after else ''}"
           f"{''.join(after)}): {text}"]  # fmt: skip
    out += [f"{_vehicle_pick(t[_vehicle_of(t) == v], v, below)}." for v in vehicles]
    if left:
        out.append(f"The runs of {_names('scenario', left)} are not in this answer: beyond "
                   "the paper's scenarios on the same vehicle, their solvers are compared in "
                   "the per-scenario tables.")  # fmt: skip
    return " ".join(out)


def weighting_scenarios(t: pd.DataFrame) -> tuple[list[str], str]:
    """The scenarios the answer to "which weighting?" covers: the paper's (all of them
    without any) and every scenario of a vehicle those lack; and the sentence naming the
    scenarios left out, with why ("" when none is)."""
    names = [n for n in PAPER_SCENARIOS if n in set(t.scenario)] or [
        str(n) for n in scenario_order(t.scenario)]  # fmt: skip
    vehicles = _uncovered_vehicles(t, t[t.scenario.isin(names)])
    names += [s for s in scenario_order(t.scenario[_vehicle_of(t).isin(vehicles)])
              if s not in names]  # fmt: skip
    left = [s for s in scenario_order(t.scenario) if s not in names]
    if not left:
        return names, ""
    return names, (f" Not in this answer: {_names('scenario', left)}, beyond the paper's "
                   "scenarios on a vehicle they cover (their runs are in the per-scenario "
                   "tables).")  # fmt: skip


def no_reference_text(t: pd.DataFrame, names: list[str], ref: str | None) -> str:
    """The sentence naming the answer's scenarios without a scored run of the reference
    ``ref`` ("" when each has one)."""
    scored = t[(t.solver_label == ref) & ~t.status.isin(NO_SCORES)] if ref else t.iloc[0:0]
    missing = [n for n in names if n not in set(scored.scenario)]
    if not missing:
        return ""
    return (
        f" On {', '.join(missing)}: no reference runs there (the answer is taken from "
        "the reference's runs)."
    )
