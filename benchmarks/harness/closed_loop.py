"""The one closed-loop runner: weight policy, timed solve, plant step, per-step log.

At each sampling instant k (t = k dt): measure the plant state, re-wrap its heading
(docs/problem.md, Headings), evaluate the weight policy once, solve (only this call is
timed), apply the first input for one dt. A solving policy
(:mod:`benchmarks.policies.solving`) replaces the last two: it solves as often as it needs
and is timed as a whole. A failed solve (a non-success status or an exception) is recorded
and the previous solution shifted by one stage (clipped to the bounds) is applied instead;
after ``max_consecutive_failures`` failures in a row the next solve is cold-started (a
poisoned warm start is a known cause of failure cascades). A non-finite input from the
solver or a non-finite plant state stops the run with status ``diverged``;
the log keeps every step up to that one.

Deadline mode (``deadline_s``): a solver that implements
:class:`~solvers.base.TimeBudgeted` gets the deadline as its time budget and stops itself
(status ``deadline``, its last accepted iterate applied); any decision that still takes
longer than the deadline is a miss: its result comes too late for this sampling instant,
so the shifted previous plan is applied instead, and the late result warm-starts the next
solve (it was computed from this instant's state). A solve is never stopped from outside.

The plant (:mod:`benchmarks.harness.plant`) simulates the run's
:class:`~formulations.experiment.Experiment`; the solver and the weight policy see the
:class:`~formulations.problem.Problem` only, never the experiment.

When the prediction model carries a current estimate (the spec's ``estimate_current``),
the observer of :mod:`benchmarks.harness.ocean_current_observer` updates it from each
measurement and it is appended to the measured state that every solver and the weight
policy see.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from numpy.typing import NDArray

from benchmarks.harness.ocean_current_observer import CurrentObserver
from benchmarks.harness.plant import Plant
from benchmarks.policies.solving import SolvingPolicy, shifted_cost
from formulations.experiment import Experiment
from formulations.problem import Problem
from formulations.weights import WeightPolicy
from solvers.base import Solver, SolveResult, StartsAtState, Status, TimeBudgeted
from solvers.warmstart import cold_start, shift

FloatArray = NDArray[np.float64]

MAX_CONSECUTIVE_FAILURES = 3
"""Failed solves in a row after which the next solve is cold-started."""


@dataclass
class RunLog:
    """Everything measured in one closed-loop run; K applied inputs, K+1 sampled states.

    ``states[k]`` is the plant state at t = k dt (heading unwrapped); ``inputs[k]`` is the
    input applied on [t_k, t_k + dt). A diverged run ends with the input that produced the
    first non-finite state, so it has as many inputs as states. Per-step arrays of length K:
    ``alpha``, ``solve_time_s`` (wall time of the solver call alone), ``iterations``, ``status``,
    ``predicted_J1``/``predicted_J2`` (objectives of the returned inputs from the measured
    state), ``shifted_value`` (the previous weight's cost of the previous solution shifted
    by one stage, from the measured state: the bound of eq. 22; NaN at the first step),
    ``fallback`` (True where the shifted previous solution was applied),
    ``deadline_miss`` (True where the decision took longer than the deadline, in deadline
    mode: the shifted previous plan was applied), ``current_estimate`` (K, 2) (the
    observer's current estimate, m/s, earth frame, that the step predicted with; NaN when
    the model carries none).
    """

    t: FloatArray
    states: FloatArray
    inputs: FloatArray
    alpha: FloatArray
    solve_time_s: FloatArray
    iterations: NDArray[np.int64]
    status: list[str]
    predicted_J1: FloatArray
    predicted_J2: FloatArray
    shifted_value: FloatArray
    fallback: NDArray[np.bool_]
    deadline_miss: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    current_estimate: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    run_status: str = "ok"
    message: str = ""
    cold_restarts: int = 0
    info: list[dict[str, float]] = field(default_factory=list)

    @property
    def failures(self) -> int:
        """Steps whose solve neither converged nor stopped at the time budget."""
        return sum(s not in (Status.SUCCESS.value, Status.DEADLINE.value) for s in self.status)


CPU_TIME = "cpu_time_s"
"""The per-step info key of the decision's CPU time (s): the process's user and system
time over the timed region (every thread of the process; not the time it waited while
other work ran). Its two reads add a small cost of their own, which the timing protocol
measures and takes off."""


def _finite(result: SolveResult) -> bool:
    return bool(np.isfinite(result.x).all() and np.isfinite(result.states).all())


def _fallback(problem: Problem, last_good: SolveResult | None, xi: FloatArray) -> SolveResult:
    """The plan applied when a solve fails or comes too late: the last good solution
    shifted by one stage from the measured ``xi``; the cold start before any, or where the
    shifted plan is not finite (its extrapolated last state overflowed): a plan that is
    shifted at every failure in a row must not carry a non-finite state into the next."""
    if last_good is not None:
        fb_states, fb_inputs = shift(problem, last_good, xi)
    if last_good is None or not (np.all(np.isfinite(fb_states)) and np.all(np.isfinite(fb_inputs))):
        fb_states, fb_inputs = cold_start(problem, xi)
    return SolveResult(x=fb_inputs, states=fb_states, fun=float("nan"), status=Status.FAILED,
                       nit=0, warm=None)  # fmt: skip


def _shifted_value(problem: Problem, warm: SolveResult | None, xi: FloatArray,
                   alpha: float | None) -> float:  # fmt: skip
    """The eq. (22) bound at this instant (untimed; NaN without a previous solution)."""
    if warm is None or alpha is None or not _finite(warm):
        return float("nan")
    return shifted_cost(problem, warm, xi, alpha)


_SOLVING: dict[type, bool] = {}


def _solving(policy: WeightPolicy | SolvingPolicy) -> bool:
    """``policy`` is a :class:`SolvingPolicy` (checked once per class: a protocol's
    isinstance is slow to run at every sampling instant)."""
    kind = type(policy)
    if kind not in _SOLVING:
        _SOLVING[kind] = isinstance(policy, SolvingPolicy)
    return _SOLVING[kind]


def _decide(
    problem: Problem, solver: Solver, policy: WeightPolicy | SolvingPolicy, xi: FloatArray,
    warm: SolveResult | None,
) -> tuple[SolveResult | None, float, float, str, dict[str, float]]:  # fmt: skip
    """One controller decision: (result, alpha, timed seconds, error text, policy info).

    A plain policy's alpha is evaluated outside the timed region and the solver call alone
    is timed; a solving policy is timed as a whole (its weight search is controller work).
    The same region's CPU time of the process goes to the info as :data:`CPU_TIME`.
    """
    if _solving(policy):
        solving = cast(SolvingPolicy, policy)
        cpu = time.process_time()
        tic = time.perf_counter()
        try:
            decision = solving.decide(problem, solver, xi, warm)
        except Exception as exc:  # a crashing backend is a recorded failure, not a crash
            elapsed = time.perf_counter() - tic
            used = {CPU_TIME: time.process_time() - cpu}
            error = f"{type(exc).__name__}: {exc}"
            return None, solving.target(problem, xi), elapsed, error, used
        elapsed = time.perf_counter() - tic
        used = {CPU_TIME: time.process_time() - cpu}
        return decision.result, decision.alpha, elapsed, "", {**decision.info, **used}
    alpha = cast(WeightPolicy, policy).alpha(problem, xi)
    cpu = time.process_time()
    tic = time.perf_counter()
    try:
        result: SolveResult | None = solver.solve(xi, alpha, warm)
        error = ""
    except Exception as exc:  # a crashing backend is a recorded failure, not a crash
        result, error = None, f"{type(exc).__name__}: {exc}"
    elapsed = time.perf_counter() - tic
    return result, alpha, elapsed, error, {CPU_TIME: time.process_time() - cpu}


@dataclass
class _StepLog:
    """The per-step logs of a run, appended to once per sampling instant."""

    inputs: list[FloatArray] = field(default_factory=list)
    alpha: list[float] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    status: list[str] = field(default_factory=list)
    j1: list[float] = field(default_factory=list)
    j2: list[float] = field(default_factory=list)
    fallback: list[bool] = field(default_factory=list)
    misses: list[bool] = field(default_factory=list)
    bounds: list[float] = field(default_factory=list)
    estimates: list[FloatArray] = field(default_factory=list)
    info: list[dict[str, float]] = field(default_factory=list)

    def record(self, result: SolveResult | None, alpha: float, elapsed: float,
               applied: FloatArray, step_status: str, j1: float, j2: float, fell_back: bool,
               extra: dict[str, float]) -> None:  # fmt: skip
        """Append one sampling instant (``extra``: the solving policy's own figures and the
        decision's CPU time)."""
        self.inputs.append(np.asarray(applied, dtype=float))
        self.alpha.append(alpha)
        self.times.append(elapsed)
        self.iterations.append(result.nit if result is not None else 0)
        self.status.append(step_status)
        self.j1.append(j1)
        self.j2.append(j2)
        self.fallback.append(fell_back)
        self.info.append({**(result.info if result is not None else {}), **extra})


@dataclass
class _Recovery:
    """What a failed or late decision leaves behind: the warm start of the next solve,
    the last good plan, the failures in a row and the cold restarts so far."""

    problem: Problem
    max_consecutive_failures: int
    warm: SolveResult | None = None
    last_good: SolveResult | None = None
    consecutive: int = 0
    restarts: int = 0

    def accept(self, result: SolveResult, late: bool, xi: FloatArray) -> FloatArray:
        """A usable result: its first input, or the shifted previous plan's if ``late``."""
        if late:  # too late for this instant: the shifted previous plan applies
            applied = np.clip(_fallback(self.problem, self.last_good, xi).first_input,
                              self.problem.lb, self.problem.ub)  # fmt: skip
        else:
            applied = result.first_input
        self.consecutive, self.last_good, self.warm = 0, result, result
        return applied

    def reject(self, result: SolveResult | None, xi: FloatArray) -> FloatArray:
        """A failed solve: the shifted previous plan's first input; after
        ``max_consecutive_failures`` in a row, the next solve starts cold."""
        self.consecutive += 1
        fb = _fallback(self.problem, self.last_good, xi)
        applied = np.clip(fb.first_input, self.problem.lb, self.problem.ub)
        self.last_good = fb if self.last_good is not None else None
        if self.consecutive >= self.max_consecutive_failures:
            self.warm, self.consecutive = None, 0
            self.restarts += 1
        else:
            self.warm = result if result is not None and _finite(result) else fb
        return applied


def _failed_status(result: SolveResult | None) -> str:
    """The status recorded for an unusable result (None: the solver raised)."""
    if result is None:
        return Status.FAILED.value
    return result.status.value if not result.status.ok else Status.NUMERICAL_ERROR.value


def _observe(problem: Problem, plant: Plant, observer: CurrentObserver | None,
             log: _StepLog) -> FloatArray:  # fmt: skip
    """The controller's state at this instant: the measurement, the current estimate (if
    the prediction model carries one; logged), the heading wrapped."""
    measured = plant.measure()
    current = observer.update(measured) if observer is not None else None
    log.estimates.append(np.full(2, np.nan) if current is None else current)
    return problem.wrap_heading(problem.augment(measured, current))


def _decide_instant(problem: Problem, solver: Solver, policy: WeightPolicy | SolvingPolicy,
                    xi: FloatArray, recovery: _Recovery, log: _StepLog,
                    deadline_s: float | None) -> tuple[FloatArray | None, str]:  # fmt: skip
    """Decide one sampling instant from ``xi`` and record it in ``log``: the input applied
    and the solver's error message of a failed solve (""), or (None, why) when the solver
    returned a non-finite input (the run has diverged)."""
    warm = recovery.warm
    result, alpha, elapsed, error, extra = _decide(problem, solver, policy, xi, warm)
    late = deadline_s is not None and elapsed > deadline_s
    log.misses.append(late)
    log.bounds.append(_shifted_value(problem, warm, xi, log.alpha[-1] if log.alpha else None))
    if result is not None and not np.isfinite(result.first_input).all():
        nan = float("nan")
        log.record(result, alpha, elapsed, result.first_input,
                   Status.NUMERICAL_ERROR.value, nan, nan, False, extra)  # fmt: skip
        return None, f"non-finite input from the solver ({result.message})"
    usable = result is not None and result.status.usable and _finite(result)
    if usable:
        assert result is not None
        applied = recovery.accept(result, late, xi)
        step_status, note = result.status.value, ""
    else:
        step_status, note = _failed_status(result), error
        applied = recovery.reject(result, xi)
    if result is not None and _finite(result):
        _, j1, j2 = problem.evaluate(xi, result.x, alpha)
    else:
        j1 = j2 = float("nan")
    log.record(result, alpha, elapsed, applied, step_status, j1, j2,
               not (usable and not late), extra)  # fmt: skip
    return applied, note


def run_closed_loop(
    problem: Problem,
    experiment: Experiment,
    solver: Solver,
    policy: WeightPolicy | SolvingPolicy,
    steps: int | None = None,
    max_consecutive_failures: int = MAX_CONSECUTIVE_FAILURES,
    seed: int = 0,
    deadline_s: float | None = None,
    on_step: Callable[[int], object] | None = None,
) -> RunLog:
    """Simulate ``experiment`` for ``steps`` sampling periods (default: its T / dt), the
    controller ``solver`` solving ``problem``.

    ``max_consecutive_failures`` failed solves in a row trigger a cold start of the next;
    ``seed`` draws the plant's measurement noise (if the experiment has any); ``deadline_s``
    (s, None: off) is the deadline mode of the module docstring. ``on_step`` hears the
    number (1-based) of each sampling instant as it starts, outside the timed region: the
    suite's supervisor knows from it how far a run got when its process died.
    """
    if experiment.dt != problem.dt:
        raise ValueError(
            f"the experiment's dt {experiment.dt!r} s is not the problem's "
            f"{problem.dt!r} s (the plant holds each input one sampling period)"
        )
    K = experiment.steps if steps is None else steps
    plant = Plant(experiment, seed=seed)
    if isinstance(solver, TimeBudgeted):
        solver.set_time_budget(deadline_s)
    solver.reset()
    if isinstance(policy, SolvingPolicy):
        policy.reset()
    observer = CurrentObserver(problem.dt) if problem.estimates_current else None
    log = _StepLog()
    recovery = _Recovery(problem, max_consecutive_failures)
    states = [plant.state.copy()]
    run_status, message = "ok", ""
    for k in range(K):
        if on_step is not None:
            on_step(k + 1)
        xi = _observe(problem, plant, observer, log)
        if k == 0 and isinstance(solver, StartsAtState):
            solver.start_at(xi)  # untimed: the controller's start-up
        applied, note = _decide_instant(problem, solver, policy, xi, recovery, log, deadline_s)
        if applied is None:
            run_status, message = "diverged", note
            break
        if note and not message:
            message = note
        new_state = plant.step(applied)
        if not np.isfinite(new_state).all():
            run_status, message = "diverged", "non-finite plant state"
            break
        states.append(new_state.copy())
    return _run_log(problem, states, log, run_status, message, recovery.restarts)


def _run_log(problem: Problem, states: list[FloatArray], log: _StepLog, run_status: str,
             message: str, restarts: int) -> RunLog:  # fmt: skip
    """The run's :class:`RunLog` from its states and its per-step log."""
    return RunLog(
        t=np.round(np.arange(len(states)) * problem.dt, 10), states=np.array(states),
        inputs=np.array(log.inputs).reshape(-1, problem.nu),
        alpha=np.array(log.alpha), solve_time_s=np.array(log.times),
        iterations=np.array(log.iterations, dtype=np.int64), status=log.status,
        predicted_J1=np.array(log.j1), predicted_J2=np.array(log.j2),
        shifted_value=np.array(log.bounds[: len(log.j1)]),
        fallback=np.array(log.fallback, dtype=bool),
        deadline_miss=np.array(log.misses, dtype=bool),
        current_estimate=np.array(log.estimates).reshape(-1, 2),
        run_status=run_status, message=message,
        cold_restarts=restarts, info=log.info,
    )  # fmt: skip
