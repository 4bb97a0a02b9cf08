"""Scores of one closed-loop run (docs/scores.md), computed from the plant trajectory only.

Nothing here reads the controller's predictions or its path parameter: the path error is
the distance from the plant's (x, y) to the nearest point of the path curve.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from benchmarks.harness.closed_loop import RunLog
from formulations.nearest import NEAREST_NEWTON_STEPS, nearest_function
from formulations.paths import Path
from formulations.problem import Problem
from formulations.scenario import Scenario
from formulations.spec import ProblemSpec
from formulations.vehicle import VehicleParams
from formulations.vehicle_identity import convergence_radius_m

FloatArray = NDArray[np.float64]

CONVERGENCE_RADIUS_M = 0.05
"""Path error (m) below which the Falcon counts as converged; on any vehicle the radius is
the same fraction of its length (:func:`scenario_radius_m`)."""
MIN_PATH_PROGRESS = 0.1
"""The least :func:`path_progress` of a successful run: moving along the path at a tenth
of the desired speed (a run that converges and then stands still on the path scores 0;
the slowest weighting of the default study, stabilizing beta = 10 on paper, 0.12)."""
INPUT_NAMES = ("Fu", "Fv", "Fr", "vs")
"""The input slots as the scores and traces name them: the vehicle's force inputs in order
(the Falcon's ``[F_u (N), F_v (N), F_r (N m)]``, a matrix vehicle's own ``f_1 .. f_k``; a
vehicle with fewer than three leaves the last slots empty) and ``v_s`` (1/s)."""


def input_slots(inputs: FloatArray) -> FloatArray:
    """``inputs`` (n, k + 1) in the four slots of :data:`INPUT_NAMES` (n, 4): the ``k``
    force inputs first, NaN in the slots a vehicle does not have, ``v_s`` last."""
    inputs = np.asarray(inputs, dtype=float)
    out = np.full((inputs.shape[0], len(INPUT_NAMES)), np.nan)
    k = inputs.shape[1] - 1
    out[:, :k] = inputs[:, :k]
    out[:, -1] = inputs[:, k]
    return out


def input_labels(scenario: ProblemSpec | Scenario) -> list[tuple[str, str, float, float]]:
    """Per input of ``scenario``'s vehicle and ``v_s``: its slot column (:data:`INPUT_NAMES`),
    its label ``name (unit)`` and its bounds (the Falcon's ``F_u (N)``, ...)."""
    vehicle = scenario.vehicle
    if isinstance(vehicle, VehicleParams):
        names = [("F_u", "N"), ("F_v", "N"), ("F_r", "N m")]
    else:
        names = list(zip(vehicle.inputs, vehicle.units, strict=True))
    labels = [f"{n} ({u})" for n, u in names] + ["v_s (1/s)"]
    lo, hi = scenario.bounds.lower, scenario.bounds.upper
    return [
        (col, label, lo[i], hi[i])
        for i, (col, label) in enumerate(zip(slot_names(scenario.nu), labels, strict=True))
    ]


def slot_names(nu: int) -> tuple[str, ...]:
    """The names of :data:`INPUT_NAMES` that an input of ``nu`` entries fills, in order."""
    return (*INPUT_NAMES[: nu - 1], INPUT_NAMES[-1])


def scenario_radius_m(scenario: ProblemSpec | Scenario) -> float:
    """The convergence radius (m) of runs of ``scenario``: a fixed fraction of its
    prediction vehicle's length (:func:`formulations.vehicle_identity.convergence_radius_m`;
    :data:`CONVERGENCE_RADIUS_M` on the Falcon)."""
    return convergence_radius_m(scenario.vehicle)


def radius_text(radius: float) -> str:
    """A convergence radius for messages: ``5 cm`` below a metre, else ``3.81 m``."""
    return f"{radius * 100:.3g} cm" if radius < 1.0 else f"{radius:.3g} m"


def starting_error_m(scenario: Scenario) -> float:
    """Distance (m) of the scenario's initial position from its path."""
    error, _ = path_distance(scenario.path, np.asarray(scenario.initial_state[:2])[None, :])
    return float(error[0])


def path_distance(
    path: Path, xy: FloatArray, grid: int | None = None, newton: int = NEAREST_NEWTON_STEPS
) -> tuple[FloatArray, FloatArray]:
    """Distance (m) from each point of ``xy`` (M, 2) to the path, and the nearest s.

    The path's closed form where it has one (:meth:`Path.nearest_exact`); otherwise
    :func:`formulations.nearest.nearest_function` (a grid of ``grid`` points, default the
    path's ``search_grid``, then ``newton`` Newton steps) over each point's search interval.
    """
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    if grid is None:
        exact = path.nearest_exact(xy)
        if exact is not None:
            return exact
        grid = path.search_grid
    lo, hi = path.search_interval(xy)
    rows = (xy[:, 0], xy[:, 1], lo, hi)
    distance, s = nearest_function(path, grid, newton)(*(np.reshape(r, (1, -1)) for r in rows))
    return np.asarray(distance).reshape(-1), np.asarray(s).reshape(-1)


def convergence_index(error: FloatArray, radius: float = CONVERGENCE_RADIUS_M) -> int | None:
    """First sample index after which ``error < radius`` for the rest of the run, or None."""
    outside = np.flatnonzero(~(error < radius))
    if outside.size == 0:
        return 0
    first = int(outside[-1]) + 1
    return first if first < error.size else None


def input_margins(inputs: FloatArray, lb: FloatArray, ub: FloatArray) -> FloatArray:
    """Per applied input and channel, ``min(w - lb, ub - w) / (ub - lb)``; < 0 is a violation."""
    return np.minimum(inputs - lb, ub - inputs) / (ub - lb)


def _nan_to_none(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def score_run(log: RunLog, problem: Problem, deadline_ms: float | None = None,
              nearest: tuple[FloatArray, FloatArray] | None = None) -> dict[str, Any]:  # fmt: skip
    """The scores of docs/scores.md from the run's sampled plant trajectory and applied
    inputs (``log``), against the path, bounds, sampling period and desired surge of
    ``problem``.

    ``deadline_ms`` is the run's deadline (None: the sampling period counts as it, for the
    miss count). Convergence is within the scenario's radius (:func:`scenario_radius_m`),
    stored as ``convergence_radius_m``. ``nearest``: :func:`path_distance` of the states if
    the caller has it (None: computed here). Units: m, s, m/s, N^2 s (effort), ms (solve
    times). Undefined values are None.
    """
    path, surge_ref = problem.spec.path, problem.spec.surge_ref
    lb, ub, dt = problem.lb, problem.ub, problem.dt
    t, states, inputs = log.t, log.states, log.inputs
    iterations, statuses = log.iterations, log.status
    error, s_near = path_distance(path, states[:, :2]) if nearest is None else nearest
    radius = scenario_radius_m(problem.spec)
    k_conv = convergence_index(error, radius)
    T = float(t[-1]) if t.size else 0.0
    scores: dict[str, Any] = {"path_error_final_m": _nan_to_none(float(error[-1])),
                              "convergence_radius_m": radius}  # fmt: skip
    if k_conv is None:
        scores.update(convergence_time_s=None, path_rms_m=None, path_max_m=None)
    else:
        tail = error[k_conv:]
        scores.update(
            convergence_time_s=float(t[k_conv]),
            path_rms_m=float(np.sqrt(np.mean(tail**2))),
            path_max_m=float(np.max(tail)),
        )
    late = t >= T / 2.0 - 1e-9
    scores["path_progress"] = _nan_to_none(path_progress(path, t, states, surge_ref, s_near))
    surge = states[late, 3]
    scores["speed_rms"] = _nan_to_none(float(np.sqrt(np.mean((surge - surge_ref) ** 2))))
    scores["speed_mean"] = _nan_to_none(float(np.mean(surge)))
    margins = input_margins(inputs, lb, ub)
    scores["constraint_margin"] = _nan_to_none(float(np.min(margins))) if margins.size else None
    scores["violations"] = int(np.sum(margins < 0.0))
    names = slot_names(problem.nu)
    lowest = np.min(margins, axis=0) if margins.size else []
    scores["margin_per_input"] = {n: float(m) for n, m in zip(names, lowest, strict=False)}
    scores["effort"] = float(np.sum(inputs[:, :-1] ** 2) * dt)
    scores.update(solve_time_scores(log.solve_time_s, dt, deadline_ms))
    scores.update(
        iterations_median=float(np.median(iterations[1:] if iterations.size > 1 else iterations))
        if iterations.size else None,
        failures=int(sum(s not in ("success", "deadline") for s in statuses)),
        deadline_stops=int(sum(s == "deadline" for s in statuses)),
    )  # fmt: skip
    return scores


def path_progress(path: Path, t: FloatArray, states: FloatArray, surge_ref: float,
                  s_near: FloatArray | None = None) -> float:  # fmt: skip
    """How fast the vehicle moves along its path over the run's second half, as a fraction
    of the desired surge ``surge_ref`` (m/s): the mean of the plant's ground velocity (by
    differences of its sampled positions) along the path's forward tangent at the nearest
    point (``s_near``: the nearest path parameter of every state, if the caller has it).
    About 1 for a vehicle that follows the path at the desired speed, 0 for one that stands
    still on it, negative for one that goes back along it; nan with fewer than two samples
    in the window."""
    late = np.flatnonzero(t >= t[-1] / 2.0 - 1e-9) if t.size else np.zeros(0, dtype=int)
    if late.size < 2:
        return math.nan
    xy = states[late, :2]
    near = path_distance(path, xy[:-1])[1] if s_near is None else np.asarray(s_near)[late[:-1]]
    _, dp, _ = (np.asarray(a).reshape(2, -1) for a in path.geometry(near.reshape(1, -1)))
    tangent = dp / np.maximum(np.linalg.norm(dp, axis=0), 1e-12)
    velocity = np.diff(xy, axis=0).T / np.diff(t[late])
    return float(np.mean(np.sum(velocity * tangent, axis=0)) / surge_ref)


def solve_time_scores(solve_time_s: FloatArray, dt: float, deadline_ms: float | None
                      ) -> dict[str, Any]:  # fmt: skip
    """Step-time scores (ms): the cold first solve, median, p95 and p99 of the warm-started
    rest, the worst case over every step (the first included), and the steps longer than
    the deadline (``deadline_ms``, or the sampling period ``dt`` (s) without one)."""
    ms = np.asarray(solve_time_s, dtype=float) * 1e3
    warm = ms[1:] if ms.size > 1 else ms
    limit = dt * 1e3 if deadline_ms is None else deadline_ms
    return {
        "solve_first_ms": float(ms[0]) if ms.size else None,
        "solve_median_ms": float(np.median(warm)) if warm.size else None,
        "solve_p95_ms": float(np.percentile(warm, 95)) if warm.size else None,
        "solve_p99_ms": float(np.percentile(warm, 99)) if warm.size else None,
        "solve_max_ms": float(np.max(ms)) if ms.size else None,
        "deadline_ms": deadline_ms,
        "deadline_misses": int(np.sum(ms > limit)),
    }
