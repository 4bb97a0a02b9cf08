"""Weight policies that solve the OCP themselves: the stabilizing weight and lexicographic MO-MPC.

A plain policy (:mod:`formulations.weights`) picks alpha from the state and the closed loop
solves once. These policies pick alpha *by solving*: each sampling instant they call the
solver several times and hand the closed loop the solution they settled on, so their whole
decision (every solve plus the bookkeeping) is the controller's per-step cost.

- ``stabilizing``: the weight subproblem of the paper's eq. (22), after Bemporad and
  Munoz de la Pena, "Multiobjective model predictive control", Automatica 45 (2009): choose
  the alpha closest to the logistic target alpha_d subject to ``V*(xi, alpha) <= J_alpha``.
  The bound used here: ``J_alpha = alpha_prev J1(U~) + (1 - alpha_prev) J2(U~)``, the cost,
  from the measured state and under the previous weight, of the previous solution shifted by
  one stage (last input repeated), on the Euler prediction model. ``alpha_prev`` always meets
  it (the optimum is no worse than a feasible sequence), so the subproblem is feasible; the
  value ``V(t) = V*(xi_t, alpha_t)`` then never exceeds the shifted sequence's cost, and it
  is non-increasing wherever that cost is below ``V(t-1)`` (the standard terminal
  conditions, which this problem does not impose; the report measures what happens).
  Making it affordable: ``V*(xi, .)`` is concave (a minimum of functions affine in alpha)
  with slope ``J1* - J2*`` (envelope theorem), so ``{alpha : V* <= J_alpha}`` is at most two
  intervals at the ends of [0, 1], and a Newton step on the tangent from a feasible point
  lands on a feasible point closer to alpha_d. One solve when alpha_d is feasible; a few
  warm-started solves otherwise.
- ``lexicographic``: minimise J1 (alpha = 1), then minimise J2 subject to
  ``J1 <= J1* + eps`` with ``eps = eps_rel J1* + eps_abs`` (eps_abs: the J1 cost of a 1 cm
  position error held over the horizon). Solvers with a ``solve_bounded``
  method (IPOPT) take the constraint directly; every other solver (PMP, SQP) gets the same
  point from the weighted sum: the KKT conditions of the epsilon-constraint problem with
  multiplier mu are those of ``alpha J1 + (1 - alpha) J2`` with ``alpha = mu / (1 + mu)``,
  and the optimal J1 falls monotonically in alpha, so a bracketed root search on
  ``J1(alpha) = J1* + eps`` finds it. (This reaches the supported points of the front; the
  tests check that it matches IPOPT's direct constraint.) PMP has no native constraint: a
  barrier on ``J1`` couples all stages and would break the stage-wise Riccati structure of
  its Newton step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from formulations.errors import ConfigError
from formulations.problem import Problem
from formulations.weights import LogisticWeight
from solvers.base import J1_MULTIPLIER, FloatArray, J1Bounded, Solver, SolveResult
from solvers.warmstart import shifted_inputs


@dataclass
class Decision:
    """What a solving policy settled on at one sampling instant.

    ``result`` is None when every solve failed; ``info`` holds plain numbers for the log
    (the target alpha, the bound, the number of solves).
    """

    alpha: float
    result: SolveResult | None
    solves: int
    info: dict[str, float] = field(default_factory=dict)


@runtime_checkable
class SolvingPolicy(Protocol):
    """A weight policy that solves: one :meth:`decide` per sampling instant."""

    @property
    def kind(self) -> str: ...

    def reset(self) -> None:
        """Forget the previous instant (start of a run)."""
        ...

    def target(self, problem: Problem, xi: FloatArray) -> float:
        """The alpha the policy would start from (logged when every solve fails)."""
        ...

    def decide(
        self, problem: Problem, solver: Solver, xi: FloatArray, warm: SolveResult | None
    ) -> Decision: ...


@dataclass
class _Point:
    result: SolveResult
    J1: float
    J2: float

    def value(self, alpha: float) -> float:
        return alpha * self.J1 + (1.0 - alpha) * self.J2


class InstantSolves:
    """Solves at one sampling instant for several alphas, cached by alpha.

    The first solve is warm-started from the closed loop's warm start (shifted by one stage);
    each later one from the successful solve at the nearest alpha (continuation, not
    shifted). J1 and J2 are recomputed on the Euler rollout of the returned inputs. A failed
    or crashing solve is remembered as None.
    """

    def __init__(
        self, problem: Problem, solver: Solver, xi: FloatArray, warm: SolveResult | None
    ) -> None:
        self.problem, self.solver, self.xi, self.warm = problem, solver, xi, warm
        self.points: dict[float, _Point | None] = {}
        self.raw: dict[float, SolveResult] = {}
        self.errors: list[str] = []
        self.other_solves = 0
        self.iterations = 0

    @property
    def solves(self) -> int:
        return len(self.points) + self.other_solves

    def at(self, alpha: float) -> _Point | None:
        """The (cached) solution at ``alpha``, or None if that solve failed."""
        if alpha in self.points:
            return self.points[alpha]
        done = [(abs(a - alpha), a) for a, pt in self.points.items() if pt is not None]
        try:
            if done:
                near = self.points[min(done)[1]]
                assert near is not None
                result = self.solver.solve(self.xi, alpha, near.result, shift=False)
            else:
                result = self.solver.solve(self.xi, alpha, self.warm)
        except Exception as exc:  # recorded; the policy decides with what it has
            self.errors.append(f"{type(exc).__name__}: {exc}")
            self.points[alpha] = None
            return None
        self.iterations += result.nit
        self.raw[alpha] = result
        point = self.wrap(result)
        self.points[alpha] = point
        return point

    def wrap(self, result: SolveResult) -> _Point | None:
        """``result`` with its objectives, or None if it is not a finite success."""
        if not (result.status.ok and np.all(np.isfinite(result.x))):
            return None
        _, j1, j2 = self.problem.evaluate(self.xi, result.x, 0.5)
        if not (math.isfinite(j1) and math.isfinite(j2)):
            return None
        return _Point(result, j1, j2)


def shifted_cost(problem: Problem, previous: SolveResult, xi: FloatArray, alpha: float) -> float:
    """``alpha J1 + (1 - alpha) J2`` of ``previous`` shifted by one stage, from ``xi`` on the
    Euler model: the bound J_alpha of eq. (22) for the previous weight ``alpha``."""
    return problem.evaluate(xi, shifted_inputs(previous), alpha)[0]


def _check_unit(name: str, value: float, low: float = 0.0) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > low):
        raise ConfigError(f"{name}: must be a finite number > {low:g}, got {value!r}")


@dataclass
class StabilizingWeight:
    """Eq. (22) with the shifted-solution bound (module docstring).

    Parameters
    ----------
    beta : float
        Slope of the logistic target alpha_d (eq. 18).
    alpha_tol : float
        Newton stops when a step moves alpha by less than this.
    max_newton : int
        Newton steps per side of alpha_d.
    rtol : float
        ``V* <= J_alpha (1 + rtol)`` counts as feasible (solver tolerance).
    slack : float
        Relaxed bound ``V* <= J_alpha (1 + slack)``: 0 is eq. (22) as stated; a small slack
        lets the weight come down (each step's value may rise by at most that fraction).
    alpha_min : float
        The search range is ``[alpha_min, 1]``; 0.5 is the low end of the logistic target's
        own range (Er >= 0), which also keeps the slow small-alpha QPs out of the search.
    """

    beta: float = 10.0
    slack: float = 0.0
    alpha_min: float = 0.5
    alpha_tol: float = 1e-4
    max_newton: int = 6
    rtol: float = 1e-9
    kind: str = "stabilizing"
    _previous_alpha: float | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self._logistic = LogisticWeight(self.beta)
        _check_unit("alpha_tol", self.alpha_tol)
        if not (isinstance(self.slack, (int, float)) and 0.0 <= self.slack < 1.0):
            raise ConfigError(f"slack: must be in [0, 1), got {self.slack!r}")

    def reset(self) -> None:
        self._previous_alpha = None

    def target(self, problem: Problem, xi: FloatArray) -> float:
        return self._logistic.alpha(problem, xi)

    def bound(self, problem: Problem, xi: FloatArray, warm: SolveResult) -> float:
        """``J_alpha``: the previous weight's cost of the shifted previous solution."""
        assert self._previous_alpha is not None
        return shifted_cost(problem, warm, xi, self._previous_alpha)

    def decide(
        self, problem: Problem, solver: Solver, xi: FloatArray, warm: SolveResult | None
    ) -> Decision:
        alpha_d = self.target(problem, xi)
        solves = InstantSolves(problem, solver, xi, warm)
        if warm is None or self._previous_alpha is None:  # first instant: no bound yet
            return self._finish(alpha_d, solves, alpha_d, math.inf)
        bound = self.bound(problem, xi, warm)
        bound *= 1.0 + self.slack
        limit = bound * (1.0 + self.rtol) + self.rtol

        def feasible(point: _Point | None, alpha: float) -> bool:
            return point is not None and point.value(alpha) <= limit

        if feasible(solves.at(alpha_d), alpha_d):
            return self._finish(alpha_d, solves, alpha_d, bound)
        best: float | None = None
        previous = self._previous_alpha
        for end in (min(self.alpha_min, alpha_d), 1.0):
            start = previous if (previous - alpha_d) * (end - alpha_d) > 0 else end
            if not feasible(solves.at(start), start):
                continue
            alpha = self._newton(solves, start, alpha_d, bound, feasible)
            if best is None or abs(alpha - alpha_d) < abs(best - alpha_d):
                best = alpha
        if best is None:  # no feasible alpha found (a local solve missed alpha_prev's optimum)
            best = previous
            solves.at(best)
        return self._finish(best, solves, alpha_d, bound)

    def _newton(self, solves: InstantSolves, alpha: float, alpha_d: float, bound: float,
                feasible: Any) -> float:  # fmt: skip
        """From a feasible ``alpha``, tangent steps towards ``alpha_d``; every accepted
        point is feasible (by concavity, checked by the solve)."""
        for _ in range(self.max_newton):
            point = solves.at(alpha)
            assert point is not None
            slope = point.J1 - point.J2  # dV*/dalpha
            if slope == 0.0:
                break
            trial = alpha + (bound - point.value(alpha)) / slope
            if not (min(alpha, alpha_d) < trial < max(alpha, alpha_d)):
                trial = alpha_d if (trial - alpha) * (alpha_d - alpha) > 0 else alpha
            if abs(trial - alpha) < self.alpha_tol or not feasible(solves.at(trial), trial):
                break
            alpha = trial
        return alpha

    def _finish(self, alpha: float, solves: InstantSolves, alpha_d: float, bound: float
                ) -> Decision:  # fmt: skip
        point = solves.at(alpha)
        self._previous_alpha = alpha
        info = {
            "alpha_target": alpha_d,
            "value_bound": bound,
            "policy_solves": solves.solves,
            "policy_iterations": solves.iterations,
        }
        result = point.result if point is not None else solves.raw.get(alpha)
        return Decision(alpha, result, solves.solves, info)


LexMethod = Literal["auto", "constraint", "weight"]

ALPHA_FLOOR = 0.01
"""The low end of the weights the searches try before alpha = 0 (the pure speed objective,
whose QP OSQP solves slowest: docs/problem.md, "Weight policies")."""


@dataclass
class LexicographicWeight:
    """Minimise J1, then J2 subject to ``J1 <= J1* (1 + eps_rel) + eps_abs``.

    ``eps_abs`` (:meth:`slack`) is the J1 cost of holding a position error of ``tolerance_m``
    over the horizon: a purely relative eps vanishes with J1* on the path, which pins the
    speed objective (docs/problem.md, "Weight policies").

    ``method``: ``constraint`` (the solver's ``solve_bounded``), ``weight`` (the equivalent
    weighted sum, found by a bracketed root search on alpha), ``auto`` (constraint where the
    solver has it). ``tol`` is the relative accuracy of ``J1 = J1* + eps`` in the weight
    method (as a fraction of eps).
    """

    eps_rel: float = 0.05
    tolerance_m: float = 0.01
    method: LexMethod = "auto"
    tol: float = 1e-3
    max_search: int = 12
    kind: str = "lexicographic"
    _previous_alpha: float = field(default=0.5, repr=False)

    def __post_init__(self) -> None:
        _check_unit("eps", self.eps_rel)
        if self.method not in ("auto", "constraint", "weight"):
            raise ConfigError(f"method: expected auto, constraint or weight, got {self.method!r}")

    def reset(self) -> None:
        self._previous_alpha = 0.5

    def target(self, problem: Problem, xi: FloatArray) -> float:
        return self._previous_alpha

    def decide(
        self, problem: Problem, solver: Solver, xi: FloatArray, warm: SolveResult | None
    ) -> Decision:
        solves = InstantSolves(problem, solver, xi, warm)
        first = solves.at(1.0)
        if first is None:
            return Decision(1.0, solves.raw.get(1.0), solves.solves,
                            {"policy_solves": solves.solves})  # fmt: skip
        j1_max = first.J1 * (1.0 + self.eps_rel) + self.slack(problem)
        bounded = isinstance(solver, J1Bounded)
        if self.method == "constraint" and not bounded:
            raise ConfigError(f"lexicographic: solver {solver.name!r} has no J1 constraint; "
                              "use method = weight")  # fmt: skip
        if isinstance(solver, J1Bounded) and self.method != "weight":
            alpha, result, extra = self._constrained(solves, solver, first, j1_max)
        else:
            alpha, point, extra = self._by_weight(solves, j1_max)
            result = point.result if point is not None else solves.raw.get(alpha)
        self._previous_alpha = alpha
        info = {
            "j1_star": first.J1,
            "j1_max": j1_max,
            "policy_solves": solves.solves,
            "policy_iterations": solves.iterations,
            **extra,
        }
        return Decision(alpha, result, solves.solves, info)

    def slack(self, problem: Problem) -> float:
        """The absolute part of eps: the J1 cost of a position error of ``tolerance_m`` at
        every stage of the horizon, ``N (Q1_x + Q1_y) / 2 tolerance_m^2``."""
        q = problem.spec.cost_weights.Q1
        return problem.N * 0.5 * (q[0] + q[1]) * self.tolerance_m**2

    def _constrained(self, solves: InstantSolves, solver: J1Bounded, first: _Point,
                     j1_max: float
                     ) -> tuple[float, SolveResult | None, dict[str, float]]:  # fmt: skip
        """The epsilon-constraint solve from the J1 optimum; alpha = mu / (1 + mu)."""
        try:
            result = solver.solve_bounded(solves.xi, 0.0, j1_max, first.result, shift=False)
        except Exception as exc:
            solves.errors.append(f"{type(exc).__name__}: {exc}")
            return 1.0, None, {}
        solves.other_solves += 1
        solves.iterations += result.nit
        mu = max(float(result.info.get(J1_MULTIPLIER, 0.0)), 0.0)
        return mu / (1.0 + mu), result, {J1_MULTIPLIER: mu}

    def _by_weight(self, solves: InstantSolves, j1_max: float
                   ) -> tuple[float, _Point | None, dict[str, float]]:  # fmt: skip
        """Illinois regula falsi on ``f(alpha) = J1*(alpha) - j1_max``, f falling in alpha.

        The bracket's upper end is alpha = 1 (f < 0); the lower end is found from the previous
        instant's alpha by quartering towards 0 (alpha = 0, the pure speed objective, is
        solved only if nothing above it has f > 0: it is the slowest QP of all).
        """
        top = solves.points[1.0]
        assert top is not None
        eps = j1_max - top.J1
        hi, f_hi = 1.0, top.J1 - j1_max
        best_alpha, best = 1.0, top
        guess = min(max(self._previous_alpha, ALPHA_FLOOR), 1.0 - 1e-6)
        lo, f_lo = math.nan, math.nan
        while True:  # find lo with f(lo) > 0
            point = solves.at(guess)
            if point is None:
                return best_alpha, best, {}
            f = point.J1 - j1_max
            if f > 0.0:
                lo, f_lo = guess, f
                break
            hi, f_hi = guess, f
            if point.J2 < best.J2:
                best_alpha, best = guess, point
            if guess == 0.0:
                return 0.0, point, {}  # the J2 optimum already meets the J1 bound
            guess = guess * 0.25 if guess > ALPHA_FLOOR / 4 else 0.0
        side = 0
        for _ in range(self.max_search):
            if abs(f_lo) <= self.tol * eps or hi - lo < 1e-9:
                break
            guess = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
            point = solves.at(guess)
            if point is None:
                break
            f = point.J1 - j1_max
            if f <= 0.0 and point.J2 < best.J2:
                best_alpha, best = guess, point  # meets the J1 bound, lowest J2 so far
            if abs(f) <= self.tol * eps:
                break
            if f > 0.0:
                lo, f_lo = guess, f
                if side == -1:
                    f_hi /= 2.0
                side = -1
            else:
                hi, f_hi = guess, f
                if side == 1:
                    f_lo /= 2.0
                side = 1
        return best_alpha, best, {}
