"""One benchmark case end to end: scenario -> problem -> solver -> closed loop -> scores.

:func:`run_case` is the single entry point used by the ``run`` command and by the suite;
what crosses it is plain data (a :class:`CaseConfig` in, a summary dict and the per-step
trace out: the run's one record, which the store keeps as a row and a trace file and
``run`` also as summary.json and steps.csv).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import pandas as pd

from benchmarks.harness.closed_loop import RunLog, run_closed_loop
from benchmarks.harness.outcome import run_outcome
from benchmarks.harness.scores import path_distance, score_run
from benchmarks.harness.solver_pool import SolverPool, pool_key, set_up
from benchmarks.harness.trace import run_trace
from benchmarks.harness.value_trace import value_trace_scores
from benchmarks.policies.policy_spec import PolicySpec
from formulations.errors import ConfigError
from formulations.problem import Problem
from formulations.scenario import (
    Scenario,
    check_deadline_ms,
    load_scenario,
    scenario_to_mapping,
)
from formulations.vehicle_identity import vehicle_name
from solvers.base import Solver
from solvers.reference import SolverRef
from solvers.registry import SolverSpec, check_solver_name


@dataclass(frozen=True)
class CaseConfig:
    """Identity of one closed-loop run.

    ``solver`` is a registered name or a plugin, ``solver_options`` its constructor options
    (:attr:`ref` is the two as a :class:`~solvers.reference.SolverRef`); ``policy`` the
    weight policy with its options. ``scenario`` is a name or a file as the user gave it;
    ``resolved_scenario`` is every value of that scenario (read once, here: what the run and
    its hash use, so a worker never reads the file). ``steps`` None means the scenario's own
    duration. ``initial_offset_m`` > 0 or ``initial_heading`` "any" make a Monte-Carlo case:
    the seed draws the initial position uniformly from the disc of that radius about the
    scenario's initial position, and the heading uniformly from (-pi, pi] (see
    :func:`initial_state`). The seed also draws the measurement noise. ``deadline_ms`` (ms,
    None: the scenario's, itself off by default) turns on the deadline mode of
    :func:`~benchmarks.harness.closed_loop.run_closed_loop`.
    """

    solver: str
    policy: PolicySpec
    scenario: str = "paper"
    steps: int | None = None
    solver_options: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    initial_offset_m: float = 0.0
    initial_heading: Literal["scenario", "any"] = "scenario"
    deadline_ms: float | None = None
    resolved_scenario: dict[str, Any] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # the one look-up of the solver's name: the run sets up and labels from the entry
        object.__setattr__(self, "_entry", check_solver_name(self.solver))
        if not isinstance(self.policy, PolicySpec):
            raise ConfigError(f"policy: expected a PolicySpec, got {self.policy!r}")
        loaded = load_scenario(self.scenario)  # validates it: read once, converted once
        object.__setattr__(self, "_loaded", loaded)
        object.__setattr__(self, "resolved_scenario", scenario_to_mapping(loaded))
        if self.steps is not None and (not isinstance(self.steps, int) or self.steps < 1):
            raise ConfigError(f"steps: must be an integer >= 1, got {self.steps!r}")
        if not (math.isfinite(self.initial_offset_m) and self.initial_offset_m >= 0.0):
            raise ConfigError(f"initial_offset_m: must be >= 0, got {self.initial_offset_m!r}")
        if self.initial_heading not in ("scenario", "any"):
            raise ConfigError(f"initial_heading: expected scenario or any, got "
                              f"{self.initial_heading!r}")  # fmt: skip
        check_deadline_ms(self.deadline_ms)

    @property
    def loaded_scenario(self) -> Scenario:
        """The scenario as loaded once (``resolved_scenario`` is its record)."""
        loaded: Scenario = self.__dict__["_loaded"]
        return loaded

    @property
    def solver_entry(self) -> SolverSpec:
        """The solver's registry entry (or its plugin's), looked up once."""
        entry: SolverSpec = self.__dict__["_entry"]
        return entry

    @property
    def randomized(self) -> bool:
        """True when the seed draws the initial state (a Monte-Carlo case)."""
        return self.initial_offset_m > 0.0 or self.initial_heading == "any"

    @property
    def vehicle(self) -> str:
        """The name of the scenario's prediction vehicle (``falcon`` for the paper's
        scenarios, ``custom`` for a scenario file's own coefficients:
        :func:`formulations.vehicle_identity.vehicle_name`)."""
        return vehicle_name(self.loaded_scenario.vehicle)

    @property
    def scenario_name(self) -> str:
        """The scenario's ``name`` (a file's own, or its stem), as runs are labelled."""
        return str(self.resolved_scenario["name"])

    @property
    def ref(self) -> SolverRef:
        """The solver with its options, as one reference."""
        return SolverRef(self.solver, self.solver_options)

    def solver_label(self) -> str:
        """``sqp`` or, with options, ``sqp[qp=daqp]`` (spelt as in the configs)."""
        return self.ref.label

    def label(self) -> str:
        """Short human name, e.g. ``ipopt/logistic(beta=1)/paper`` (seed appended if not 0,
        ``/deadline=100ms`` with a deadline); the scenario by its name, not by the file that
        holds it."""
        seed = f"/seed={self.seed}" if self.seed or self.randomized else ""
        deadline = f"/deadline={self.deadline_ms:g}ms" if self.deadline_ms is not None else ""
        return f"{self.solver_label()}/{self.policy.label}/{self.scenario_name}{seed}{deadline}"

    def identity(self) -> dict[str, Any]:
        """The case as plain data (summary.json's ``case``; the resolved scenario is
        recorded beside it): the policy by its kind, then the options it takes, each by
        name."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.init}
        out["policy"] = self.policy.kind
        return {**out, **self.policy.params, "solver_options": dict(self.solver_options)}


def time_split(log: RunLog) -> dict[str, float]:
    """Median per warm-started step of every time a solver reports in its ``info`` (keys
    ending in ``_s``, e.g. the SQP's linearise/QP build/QP solve split), in ms."""
    keys = sorted({k for step in log.info[1:] for k in step if k.endswith("_s")})
    return {f"{k[:-2]}_median_ms": float(np.median([s.get(k, np.nan) for s in log.info[1:]])) * 1e3
            for k in keys}  # fmt: skip


def initial_state(case: CaseConfig, scenario: Scenario) -> tuple[float, ...]:
    """The case's initial state: the scenario's, or a seeded draw around it (Monte Carlo)."""
    if not case.randomized:
        return scenario.initial_state
    rng = np.random.default_rng([case.seed, 7919])  # its own stream, apart from the noise
    state = np.array(scenario.initial_state)
    radius = case.initial_offset_m * math.sqrt(rng.uniform())
    angle = rng.uniform(-math.pi, math.pi)
    state[0] += radius * math.cos(angle)
    state[1] += radius * math.sin(angle)
    heading = rng.uniform(-math.pi, math.pi)
    if case.initial_heading == "any":
        state[2] = heading
    return tuple(float(v) for v in state)


def case_scenario(case: CaseConfig) -> Scenario:
    """The case's scenario as loaded (never re-read from its file), starting from the
    case's initial state (:func:`initial_state`)."""
    scenario = case.loaded_scenario
    if not case.randomized:
        return scenario
    return dataclasses.replace(scenario, initial_state=initial_state(case, scenario))


def _summary(case: CaseConfig, scenario: Scenario, problem: Problem, solver: Solver,
             log: RunLog, deadline_ms: float | None, nearest: Any, setup_s: float
             ) -> dict[str, Any]:  # fmt: skip
    """The run's summary row: the case and its solver's declarations, the scores from the
    plant trajectory (``nearest``: its path distance), the counters and the outcome."""
    spec = case.solver_entry
    scores = score_run(log, problem, deadline_ms, nearest=nearest)
    outcome = run_outcome(log, scores, problem.dt)
    return {
        "solver": case.solver,
        "solver_settings": solver.settings(),
        "solver_peer": spec.peer,
        "solver_reference": spec.reference,
        "solver_family": spec.family,
        "solver_realtime": spec.realtime,
        "speed_target_ms": spec.speed_target_ms,
        "policy": case.policy.kind,
        **case.policy.columns(),
        "scenario": scenario.name,
        "scenario_source": case.scenario,
        "vehicle": vehicle_name(scenario.vehicle),
        "input_penalty": scenario.input_penalty,
        "steps": int(log.inputs.shape[0]),
        **scores,
        "alpha_final": float(log.alpha[-1]) if log.alpha.size else None,
        "cold_restarts": log.cold_restarts,
        "initial_state": list(scenario.initial_state),
        **{
            column: int(sum(step.get(key, 0.0) for step in log.info))
            for column, key in spec.counters.items()
        },
        "solves_per_step": float(np.mean([s.get("policy_solves", 1.0) for s in log.info]))
        if log.info
        else None,
        **value_trace_scores(log.alpha, log.predicted_J1, log.predicted_J2, log.shifted_value),
        **time_split(log),
        "setup_s": setup_s,
        **outcome,
        "case": case.identity(),
        "scenario_resolved": case.resolved_scenario,
    }


def run_case(case: CaseConfig, on_step: Callable[[int], object] | None = None,
             pool: SolverPool | None = None
             ) -> tuple[dict[str, Any], pd.DataFrame, RunLog]:  # fmt: skip
    """Run ``case``; returns (summary, trace, raw log): the trace is
    :func:`~benchmarks.harness.trace.run_trace`'s. Bad input raises ConfigError.

    The scenario is the case's resolved one (never re-read from its file); ``on_step``
    hears each sampling instant's number as it starts (:func:`run_closed_loop`). With a
    ``pool`` the solver is taken from it where an earlier run set it up for the same
    solver and scenario (``setup_s`` 0), and given back after a run that ended ``ok``
    (:mod:`benchmarks.harness.solver_pool`); without one it is set up for this run."""
    scenario = case_scenario(case)
    spec = case.solver_entry
    key = pool_key(case.solver, case.solver_options, case.resolved_scenario, scenario)
    problem, solver, setup_s = (pool.take(key, spec, scenario, case.solver_options)
                                if pool is not None
                                else set_up(spec, scenario, case.solver_options))  # fmt: skip
    policy = case.policy.build()
    deadline_ms = case.deadline_ms if case.deadline_ms is not None else scenario.deadline_ms
    deadline_s = None if deadline_ms is None else deadline_ms / 1e3
    log = run_closed_loop(problem, scenario.experiment, solver, policy, steps=case.steps,
                          seed=case.seed,
                          deadline_s=deadline_s, on_step=on_step)  # fmt: skip
    if pool is not None and log.run_status == "ok":
        pool.give_back(key, spec, problem, solver)
    nearest = path_distance(scenario.path, log.states[:, :2])
    summary = _summary(case, scenario, problem, solver, log, deadline_ms, nearest, setup_s)
    return summary, run_trace(log, problem.nu, nearest[0]), log
