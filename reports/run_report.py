"""The report of one run's folder (``python -m benchmarks run --out DIR``): its outcome,
scores and figures (the paper's Fig. 1-4 and the path error) from the folder's one-row
store (:mod:`benchmarks.harness.run_folder`), written as DIR/report.md and DIR/report.html
through the reports' one Jinja set-up (:func:`reports.render.write_documents`). Never runs
a solver."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.harness.run_folder import load_run_dir
from benchmarks.harness.score_catalogue import SCORES
from benchmarks.policies.kinds import POLICY_PARAMETERS
from formulations.scenario import Scenario, scenario_to_mapping
from reports import figures
from reports.common import fmt, table
from reports.render import _image_data, write_documents

SCORE_ROWS = [(s.name, s.label(), s.format) for s in SCORES]
"""The single-run report's score table: the whole catalogue, in its order."""


def _cell(value: Any, pattern: str) -> str:
    """A score's cell: ``yes``/``no`` for a flag, else :func:`reports.common.fmt`."""
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    return fmt(value.item() if isinstance(value, np.generic) else value, pattern)


def score_table(row: pd.Series) -> dict[str, Any]:
    """Every score of the catalogue with the run's value (``-`` where it has none)."""
    rows = [[title, _cell(row.get(key), pattern)] for key, title, pattern in SCORE_ROWS]
    return table("Outcome and scores", ["score", "value"], rows, "scores")


def _flat(doc: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"vehicle": {"m": 116.0}}`` -> ``{"vehicle.m": 116.0}``."""
    out: dict[str, Any] = {}
    for key, value in doc.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return str(value)


def scenario_rows(scenario: Scenario) -> list[list[str]]:
    """Every value of the run's resolved scenario (its file's keys, ``[table]`` keys as
    ``table.key``; SI units, docs/scenarios.md), with the paper's value where it differs
    ("" where it is the same)."""
    paper = _flat(scenario_to_mapping(Scenario()))
    rows = []
    for key, value in _flat(scenario_to_mapping(scenario)).items():
        default = paper.get(key)
        same = key == "name" or (default is not None and _value(default) == _value(value))
        rows.append([key, _value(value), "" if same else _value(default) if default is not None
                     else "-"])  # fmt: skip
    return rows


def run_label(row: pd.Series) -> str:
    """``ipopt, logistic beta = 1, paper``: solver, weighting and scenario of the run."""
    options = ", ".join(f"{k} = {float(row[k]):g}" for k in POLICY_PARAMETERS
                        if _number(row.get(k)))  # fmt: skip
    return f"{row['solver']}, {row['policy']} {options}, {row['scenario']}"


def _number(value: Any) -> bool:
    return isinstance(value, (int, float, np.number)) and not isinstance(value, (bool, np.bool_)) \
        and math.isfinite(float(value))  # fmt: skip


def _settings(row: pd.Series) -> list[list[str]]:
    """The solver's resolved settings (the row keeps them as JSON)."""
    text = row.get("solver_settings")
    settings = json.loads(text) if isinstance(text, str) else {}
    return [[str(k), str(v)] for k, v in sorted(settings.items())]


def render_run_report(root: Path) -> tuple[Path, Path]:
    """Write ``root``/report.md and ``root``/report.html for the run in ``root``."""
    row, trace, scenario = load_run_dir(root)
    label = run_label(row)
    made = figures.run_figures(trace, scenario, label, root / "figures")
    context = {
        "label": label,
        "scores": score_table(row),
        "scenario": table(
            "Scenario, resolved",
            ["key", "value", "the paper's"],
            scenario_rows(scenario),
            "scenario",
        ),
        "settings": table("Solver settings", ["setting", "value"], _settings(row), "settings"),
        "figures": [
            {"title": t, "file": str(p.relative_to(root)), "data": _image_data(p)} for t, p in made
        ],
    }
    return write_documents(root, "run_report", context)
