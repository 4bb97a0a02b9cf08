"""Plugins that misbehave as native code or a careless plugin can, for the isolation tests:
each wraps the registered ``pmp`` solver (through ``solvers.registry.make_solver``, as a
plugin author would) and, at its ``at``-th solve, takes its process down (a segmentation
fault, an exit), never returns, or allocates memory without end. ``WellBehaved`` is the
same wrapper, harmless."""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass, field
from typing import Any

from formulations.problem import Problem
from solvers.base import FloatArray, Solver, SolveResult
from solvers.registry import make_solver

HOG_CHUNK_MB = 64
"""What :class:`MemoryHog` allocates (and touches) at a time, MB."""


@dataclass
class WellBehaved:
    """``pmp`` as it is; subclasses misbehave at solve number ``at`` (1-based)."""

    at: int = 5
    name: str = "well-behaved"
    _inner: Solver | None = field(default=None, repr=False)
    _solves: int = field(default=0, repr=False)

    def setup(self, problem: Problem) -> None:
        self._inner = make_solver("pmp", problem)

    def reset(self) -> None:
        if self._inner is not None:
            self._inner.reset()

    def settings(self) -> dict[str, Any]:
        return {"wraps": "pmp", "at": self.at}

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        assert self._inner is not None
        self._solves += 1
        if self._solves == self.at:
            self.misbehave()
        return self._inner.solve(xi0, alpha, warm_start, shift)

    def misbehave(self) -> None:
        """Nothing, here."""


@dataclass
class SegfaultAtFifth(WellBehaved):
    """Raises SIGSEGV on its own process, as a native-code bug does."""

    name: str = "segfault"

    def misbehave(self) -> None:
        os.kill(os.getpid(), signal.SIGSEGV)


@dataclass
class ExitAtFifth(WellBehaved):
    """Ends its process with exit code 3, no clean-up (``os._exit``)."""

    name: str = "exit-3"

    def misbehave(self) -> None:
        os._exit(3)


@dataclass
class EndlessLoop(WellBehaved):
    """Never returns (a busy loop)."""

    name: str = "endless-loop"

    def misbehave(self) -> None:
        while True:
            time.perf_counter()


@dataclass
class MemoryHog(WellBehaved):
    """Allocates and touches :data:`HOG_CHUNK_MB` MB at a time, up to ``cap_mb`` in all (a
    cap far above the tests' memory limit, so that a harness that fails to stop it fails
    its test instead of the machine), then returns as ``pmp``."""

    cap_mb: int = 4096
    name: str = "memory-hog"
    _held: list[bytes] = field(default_factory=list, repr=False)

    def misbehave(self) -> None:
        for _ in range(self.cap_mb // HOG_CHUNK_MB):
            self._held.append(b"\x01" * (HOG_CHUNK_MB * 2**20))  # written: resident
            time.sleep(0.01)


@dataclass
class Slow(WellBehaved):
    """``pmp`` that takes ``delay_s`` longer at every solve (a run long enough to be
    caught in the middle)."""

    delay_s: float = 0.25
    name: str = "slow"

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        time.sleep(self.delay_s)
        return super().solve(xi0, alpha, warm_start, shift)
