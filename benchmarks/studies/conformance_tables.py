"""Conformance results as tables: per instance class, per closed loop, per solver; stored
in a results folder for the report.

Files (one row per solver and instance, closed loop, or solver; a new check of a solver
replaces its rows)::

    conformance.csv            every judged instance
    conformance_loops.csv      every closed loop
    conformance_verdicts.csv   one verdict per solver
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.harness.io import format_cell, write_csv
from benchmarks.studies.conformance import (
    CONFORMANCE_INSTANCES_CSV,
    CONFORMANCE_LOOPS_CSV,
    CONFORMANCE_VERDICTS_CSV,
    Verdict,
)

CLASS_COLUMNS = [
    ("class", "class", "{}"), ("n", "n", "{:.0f}"), ("passed", "passed", "{:.0f}"),
    ("global", "global", "{:.0f}"), ("gap_med", "gap med", "{:.1e}"),
    ("gap_max", "gap max", "{:.1e}"), ("first_max", "1st input max", "{:.1e}"),
    ("margin_min", "bound margin min", "{:.1e}"), ("iter_med", "iter med", "{:.0f}"),
    ("ms_med", "ms med", "{:.2f}"), ("ms_max", "ms max", "{:.1f}"),
]  # fmt: skip
"""Cost gap: to the certified minimum the answer matched (the global one if none), relative
to its cost; first input: error to that minimum's, fraction of the range; bound margin:
smallest distance of an input to its bounds, fraction of the range (< 0: violated)."""

LOOP_COLUMNS = [
    ("scenario", "closed loop", "{}"), ("path_rms_mm", "path RMS (mm)", "{:.3f}"),
    ("reference_path_rms_mm", "reference (mm)", "{:.3f}"), ("path_rms_rel", "rel.", "{:+.2%}"),
    ("speed_mean", "mean surge", "{:.4f}"), ("reference_speed_mean", "reference", "{:.4f}"),
    ("convergence_time_s", "conv. (s)", "{:.1f}"), ("failures", "failed", "{:.0f}"),
    ("violations", "viol.", "{:.0f}"), ("solve_median_ms", "median (ms)", "{:.3f}"),
    ("verdict", "verdict", "{}"),
]  # fmt: skip


_fmt = format_cell


def class_table(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per instance class of one solver's instance rows."""
    out = []
    for klass, g in rows.groupby("class", sort=False):
        out.append({
            "class": klass, "n": len(g), "passed": int(g.passed.sum()),
            "global": int((g.matched == "global").sum()),
            "gap_med": float(np.nanmedian(g.match_gap_rel)) if g.match_gap_rel.notna().any()
            else math.nan,
            "gap_max": float(g.match_gap_rel.max()), "first_max": float(g.first_input_err.max()),
            "margin_min": float(g.bound_margin.min()),
            "iter_med": float(g.iterations.median()), "ms_med": float(g.time_ms.median()),
            "ms_max": float(g.time_ms.max()),
        })  # fmt: skip
    return pd.DataFrame(out)


def loop_table(loops: pd.DataFrame) -> pd.DataFrame:
    t = loops.copy()
    t["path_rms_mm"] = t.path_rms_m * 1e3
    t["reference_path_rms_mm"] = t.reference_path_rms_m * 1e3
    t["verdict"] = ["ok" if p else r for p, r in zip(t.passed, t.reason, strict=True)]
    return t


def text_table(frame: pd.DataFrame, columns: list[tuple[str, str, str]]) -> str:
    """A fixed-width text table of ``frame`` with the given (column, header, format)."""
    cells = [[h for _, h, _ in columns]]
    cells += [[_fmt(r[c], f) for c, _, f in columns] for _, r in frame.iterrows()]
    widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
    lines = ["  ".join(v.ljust(w) if i == 0 else v.rjust(w) for i, (v, w) in
                       enumerate(zip(row, widths, strict=True))) for row in cells]  # fmt: skip
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def verdict_row(v: Verdict, rows: pd.DataFrame, sha256: str) -> dict[str, Any]:
    """The stored summary of one verdict (``rows`` empty: no instance was judged)."""
    if rows.empty:
        rows = pd.DataFrame(columns=["passed", "matched", "match_gap_rel", "first_input_err",
                                     "time_ms"], dtype=float)  # fmt: skip
    return {
        "solver": v.solver, "contract": v.contract, "conforms": v.conforms,
        "declared": v.declared, "reason": "; ".join(v.reasons), "notes": "; ".join(v.notes),
        "tolerances": v.tolerance_text, "accuracy": v.accuracy, "instances": len(rows),
        "passed": int(rows.passed.astype(bool).sum()),
        "at_global": int((rows.matched == "global").sum()),
        "gap_median": float(rows.match_gap_rel.median()),
        "gap_max": float(rows.match_gap_rel.max()),
        "first_input_max": float(rows.first_input_err.max()),
        "time_median_ms": float(rows.time_ms.median()), "set_sha256": sha256,
    }  # fmt: skip


def _merge(path: Path, new: pd.DataFrame, solvers: set[str]) -> None:
    """Replace the rows of ``solvers`` in ``path`` by ``new`` (kept sorted by solver; a
    solver whose check did not finish has no new rows, and loses its old ones)."""
    if path.is_file():
        old = pd.read_csv(path)
        new = pd.concat([old[~old.solver.isin(solvers)], new], ignore_index=True)
    if "solver" in new:
        write_csv(path, new.sort_values("solver", kind="stable"))


def store(out: Path, rows: pd.DataFrame, loops: pd.DataFrame, verdicts: pd.DataFrame) -> None:
    """Write (merge) the three conformance files into the results folder ``out``."""
    solvers = set(verdicts.solver)
    _merge(out / CONFORMANCE_INSTANCES_CSV, rows, solvers)
    if not loops.empty or (out / CONFORMANCE_LOOPS_CSV).is_file():
        _merge(out / CONFORMANCE_LOOPS_CSV, loops, solvers)
    _merge(out / CONFORMANCE_VERDICTS_CSV, verdicts, solvers)
