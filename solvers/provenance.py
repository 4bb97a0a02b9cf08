"""What a solver *is* for the run hash: its spec, its resolved settings and, for code
outside this repository, a stamp of that code."""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
from functools import cache
from pathlib import Path
from typing import Any

from solvers.registry import SolverSpec, check_solver_name, solver_class

REPOSITORY = Path(__file__).resolve().parents[1]


@cache
def _distributions() -> dict[str, list[str]]:
    return dict(importlib.metadata.packages_distributions())


def solver_source_stamp(spec: SolverSpec) -> str:
    """What stamps a solver's code in the run hash beyond the repository's commit and diff.

    ``repository`` for a module inside this repository (the commit and the diff cover it);
    for a plugin module outside it, ``DIST VERSION`` when it belongs to an installed
    distribution, else ``sha256:...`` of its source file. The one place where plugin
    solvers (``module:Class`` specs) get their code into the hash.
    """
    if spec.plugin:  # its digest was taken when it was loaded
        return f"sha256:{spec.plugin_source}"
    found = importlib.util.find_spec(spec.module)
    origin = Path(found.origin).resolve() if found is not None and found.origin else None
    if origin is None or not origin.is_file():
        return "unknown"
    if origin.is_relative_to(REPOSITORY):
        return "repository"
    dists = _distributions().get(spec.module.split(".")[0])
    if dists:
        return f"{dists[0]} {importlib.metadata.version(dists[0])}"
    return "sha256:" + hashlib.sha256(origin.read_bytes()).hexdigest()


def solver_identity(name: str, options: dict[str, Any]) -> dict[str, Any]:
    """What decides solver ``name`` with ``options``, as plain data for the run hash: its
    spec, the options given, the stamp of its code and, for a registered solver, its
    resolved ``settings()`` (constructed, not set up: the defaults its options leave). A
    plugin is never asked for its settings before its ``setup``: its file's digest and its
    options decide it, and it is not constructed here."""
    spec = check_solver_name(name)
    identity = {"name": name, "module": spec.module, "class": spec.cls,
                "registered_options": spec.options, "options": options,
                "source": solver_source_stamp(spec)}  # fmt: skip
    if not spec.plugin:
        identity["settings"] = solver_class(spec)(**{**spec.options, **options}).settings()
    return identity
