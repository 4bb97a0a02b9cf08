"""One benchmark case end to end: scenario -> problem -> solver -> closed loop -> scores.

:func:`run_case` is the single entry point used by the ``run`` command and by the suite;
what crosses it is plain data (a :class:`CaseConfig` in, a summary dict and a per-step
table out).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
import pandas as pd

from benchmarks.closed_loop import RunLog, run_closed_loop
from benchmarks.scores import path_distance, score_run
from benchmarks.solving_policies import LexicographicWeight, SolvingPolicy, StabilizingWeight
from benchmarks.value_trace import value_trace_scores
from formulations.errors import ConfigError
from formulations.problem import Problem, build_problem
from formulations.scenario import Scenario, load_scenario
from formulations.weights import FixedWeight, LogisticWeight, WeightPolicy
from solvers.registry import check_solver_name, make_solver

WeightKind = Literal["fixed", "logistic", "stabilizing", "lexicographic"]
WEIGHT_KINDS = ("fixed", "logistic", "stabilizing", "lexicographic")
OPTION_ALIASES = {"qp": "qp_solver"}
"""Short option names of the suite configs (``sqp[qp=daqp]``) and the solver field each
stands for; labels spell options the short way, as the configs do."""

STEP_COLUMNS = [
    "t", "x", "y", "psi", "u", "v", "r", "s", "Fu", "Fv", "Fr", "vs", "alpha",
    "path_error", "solve_time_s", "iterations", "status",
]  # fmt: skip


@dataclass(frozen=True)
class CaseConfig:
    """Identity of one closed-loop run.

    ``alpha`` is used by the ``fixed`` policy, ``beta`` by ``logistic`` and ``stabilizing``
    (its target; ``slack`` relaxes the latter's value bound), ``eps`` (relative
    relaxation of J1*) by ``lexicographic``; ``steps`` None
    means the scenario's own duration. ``initial_offset_m`` > 0 or ``initial_heading`` "any"
    make a Monte-Carlo case: the seed draws the initial position uniformly from the disc of
    that radius about the scenario's initial position, and the heading uniformly from
    (-pi, pi] (see :func:`initial_state`). The seed also draws the measurement noise.
    """

    solver: str
    weights: WeightKind = "logistic"
    alpha: float = 0.5
    beta: float = 1.0
    scenario: str = "paper"
    steps: int | None = None
    solver_options: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    eps: float = 0.05
    slack: float = 0.0
    initial_offset_m: float = 0.0
    initial_heading: Literal["scenario", "any"] = "scenario"

    def __post_init__(self) -> None:
        check_solver_name(self.solver)
        if self.weights not in WEIGHT_KINDS:
            raise ConfigError(
                f"weights: expected one of {', '.join(WEIGHT_KINDS)}, got {self.weights!r}"
            )
        self.policy()  # validates alpha or beta
        load_scenario(self.scenario)  # validates the name or the file
        if self.steps is not None and (not isinstance(self.steps, int) or self.steps < 1):
            raise ConfigError(f"steps: must be an integer >= 1, got {self.steps!r}")
        if not (math.isfinite(self.initial_offset_m) and self.initial_offset_m >= 0.0):
            raise ConfigError(f"initial_offset_m: must be >= 0, got {self.initial_offset_m!r}")
        if self.initial_heading not in ("scenario", "any"):
            raise ConfigError(f"initial_heading: expected scenario or any, got "
                              f"{self.initial_heading!r}")  # fmt: skip

    @property
    def randomized(self) -> bool:
        """True when the seed draws the initial state (a Monte-Carlo case)."""
        return self.initial_offset_m > 0.0 or self.initial_heading == "any"

    def policy(self) -> WeightPolicy | SolvingPolicy:
        """The weight policy this case names (a fresh one: solving policies keep state)."""
        if self.weights == "fixed":
            return FixedWeight(self.alpha)
        if self.weights == "stabilizing":
            LogisticWeight(self.beta)  # validates beta
            return StabilizingWeight(self.beta, slack=self.slack)
        if self.weights == "lexicographic":
            return LexicographicWeight(eps_rel=self.eps)
        return LogisticWeight(self.beta)

    def weight_label(self) -> str:
        """``fixed(alpha=0.5)``, ``logistic(beta=1)``, ``stabilizing(beta=10)`` or
        ``lexicographic(eps=0.05)``."""
        if self.weights == "fixed":
            return f"fixed(alpha={self.alpha:g})"
        if self.weights == "lexicographic":
            return f"lexicographic(eps={self.eps:g})"
        if self.weights == "stabilizing" and self.slack:
            return f"stabilizing(beta={self.beta:g},slack={self.slack:g})"
        return f"{self.weights}(beta={self.beta:g})"

    def solver_label(self) -> str:
        """``sqp`` or, with options, ``sqp[qp=daqp]`` (spelt as in the configs)."""
        return solver_label(self.solver, self.solver_options)

    def label(self) -> str:
        """Short human name, e.g. ``ipopt/logistic(beta=1)/paper`` (seed appended if not 0)."""
        seed = f"/seed={self.seed}" if self.seed or self.randomized else ""
        return f"{self.solver_label()}/{self.weight_label()}/{self.scenario}{seed}"


def solver_label(solver: str, options: dict[str, Any]) -> str:
    """``solver`` with its options in brackets, short names first (``sqp[qp=daqp]``), as
    a suite config spells the variant; ``solver`` alone without options."""
    if not options:
        return solver
    short = {long: alias for alias, long in OPTION_ALIASES.items()}
    items = sorted((short.get(k, k), v) for k, v in options.items())
    return f"{solver}[{','.join(f'{k}={v}' for k, v in items)}]"


def steps_table(problem: Problem, log: RunLog) -> pd.DataFrame:
    """Per sampling instant: plant state, applied input (empty on the last row), log columns."""
    n = log.states.shape[0]
    pad = n - log.inputs.shape[0]

    def col(values: np.ndarray, fill: float = math.nan) -> np.ndarray:
        values = np.asarray(values, dtype=float)
        return np.concatenate([values, np.full(max(pad, 0), fill)])[:n]

    error, _ = path_distance(problem.scenario.path, log.states[:, :2])
    data: dict[str, Any] = {"t": log.t}
    for i, name in enumerate(["x", "y", "psi", "u", "v", "r", "s"]):
        data[name] = log.states[:, i]
    for i, name in enumerate(["Fu", "Fv", "Fr", "vs"]):
        data[name] = col(log.inputs[:, i])
    data["alpha"] = col(log.alpha)
    data["path_error"] = error
    data["solve_time_s"] = col(log.solve_time_s)
    data["iterations"] = pd.array(
        list(log.iterations[:n]) + [None] * max(n - len(log.iterations), 0), dtype="Int64"
    )
    data["status"] = (list(log.status) + [""] * n)[:n]
    return pd.DataFrame(data, columns=STEP_COLUMNS)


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


def run_case(case: CaseConfig) -> tuple[dict[str, Any], pd.DataFrame, RunLog]:
    """Run ``case``; returns (summary, steps table, raw log). Bad input raises ConfigError."""
    scenario = load_scenario(case.scenario)
    scenario = dataclasses.replace(scenario, initial_state=initial_state(case, scenario))
    problem = build_problem(scenario)
    policy = case.policy()
    tic = time.perf_counter()
    solver = make_solver(case.solver, problem, **case.solver_options)
    setup_s = time.perf_counter() - tic
    log = run_closed_loop(problem, solver, policy, steps=case.steps, seed=case.seed)
    scores = score_run(
        scenario.path, log.t, log.states, log.inputs, problem.lb, problem.ub, problem.dt,
        scenario.surge_ref, log.solve_time_s, log.iterations, log.status,
    )  # fmt: skip
    status = log.run_status if log.run_status != "ok" else ("failures" if log.failures else "ok")
    spec = check_solver_name(case.solver)
    summary: dict[str, Any] = {
        "solver": case.solver,
        "solver_settings": solver.settings(),
        "solver_peer": spec.peer,
        "solver_reference": spec.reference,
        "solver_family": spec.family,
        "solver_realtime": spec.realtime,
        "speed_target_ms": spec.speed_target_ms,
        "weights": case.weights,
        "alpha": case.alpha if case.weights == "fixed" else None,
        "beta": case.beta if case.weights in ("logistic", "stabilizing") else None,
        "eps": case.eps if case.weights == "lexicographic" else None,
        "slack": case.slack if case.weights == "stabilizing" else None,
        "scenario": scenario.name,
        "input_penalty": scenario.input_penalty,
        "steps": int(log.inputs.shape[0]),
        **scores,
        "alpha_final": float(log.alpha[-1]) if log.alpha.size else None,
        "realtime_ok": bool(log.solve_time_s.size and np.max(log.solve_time_s) <= problem.dt),
        "success": bool(
            scores["convergence_time_s"] is not None
            and scores["violations"] == 0
            and log.run_status != "diverged"
            and log.solve_time_s.size
            and np.max(log.solve_time_s) <= problem.dt
        ),
        "cold_restarts": log.cold_restarts,
        "initial_state": list(scenario.initial_state),
        "stalls": int(sum(step.get("stalled", 0.0) for step in log.info)),
        "solves_per_step": float(np.mean([s.get("policy_solves", 1.0) for s in log.info]))
        if log.info
        else None,
        **value_trace_scores(log.alpha, log.predicted_J1, log.predicted_J2, log.shifted_value),
        **time_split(log),
        "setup_s": setup_s,
        "status": status,
        "message": log.message,
        "case": asdict(case),
    }
    return summary, steps_table(problem, log), log
