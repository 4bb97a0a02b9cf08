"""Report sections of the solver checks: conformance verdicts and work-precision.

Reads what ``python -m benchmarks conformance --out DIR`` and ``precision --out DIR``
stored (``conformance_verdicts.csv``, ``conformance_loops.csv``, ``precision.csv``); never
runs a solver. Every section is None when its file is absent.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.harness.io import format_cell
from benchmarks.studies.conformance import CONFORMANCE_LOOPS_CSV, CONFORMANCE_VERDICTS_CSV
from benchmarks.studies.precision import PRECISION_CSV

_fmt = format_cell


def _text(value: Any) -> str:
    return "" if value is None or (isinstance(value, float) and math.isnan(value)) else str(value)


def _read(root: Path, name: str) -> pd.DataFrame | None:
    path = root / name
    return pd.read_csv(path) if path.is_file() else None


def conformance_table(root: Path) -> dict[str, Any] | None:
    """One row per solver: contract, verdict (with the declared or measured reason), the
    instances passed and at the global minimum, the worst errors and the median time."""
    verdicts = _read(root, CONFORMANCE_VERDICTS_CSV)
    if verdicts is None or verdicts.empty:
        return None
    rows = []
    for r in verdicts.sort_values("solver").itertuples():
        if bool(r.conforms):
            verdict = "conforms"
        elif _text(r.declared):
            verdict = f"does not conform (declared: {_text(r.declared)})"
        else:
            verdict = f"does not conform: {_text(r.reason)}"
        notes = _text(r.notes)
        rows.append([str(r.solver), str(r.contract), verdict + (f" ({notes})" if notes else ""),
                     f"{r.passed}/{r.instances}", f"{r.at_global}/{r.instances}",
                     _fmt(r.gap_max, "{:.1e}"), _fmt(r.first_input_max, "{:.1e}"),
                     _fmt(r.time_median_ms, "{:.2f}"), _text(r.accuracy) or "-"])  # fmt: skip
    sha = str(verdicts.set_sha256.iloc[0])[:12]
    return {"title": "Conformance on the certified open-loop set (sha256 " + sha + "...) and "
                     "the two closed loops (paper, paper-ff, logistic beta = 1): the verdict "
                     "per solver under its declared contract; cost gap to the certified "
                     "minimum matched (relative), first-input error (fraction of the range), "
                     "median cold solve time",
            "header": ["solver", "contract", "verdict", "passed", "global", "max cost gap",
                       "max first-input error", "median (ms)", "ran at"],
            "rows": rows}  # fmt: skip


def conformance_loops_table(root: Path) -> dict[str, Any] | None:
    """The closed loops of conformance against IPOPT's reference."""
    loops = _read(root, CONFORMANCE_LOOPS_CSV)
    if loops is None or loops.empty:
        return None
    rows = []
    loops = loops.assign(rms_mm=loops.path_rms_m * 1e3, ref_mm=loops.reference_path_rms_m * 1e3)
    for r in loops.sort_values(["solver", "scenario"]).itertuples():
        rows.append(
            [
                str(r.solver),
                str(r.scenario),
                _fmt(r.rms_mm, "{:.3f}"),
                _fmt(r.ref_mm, "{:.3f}"),
                _fmt(r.path_rms_rel, "{:+.2%}"),
                _fmt(r.speed_mean, "{:.4f}"),
                _fmt(r.reference_speed_mean, "{:.4f}"),
                _fmt(r.failures, "{:.0f}"),
                "ok" if bool(r.passed) else _text(r.reason),
            ]
        )
    return {"title": "Conformance closed loops against the certified set's IPOPT reference",
            "header": ["solver", "scenario", "path RMS (mm)", "reference (mm)", "rel.",
                       "mean surge (m/s)", "reference", "failed solves", "verdict"],
            "rows": rows}  # fmt: skip


def precision_table(root: Path) -> dict[str, Any] | None:
    """Per solver and accuracy setting: median time and the median and maximum errors."""
    table = _read(root, PRECISION_CSV)
    if table is None or table.empty:
        return None
    rows = []
    for r in table.sort_values(["solver", "order"]).itertuples():
        rows.append(
            [
                str(r.solver),
                str(r.point),
                _fmt(r.time_median_ms, "{:.3f}"),
                _fmt(r.cost_gap_median, "{:.1e}"),
                _fmt(r.cost_gap_max, "{:.1e}"),
                _fmt(r.first_input_median, "{:.1e}"),
                _fmt(r.first_input_max, "{:.1e}"),
                _fmt(r.iterations_median, "{:.0f}"),
                f"{r.not_success}/{r.instances}",
            ]
        )
    return {"title": "Work-precision over the certified set: each solver's accuracy knob swept "
                     "(cold starts; errors to the nearest certified minimum)",
            "header": ["solver", "setting", "median (ms)", "cost gap median", "cost gap max",
                       "first input median", "first input max", "iter.", "not success"],
            "rows": rows}  # fmt: skip


def accuracy_reached(root: Path) -> dict[str, tuple[str, str]] | None:
    """Per solver label: (the accuracy setting it ran at, the error it reached on the
    certified set as median / max cost gap), from the conformance verdicts."""
    verdicts = _read(root, CONFORMANCE_VERDICTS_CSV)
    if verdicts is None or verdicts.empty:
        return None
    return {str(r.solver): (_text(r.accuracy) or "-",
                            f"{_fmt(r.gap_median, '{:.0e}')} / {_fmt(r.gap_max, '{:.0e}')}")
            for r in verdicts.itertuples()}  # fmt: skip
