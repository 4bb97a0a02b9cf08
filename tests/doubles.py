"""Test doubles registered by the failure tests: a real solver with injected faults."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formulations.problem import Problem
from solvers.base import FloatArray, SolveResult, Status
from solvers.pmp.newton import PmpNewtonSolver


@dataclass
class FaultySolver:
    """``pmp`` that fails on chosen calls: ``fail_on`` returns a finite non-success result,
    ``raise_on`` raises, ``nan_on`` returns NaN inputs. ``warm_seen`` records, per call,
    whether a warm start was passed."""

    fail_on: tuple[int, ...] = ()
    raise_on: tuple[int, ...] = ()
    nan_on: int | None = None
    name: str = "faulty"
    calls: int = 0
    warm_seen: list[bool] = field(default_factory=list)
    _inner: PmpNewtonSolver = field(default_factory=PmpNewtonSolver)

    def setup(self, problem: Problem) -> None:
        self._inner.setup(problem)

    def reset(self) -> None:
        self.calls = 0
        self.warm_seen.clear()

    def settings(self) -> dict[str, Any]:
        return {"fail_on": list(self.fail_on), "raise_on": list(self.raise_on)}

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        k = self.calls
        self.calls += 1
        self.warm_seen.append(warm_start is not None)
        if k in self.raise_on:
            raise RuntimeError(f"injected exception at call {k}")
        result = self._inner.solve(xi0, alpha, warm_start, shift)
        if k in self.fail_on:
            garbage = np.full_like(result.x, 123.0)
            return SolveResult(
                x=garbage, states=result.states, fun=result.fun, status=Status.FAILED,
                nit=result.nit, message="injected",
            )  # fmt: skip
        if k == self.nan_on:
            result.x = result.x.copy()
            result.x[0] = np.nan
        return result


@dataclass
class BrokenSetupSolver(PmpNewtonSolver):
    """``pmp`` whose set-up raises: a run of it ends before its first step (an error row)."""

    name: str = "broken"

    def setup(self, problem: Problem) -> None:
        raise RuntimeError("injected set-up failure")


@dataclass
class LateSolver:
    """``pmp`` whose chosen calls take ``delay`` seconds longer on the clock the harness
    reads: :meth:`clock` replaces ``time.perf_counter`` (the real one plus the delays so
    far), so that a late solve is simulated without waiting. ``plans`` holds every result."""

    late_on: tuple[int, ...] = ()
    delay: float = 0.2
    name: str = "late"
    calls: int = 0
    offset: float = 0.0
    plans: list[SolveResult] = field(default_factory=list)
    _inner: PmpNewtonSolver = field(default_factory=PmpNewtonSolver)
    _real: Any = None

    def clock(self) -> float:
        assert self._real is not None
        return float(self._real()) + self.offset

    def setup(self, problem: Problem) -> None:
        self._inner.setup(problem)

    def reset(self) -> None:
        self.calls = 0
        self.plans.clear()

    def settings(self) -> dict[str, Any]:
        return {"late_on": list(self.late_on), "delay": self.delay}

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        if self.calls in self.late_on:
            self.offset += self.delay
        self.calls += 1
        result = self._inner.solve(xi0, alpha, warm_start, shift)
        self.plans.append(result)
        return result


def nap(job: float, counter: object) -> float:
    """A job for :func:`benchmarks.harness.isolation.supervise`: sleep ``job`` seconds and
    return it."""
    time.sleep(job)
    return job
