"""The results store of a suite (and of one ``run``, holding its one run:
:mod:`benchmarks.harness.run_folder`): one tidy summary table plus one trace file per run.

Layout of a results folder::

    results.csv          one row per run (stable sort), every score of docs/outputs.md,
                         stamped with the run's hash, commit and machine
    runs/<hash>.parquet  the per-step trace of that run (the steps.csv columns plus the
                         predicted objectives J1, J2 and the fallback flag)
    scenarios/<name>-<digest>.toml
                         every resolved scenario the runs used (a scenario file: every
                         value written out); a row names its file in ``scenario_file``
    environment.json     versions, machine, commit and date of the latest suite

Every write is atomic (temporary file + rename). A run is identified by its key (solver
variant / weighting / scenario / seed); its hash covers everything that decides its
numbers. The table holds one row per key: a re-run with a new hash replaces the old row.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import re
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.harness.io import atomic_write_bytes, atomic_write_text
from benchmarks.harness.score_catalogue import SCORES
from formulations.scenario import Scenario, load_scenario, scenario_from_mapping, scenario_to_toml

RESULTS_CSV = "results.csv"
"""The suite's summary table (one row per run; ``runs/`` holds the per-step traces)."""

SORT_KEYS = ["scenario", "solver_label", "policy", "alpha", "beta", "seed"]
IDENTITY = {"key", "hash", "solver", "solver_label", "policy", "alpha", "beta", "scenario",
            "seed"}  # fmt: skip
"""The columns that say which run a row is."""
REQUIRED = IDENTITY | {s.name for s in SCORES if s.required}
"""The columns every results table holds: the identity and the required scores."""


class StoreError(ValueError):
    """The results folder does not hold what a suite writes."""


def results_path(root: Path) -> Path:
    return root / RESULTS_CSV


def trace_path(root: Path, run_hash: str) -> Path:
    return root / "runs" / f"{run_hash}.parquet"


def load_results(root: Path) -> pd.DataFrame:
    """The summary table, schema-checked; empty (with the required columns) if absent."""
    path = results_path(root)
    if not path.is_file():
        return pd.DataFrame(columns=sorted(REQUIRED))
    try:
        table = pd.read_csv(path, dtype={"hash": str, "key": str, "status": str, "message": str})
    except (pd.errors.ParserError, UnicodeDecodeError, pd.errors.EmptyDataError) as exc:
        raise StoreError(f"{path}: unreadable results table ({exc})") from None
    missing = REQUIRED - set(table.columns)
    if missing:
        raise StoreError(f"{path}: missing columns {', '.join(sorted(missing))}")
    return table


def save_results(root: Path, rows: list[dict[str, Any]]) -> pd.DataFrame:
    """Write ``rows`` (one per key) as the summary table, sorted stably. Every required
    column is written, empty where no row has it (every run stopped before its scores)."""
    table = pd.DataFrame(rows)
    if table.empty:
        table = pd.DataFrame(columns=sorted(REQUIRED))
    else:
        absent = sorted(REQUIRED - set(table.columns))
        table = table.assign(**dict.fromkeys(absent, math.nan))
        table = table.sort_values(SORT_KEYS, kind="stable", na_position="first")
        first = [c for c in ["key", "hash", *SORT_KEYS, "status"] if c in table.columns]
        table = table[first + sorted(c for c in table.columns if c not in first)]
    atomic_write_text(results_path(root), table.to_csv(index=False, float_format="%.10g"))
    return table


def save_trace(root: Path, run_hash: str, trace: pd.DataFrame) -> None:
    """Write one run's per-step trace as Parquet, atomically."""
    buffer = io.BytesIO()
    trace.to_parquet(buffer, index=False)
    atomic_write_bytes(trace_path(root, run_hash), buffer.getvalue())


def load_trace(root: Path, run_hash: str, columns: list[str] | None = None
               ) -> pd.DataFrame | None:  # fmt: skip
    """One run's per-step trace (only ``columns``, when given); None if it has none."""
    path = trace_path(root, run_hash)
    return pd.read_parquet(path, columns=columns) if path.is_file() else None


def save_environment(root: Path, env: dict[str, Any]) -> None:
    atomic_write_text(root / "environment.json", json.dumps(env, indent=2, sort_keys=True) + "\n")


def load_environment(root: Path) -> dict[str, Any]:
    path = root / "environment.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def save_scenario(root: Path, resolved: dict[str, Any]) -> str:
    """Write the resolved scenario ``resolved`` (once per content) as a scenario file under
    ``root``/scenarios; returns its path relative to ``root``."""
    text = scenario_to_toml(scenario_from_mapping(resolved))
    digest = hashlib.sha256(json.dumps(resolved, sort_keys=True).encode()).hexdigest()[:12]
    stem = re.sub(r"[^A-Za-z0-9_+.-]", "_", str(resolved["name"]))
    relative = f"scenarios/{stem}-{digest}.toml"
    if not (root / relative).is_file():
        atomic_write_text(root / relative, text)
    return relative


def stored_scenario(root: Path, row: Any) -> Scenario:
    """The scenario of a stored run: its ``scenario_file`` when the row has one (a file
    scenario is labelled by its name, which names no file), else the named scenario."""
    relative = row.get("scenario_file") if hasattr(row, "get") else None
    if isinstance(relative, str) and (root / relative).is_file():
        return load_scenario(str(root / relative))
    return load_scenario(str(row["scenario"]))
