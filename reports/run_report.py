"""The report of one run's folder (``python -m benchmarks run --out DIR``): its outcome,
scores and figures (the paper's Fig. 1-4 and the path error) from summary.json and
steps.csv, written as DIR/report.md and DIR/report.html. Never runs a solver."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd
from jinja2 import Environment, FileSystemLoader, select_autoescape

from benchmarks.harness.io import atomic_write_text
from benchmarks.harness.score_catalogue import SCORES
from benchmarks.harness.store import StoreError, results_path
from benchmarks.policies.kinds import POLICY_PARAMETERS
from formulations.errors import ConfigError
from formulations.scenario import (
    Scenario,
    load_scenario,
    scenario_from_mapping,
    scenario_to_mapping,
)
from reports import figures
from reports.render import TEMPLATES, _image_data

SCORE_ROWS = [(s.name, s.label(), s.format) for s in SCORES]
"""The single-run report's score table: the whole catalogue, in its order."""


def is_run_dir(root: Path) -> bool:
    """A folder written by ``run`` (summary.json and steps.csv, no suite table)."""
    return ((root / "summary.json").is_file() and (root / "steps.csv").is_file()
            and not results_path(root).is_file())  # fmt: skip


def _fmt(value: Any, pattern: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return pattern.format(value) if not isinstance(value, bool) else ("yes" if value else "no")


def _summary(root: Path) -> dict[str, Any]:
    try:
        summary = json.loads((root / "summary.json").read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise StoreError(f"{root / 'summary.json'}: not a run's summary ({exc})") from None
    if not isinstance(summary, dict) or "scenario" not in summary or "status" not in summary:
        raise StoreError(f"{root / 'summary.json'}: not a run's summary (no scenario, status)")
    return summary


def _scenario(summary: dict[str, Any]) -> Scenario:
    """The run's resolved scenario (kept in its summary), else the named one."""
    resolved = summary.get("scenario_resolved")
    try:
        if isinstance(resolved, dict):
            return scenario_from_mapping(resolved)
        return load_scenario(str(summary["scenario"]))
    except ConfigError as exc:
        raise StoreError(f"summary.json: its scenario cannot be rebuilt ({exc})") from None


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


def run_label(summary: dict[str, Any]) -> str:
    """``ipopt, logistic beta = 1, paper``: solver, weighting and scenario of the run."""
    options = ", ".join(f"{k} = {summary[k]:g}" for k in POLICY_PARAMETERS
                        if isinstance(summary.get(k), (int, float)))  # fmt: skip
    return f"{summary.get('solver', '?')}, {summary.get('policy', '?')} {options}, " \
           f"{summary['scenario']}"  # fmt: skip


def render_run_report(root: Path) -> tuple[Path, Path]:
    """Write ``root``/report.md and ``root``/report.html for the run in ``root``."""
    summary = _summary(root)
    steps = pd.read_csv(root / "steps.csv")
    scenario = _scenario(summary)
    label = run_label(summary)
    made = figures.run_figures(steps, scenario, label, root / "figures")
    context = {
        "label": label,
        "scores": [[title, _fmt(summary.get(key), pattern)] for key, title, pattern in SCORE_ROWS],
        "scenario": scenario_rows(scenario),
        "settings": sorted((str(k), str(v)) for k, v in summary.get("solver_settings", {}).items()),
        "figures": [
            {"title": t, "file": str(p.relative_to(root)), "data": _image_data(p)} for t, p in made
        ],
    }
    md_env = Environment(loader=FileSystemLoader(TEMPLATES), autoescape=False,
                         keep_trailing_newline=True)  # fmt: skip
    html_env = Environment(loader=FileSystemLoader(TEMPLATES),
                           autoescape=select_autoescape(default=True))  # fmt: skip
    md_path, html_path = root / "report.md", root / "report.html"
    atomic_write_text(md_path, md_env.get_template("run_report.md.j2").render(**context))
    atomic_write_text(html_path, html_env.get_template("run_report.html.j2").render(**context))
    return md_path, html_path
