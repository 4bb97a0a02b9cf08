"""The report's sections that belong to one study each, found in this package.

A module here defines ``SECTION``, a :class:`Section`: where in the report it goes, how it
is built from the stored results (tables, or none when the study's files are not there)
and, optionally, how it adjusts the runs table that every other part of the report reads
(the timing protocol replaces the runs' step times). :func:`sections` finds them;
``reports/render.py`` applies the adjustments, then renders each section at its place.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Literal

import pandas as pd

Place = Literal["rankings", "studies"]
"""``rankings``: at the top of "Rankings and speed"; ``studies``: a subsection of its own
in the details, after the horizon study."""


@dataclass(frozen=True)
class Section:
    """One study's part of the report: its ``name`` (the study's), its ``title`` (the
    subsection's heading where it has one), its ``place``, ``build(root, runs)``
    returning its tables (``reports.common.table`` dicts; none: the section is left out)
    and ``adjust(runs, root)``, the runs table as the rest of the report reads it."""

    name: str
    title: str
    place: Place
    build: Callable[[Path, pd.DataFrame], list[dict[str, Any]]]
    adjust: Callable[[pd.DataFrame, Path], pd.DataFrame] | None = None


@cache
def sections() -> tuple[Section, ...]:
    """Every section of this package, by name."""
    found = []
    for info in pkgutil.iter_modules(__path__):
        module = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(module, "SECTION"):
            found.append(module.SECTION)
    return tuple(sorted(found, key=lambda s: s.name))


def adjusted(runs: pd.DataFrame, root: Path) -> pd.DataFrame:
    """``runs`` after every section's adjustment."""
    for section in sections():
        if section.adjust is not None:
            runs = section.adjust(runs, root)
    return runs


def placed(root: Path, runs: pd.DataFrame) -> dict[str, list[dict[str, Any]]]:
    """Per place, the sections that have tables: ``{"title": ..., "tables": [...]}``."""
    out: dict[str, list[dict[str, Any]]] = {"rankings": [], "studies": []}
    for section in sections():
        tables = section.build(root, runs)
        if tables:
            out[section.place].append({"title": section.title, "tables": tables,
                                       "id": section.name})  # fmt: skip
    return out
