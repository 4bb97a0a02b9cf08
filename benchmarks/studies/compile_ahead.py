"""Compile ahead: set up every solver that later studies of ``make bench`` will set up, so
that gcc compiles their generated C into the compile cache while earlier studies run.

``bench`` starts ``python -m benchmarks compile-ahead --only STUDIES`` in the background
at the lowest CPU priority (``nice`` 19): it takes the cores the running study leaves
idle (the tail of a pool, a study of one worker) and yields them otherwise. A study that
reaches a solver first compiles it itself, or waits for this process's compile of it (the
cache's lock per library, :mod:`solvers.compiled`); nothing is computed twice and no
result depends on which process compiled. A set-up that fails here is reported and
skipped: the study that needs it meets the failure and records it.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from benchmarks.harness.cases import case_scenario
from benchmarks.harness.suite_config import load_suite_config
from formulations.errors import ConfigError
from formulations.problem import build_problem
from formulations.scenario import Scenario, scenario_to_toml
from solvers.reference import SolverRef
from solvers.registry import make_solver


@dataclass(frozen=True)
class SolverSetup:
    """One solver (registered or plugin, with its options) on one scenario: what a study
    builds before its first solve."""

    ref: SolverRef
    scenario: Scenario

    def label(self) -> str:
        return f"{self.ref.label} on {self.scenario.name}"

    def key(self) -> tuple[str, str]:
        """Equal for set-ups that build the same solver: the initial state (a Monte-Carlo
        draw) is not part of the controller."""
        start = (0.0,) * len(self.scenario.initial_state)
        base = dataclasses.replace(self.scenario, initial_state=start)
        return self.ref.label, scenario_to_toml(base)

    def build(self) -> None:
        make_solver(self.ref.name, build_problem(self.scenario), **self.ref.options)


def suite_setups(config: str) -> list[SolverSetup]:
    """The set-ups of a suite config's cases."""
    return [SolverSetup(case.ref, case_scenario(case))
            for case in load_suite_config(config).cases]  # fmt: skip


def distinct(setups: Iterable[SolverSetup]) -> list[SolverSetup]:
    """``setups`` without repeats (:meth:`SolverSetup.key`), in their first order."""
    seen: dict[tuple[str, str], SolverSetup] = {}
    for s in setups:
        seen.setdefault(s.key(), s)
    return list(seen.values())


def compile_ahead(setups: list[SolverSetup],
                  report: Callable[[str], None] = lambda text: print(text, file=sys.stderr)
                  ) -> int:  # fmt: skip
    """Build each of ``setups`` in order; returns how many failed (each reported)."""
    failed = 0
    tic = time.perf_counter()
    for i, setup in enumerate(setups, 1):
        try:
            setup.build()
        except (ConfigError, RuntimeError, ValueError, OSError) as exc:
            failed += 1
            report(f"compile-ahead: {setup.label()}: {type(exc).__name__}: {exc}")
        report(f"compile-ahead: {i}/{len(setups)} set up ({setup.label()})")
    report(f"compile-ahead: {len(setups)} set-ups in {time.perf_counter() - tic:.0f} s, "
           f"{failed} failed")  # fmt: skip
    return failed
