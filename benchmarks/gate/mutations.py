"""Deliberate defects for testing the performance gate (never active unless asked for).

``MOMPC_PERF_MUTATION="KIND:SOLVER"`` (comma-separated for several) patches the solver
class registered as SOLVER in this process:

- ``slow``: every solve does its numerical work twice (a real 2x slowdown inside the
  timed region);
- ``slow=F`` (F > 1, e.g. ``slow=1.2:pmp``): every solve takes F times as long inside the
  timed region: after the solve, the CPU is kept busy for (F - 1) times its wall time;
- ``coldstart``: the warm start is dropped, so every solve starts cold (more iterations);
- ``detune``: the solver sees the measurement of the previous sampling instant (a stale
  state, as from a one-step sensor delay: worse path following).
"""

from __future__ import annotations

import importlib
import os
import time
from collections.abc import Callable
from typing import Any

from formulations.errors import ConfigError
from solvers.base import SolveResult
from solvers.registry import REGISTRY

KINDS = ("slow", "coldstart", "detune")


def _busy_wait(seconds: float) -> None:
    """Keep this thread computing for ``seconds`` of wall time."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def _slowed(factor: float, solve: Callable[..., SolveResult]) -> Callable[..., SolveResult]:
    def slowed(
        self: Any, xi0: Any, alpha: float, warm_start: SolveResult | None = None
    ) -> SolveResult:
        tic = time.perf_counter()
        result = solve(self, xi0, alpha, warm_start)
        _busy_wait((factor - 1.0) * (time.perf_counter() - tic))
        return result

    return slowed


def _factor(kind: str, item: str) -> float | None:
    """F of ``slow=F`` (None for the other kinds); ConfigError unless a finite F > 1."""
    name, eq, value = kind.partition("=")
    if not eq:
        return None
    try:
        factor = float(value)
    except ValueError:
        factor = float("nan")
    if name != "slow" or not factor > 1.0 or factor == float("inf"):
        raise ConfigError(f"MOMPC_PERF_MUTATION: expected slow=F:SOLVER with a factor F > 1, "
                          f"got {item!r}")  # fmt: skip
    return factor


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
        factor = _factor(kind, item)
        if (factor is None and kind not in KINDS) or solver not in REGISTRY:
            raise ConfigError(f"MOMPC_PERF_MUTATION: expected KIND:SOLVER with KIND in "
                              f"{', '.join(KINDS)}, got {item!r}")  # fmt: skip
        registered = REGISTRY[solver]
        cls = getattr(importlib.import_module(registered.module), registered.cls)
        dispatch = cls.__dict__.get("solve")
        if not isinstance(getattr(dispatch, "_mutated", None), dict):
            dispatch = _dispatcher(cls.__dict__.get("solve") or cls.solve)
            cls.solve = dispatch
        mutated: dict[str, Callable[..., SolveResult]] = dispatch._mutated
        if solver in mutated:
            continue
        original = dispatch._original
        mutated[solver] = _wrap(kind, original) if factor is None else _slowed(factor, original)
        applied.append(item)
    return applied


def _dispatcher(original: Callable[..., SolveResult]) -> Callable[..., SolveResult]:
    """A class's ``solve`` that runs the mutated version registered for the instance's
    name (a solver class may be shared by several names: pmp, pmp-rt), else the original."""
    mutated: dict[str, Callable[..., SolveResult]] = {}

    def solve(self: Any, *args: Any, **kwargs: Any) -> SolveResult:
        return mutated.get(getattr(self, "name", ""), original)(self, *args, **kwargs)

    solve._mutated = mutated  # type: ignore[attr-defined]
    solve._original = original  # type: ignore[attr-defined]
    return solve
