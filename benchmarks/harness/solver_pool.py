"""The solvers a suite worker keeps set up between its runs.

A suite's runs of one solver (its name and options) on one scenario (every resolved
value and the initial state) differ only in their weighting and their seed, which the
solver never sees: it is given the problem once and each instant's state, weight and warm
start. A worker therefore sets such a solver up for its first run and hands the same
object to the later ones; :func:`~benchmarks.harness.closed_loop.run_closed_loop` calls
its ``reset`` (which forgets every warm start) before each run, as the timing protocol
does when it replays the stored runs with one solver per label and scenario (and checks
that their inputs are the stored ones).

A solver goes back to the pool only after a run that ended ``ok``: one that raised or
diverged is dropped, and the next run sets up a fresh one. Plugin solvers are never
pooled (their ``reset`` is not the repository's to vouch for), nor a solver whose
``reusable`` attribute is False (it keeps state that ``reset`` cannot reach, e.g. a QP
solver inside a library that hot-starts from its previous call). The pool holds at most
:data:`POOL_SIZE` solvers, the least recently used dropped first (a Monte-Carlo sweep's
every draw is a scenario of its own).
"""

from __future__ import annotations

import json
import time
from collections import OrderedDict
from typing import Any

from formulations.problem import Problem, build_problem
from formulations.scenario import Scenario
from solvers.base import Solver
from solvers.registry import SolverSpec, make_solver

POOL_SIZE = 64
"""Most solvers a worker keeps set up (the default study has 44 solver-scenario pairs)."""

PoolKey = tuple[str, str, str]


def pool_key(solver: str, options: dict[str, Any], resolved: dict[str, Any],
             scenario: Scenario) -> PoolKey:  # fmt: skip
    """What a pooled solver must share with a run: the solver's name and options, the
    resolved scenario and the run's initial state (a Monte-Carlo draw's own)."""
    dump = json.dumps([resolved, list(scenario.initial_state)], sort_keys=True, default=str)
    return (solver, json.dumps(options, sort_keys=True, default=str), dump)


def set_up(spec: SolverSpec, scenario: Scenario, options: dict[str, Any]
           ) -> tuple[Problem, Solver, float]:  # fmt: skip
    """A new problem for ``scenario`` and solver ``spec`` set up for it; the set-up's
    wall time (s) third."""
    problem = build_problem(scenario.spec)  # the solver sees the spec, never the experiment
    tic = time.perf_counter()
    solver = make_solver(spec, problem, **options)
    return problem, solver, time.perf_counter() - tic


def reusable(solver: Solver) -> bool:
    """The solver's own word (its ``reusable`` attribute) that a run on it after another
    equals a run on a fresh one; True where it says nothing (a registered solver's
    ``reset`` forgets its warm starts, checked by the parity and the timing protocol)."""
    return bool(getattr(solver, "reusable", True))


class SolverPool:
    """Set-up solvers by :func:`pool_key`, at most ``size`` of them."""

    def __init__(self, size: int = POOL_SIZE) -> None:
        self.size = size
        self._held: OrderedDict[PoolKey, tuple[Problem, Solver]] = OrderedDict()

    def __len__(self) -> int:
        return len(self._held)

    def take(self, key: PoolKey, spec: SolverSpec, scenario: Scenario,
             options: dict[str, Any]) -> tuple[Problem, Solver, float]:  # fmt: skip
        """The pooled problem and solver of ``key`` (taken out of the pool, set-up time 0),
        else new ones (:func:`set_up`); plugins always new."""
        held = None if spec.plugin else self._held.pop(key, None)
        if held is not None:
            return held[0], held[1], 0.0
        return set_up(spec, scenario, options)

    def give_back(self, key: PoolKey, spec: SolverSpec, problem: Problem,
                  solver: Solver) -> None:  # fmt: skip
        """Keep ``solver`` for the next run of ``key`` (not a plugin's), the least recently
        used dropped beyond :attr:`size`."""
        if spec.plugin or self.size <= 0 or not reusable(solver):
            return
        self._held[key] = (problem, solver)
        self._held.move_to_end(key)
        while len(self._held) > self.size:
            self._held.popitem(last=False)
