"""The solver contract: a Protocol, one status vocabulary and a SciPy-style result.

Conventions: numpy arrays, stage-major. ``states`` is (N+1, 7) ``[x, y, psi, u, v, r, s]``;
``x`` (the decision, SciPy's name) is the input sequence (N, nu): the vehicle's inputs and
``v_s`` (``problem.nu``; the Falcon's ``[F_u, F_v, F_r, v_s]``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from formulations.problem import Problem

FloatArray = NDArray[np.float64]


class Status(str, Enum):
    """Normalised outcome of one solve, the same for every backend."""

    SUCCESS = "success"
    """Converged to the solver's stated tolerance."""
    ITERATION_LIMIT = "iteration_limit"
    """Stopped by an iteration or step budget before the tolerance (real-time variants
    report SUCCESS when their fixed budget is the method itself)."""
    INFEASIBLE = "infeasible"
    NUMERICAL_ERROR = "numerical_error"
    FAILED = "failed"
    """Any other failure, including an exception inside the backend."""
    DEADLINE = "deadline"
    """Stopped by the time budget (:class:`TimeBudgeted`) before the tolerance; the result
    is the solver's last accepted iterate, inside the input bounds, and is applied."""

    @property
    def ok(self) -> bool:
        """Converged (or a real-time variant's fixed budget used)."""
        return self is Status.SUCCESS

    @property
    def usable(self) -> bool:
        """The result may be applied: converged, or stopped at the time budget."""
        return self in (Status.SUCCESS, Status.DEADLINE)


@dataclass
class SolveResult:
    """One open-loop solution.

    Attributes
    ----------
    x : ndarray (N, nu)
        Optimal input sequence.
    states : ndarray (N+1, 7)
        Predicted states (Euler model) under ``x`` as the solver has them.
    fun : float
        The solver's own objective value at return (PMP: including its barrier term).
    status : Status
    nit : int
        Iterations (Newton steps, SQP iterations, IPOPT iterations).
    message : str
        The backend's own status text.
    info : dict
        Solver-specific figures (e.g. residuals, time split), plain numbers only.
    warm : Any
        Solver-private data for the next warm start (e.g. multipliers); never inspected
        by the harness.
    """

    x: FloatArray
    states: FloatArray
    fun: float
    status: Status
    nit: int
    message: str = ""
    info: dict[str, float] = field(default_factory=dict)
    warm: Any = None

    @property
    def first_input(self) -> FloatArray:
        """The input applied to the plant, (4,)."""
        return np.asarray(self.x[0], dtype=float)


class Solver(Protocol):
    """What the closed loop and the CLI need from a solver.

    ``setup`` builds everything (untimed); ``solve`` is timed by the harness and must not
    rebuild; ``reset`` forgets any internal warm-start state.
    """

    name: str

    def setup(self, problem: Problem) -> None: ...

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        """Solve from the measured state ``xi0`` (7,) with weight ``alpha`` in [0, 1].

        ``warm_start`` is the previous sampling instant's result, shifted by one stage
        (``shift`` True), or a result at this same instant used as it is (``shift`` False:
        continuation in alpha), or None for a cold start from the Euler rollout of
        ``[0, 0, 0, v_sr(s0)]``.
        """
        ...

    def reset(self) -> None: ...

    def settings(self) -> dict[str, Any]:
        """The solver's settings as plain data, recorded with every result."""
        ...


@runtime_checkable
class StartsAtState(Protocol):
    """An optional capability: a solver whose set-up is finished at a run's first measured
    state. ``start_at(xi0)`` is called by the closed loop once per run, after ``reset`` and
    outside the timed region, with the state its first solve gets (the controller's start-up
    on its first measurement); a solver that has nothing left to do there does nothing."""

    def start_at(self, xi0: FloatArray) -> None: ...


@runtime_checkable
class TimeBudgeted(Protocol):
    """An optional capability: a solver that turns a time budget into its own stopping rule.

    ``set_time_budget(seconds)`` (untimed, called before a closed-loop run; None: no
    budget) makes every later ``solve`` return by about ``seconds`` of wall time: the
    solver checks the elapsed time inside its iteration (never a thread stopped from
    outside) and, out of time, returns its last accepted iterate with status
    :attr:`Status.DEADLINE`. The harness asks ``isinstance(solver, TimeBudgeted)``; a
    solver without it is timed from outside, and a late result is replaced by the shifted
    previous plan (docs/solvers.md, Deadlines).
    """

    def set_time_budget(self, seconds: float | None) -> None: ...


CORE_TIME = "core_time_s"
"""The ``info`` key of a solve's own core time (s), from the solver's own clock (e.g. its
C code's timer), where it reports one: the step time less the call from Python."""

J1_MULTIPLIER = "j1_multiplier"
"""The ``info`` key of a :class:`J1Bounded` solve: the multiplier of ``J1 <= j1_max``."""


@runtime_checkable
class J1Bounded(Protocol):
    """An optional capability: the epsilon-constraint problem of lexicographic MO-MPC.

    ``solve_bounded(xi0, alpha, j1_max, warm_start, shift)`` minimises
    ``alpha J1 + (1 - alpha) J2`` subject to ``J1 <= j1_max`` and reports the constraint's
    multiplier (>= 0) as ``info[J1_MULTIPLIER]``. The lexicographic policy asks
    ``isinstance(solver, J1Bounded)``; without it, it searches the equivalent weight.
    """

    def solve_bounded(self, xi0: FloatArray, alpha: float, j1_max: float,
                      warm_start: SolveResult | None = None, shift: bool = True
                      ) -> SolveResult: ...  # fmt: skip


BUDGET_USE = 0.8
"""The fraction of a time budget that a solver's own stopping rule plans to use; the rest
is the margin for an iteration slower than those before it, and the return (planning to
the whole budget overran it: docs/solvers.md, "Deadlines")."""


@dataclass
class Stopwatch:
    """The stopping rule of an iterative solver under a time budget (seconds, None: none).

    :meth:`another` is asked before each iteration: True while the time so far plus the
    longest iteration so far fits in :data:`BUDGET_USE` of the budget (the "maximum call"
    estimate of real-time NMPC codes), so that the solve returns before the budget rather
    than after it.
    """

    budget: float | None
    start: float = field(default_factory=time.perf_counter)
    last: float = 0.0
    slowest: float = 0.0

    def __post_init__(self) -> None:
        self.last = self.start

    def lap(self) -> None:
        """Mark the end of an iteration."""
        now = time.perf_counter()
        self.slowest = max(self.slowest, now - self.last)
        self.last = now

    def another(self) -> bool:
        """Whether another iteration fits in the budget (always without one)."""
        if self.budget is None:
            return True
        return time.perf_counter() - self.start + self.slowest <= BUDGET_USE * self.budget

    def remaining(self) -> float | None:
        """Seconds left of the planned :data:`BUDGET_USE` of the budget (None without a
        budget; never below 0)."""
        if self.budget is None:
            return None
        return max(0.0, BUDGET_USE * self.budget - (time.perf_counter() - self.start))


def check_time_budget(seconds: float | None) -> float | None:
    """``seconds`` if it is None or a positive finite number, else a ValueError."""
    if seconds is not None and not (isinstance(seconds, (int, float)) and 0.0 < seconds < math.inf):
        raise ValueError(f"time budget: must be a positive number of seconds, got {seconds!r}")
    return None if seconds is None else float(seconds)
