"""The horizon study and the C export on each named vehicle but the Falcon, from
``per-vehicle/NAME/`` (:mod:`benchmarks.studies.vehicle_studies`): per vehicle, the
horizon table and the export's timing table, as the paper scenario's sections show them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.studies.vehicle_studies import PER_VEHICLE_DIR
from reports.sections import Section
from reports.sections.horizon import horizon_table
from reports.speed_tables import export_timing_table


def per_vehicle_tables(root: Path) -> list[dict[str, Any]]:
    """Each vehicle's horizon and export tables that were stored, vehicles by name."""
    base = root / PER_VEHICLE_DIR
    if not base.is_dir():
        return []
    out = []
    for folder in sorted(p for p in base.iterdir() if p.is_dir()):
        for found in (horizon_table(folder), export_timing_table(folder)):
            if found is not None:
                out.append({**found, "title": f"Vehicle {folder.name}: {found['title']}",
                            "id": f"{found['id']}-{folder.name}"})  # fmt: skip
    return out


def _build(root: Path, runs: pd.DataFrame) -> list[dict[str, Any]]:
    del runs  # the studies have their own files
    return per_vehicle_tables(root)


SECTION = Section("per-vehicle", "Solve time against the horizon and the C export, per vehicle",
                  "studies", _build)  # fmt: skip
