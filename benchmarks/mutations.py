"""Deliberate defects for testing the performance gate (never active unless asked for).

``MOMPC_PERF_MUTATION="KIND:SOLVER"`` (comma-separated for several) patches the solver
class registered as SOLVER in this process:

- ``slow``: every solve does its numerical work twice (a real 2x slowdown inside the
  timed region);
- ``coldstart``: the warm start is dropped, so every solve starts cold (more iterations);
- ``detune``: the solver sees the measurement of the previous sampling instant (a stale
  state, as from a one-step sensor delay: worse path following).
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from typing import Any

from formulations.errors import ConfigError
from solvers.base import SolveResult
from solvers.registry import REGISTRY

KINDS = ("slow", "coldstart", "detune")


def _wrap(kind: str, solve: Callable[..., SolveResult]) -> Callable[..., SolveResult]:
    def slow(
        self: Any, xi0: Any, alpha: float, warm_start: SolveResult | None = None
    ) -> SolveResult:
        solve(self, xi0, alpha, warm_start)
        return solve(self, xi0, alpha, warm_start)

    def coldstart(
        self: Any, xi0: Any, alpha: float, warm_start: SolveResult | None = None
    ) -> SolveResult:
        return solve(self, xi0, alpha, None)

    def detune(
        self: Any, xi0: Any, alpha: float, warm_start: SolveResult | None = None
    ) -> SolveResult:
        stale = getattr(self, "_mutation_last_state", xi0) if warm_start is not None else xi0
        self._mutation_last_state = xi0
        return solve(self, stale, alpha, warm_start)

    return {"slow": slow, "coldstart": coldstart, "detune": detune}[kind]


def apply_mutations(spec: str | None = None) -> list[str]:
    """Apply the mutations of ``spec`` (default: the environment variable); returns them."""
    spec = os.environ.get("MOMPC_PERF_MUTATION", "") if spec is None else spec
    applied = []
    for item in filter(None, (s.strip() for s in spec.split(","))):
        kind, _, solver = item.partition(":")
        if kind not in KINDS or solver not in REGISTRY:
            raise ConfigError(f"MOMPC_PERF_MUTATION: expected KIND:SOLVER with KIND in "
                              f"{', '.join(KINDS)}, got {item!r}")  # fmt: skip
        registered = REGISTRY[solver]
        cls = getattr(importlib.import_module(registered.module), registered.cls)
        original = cls.__dict__.get("solve") or cls.solve
        if getattr(original, "_mutation", None):
            continue
        patched = _wrap(kind, original)
        patched._mutation = kind  # type: ignore[attr-defined]
        # a solver class may be shared by several names (pmp, pmp-rt): patch only this name
        cls.solve = _only_for(solver, patched, original)
        applied.append(item)
    return applied


def _only_for(name: str, patched: Callable[..., SolveResult],
              original: Callable[..., SolveResult]) -> Callable[..., SolveResult]:  # fmt: skip
    def solve(self: Any, *args: Any, **kwargs: Any) -> SolveResult:
        return (patched if getattr(self, "name", None) == name else original)(self, *args, **kwargs)

    solve._mutation = True  # type: ignore[attr-defined]
    return solve
