"""The physical limit: the least time in which the vehicle can reach the path at all.

A time-optimal OCP solved once per scenario with IPOPT: from the scenario's initial state
(at rest or as given), with the plant's own dynamics (its vehicle, its current, its thrust
limit intersected with the controller's bounds), reach a point within 5 cm of some path
point ``p(sigma)``, sigma >= s_min free, in the least time T. Direct multiple shooting with
``K`` intervals of length T / K, one RK4 step each, thrust held per interval. No controller
can converge sooner: its convergence time (the first sampling instant after which the error
stays below 5 cm) is at least the first time the error drops below 5 cm, which is at least
T_min. The OCP is non-convex: it is started from several guesses of sigma and the least
successful T is kept; the result is verified by re-simulating the thrusts with the plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from benchmarks.harness.plant import rk4, rk4_step, vehicle_dynamics
from benchmarks.harness.scores import path_distance, scenario_radius_m
from benchmarks.studies.contract import Study
from formulations.scenario import Scenario

LIMITS_CSV = "limits.csv"
"""The study's rows, one per scenario."""


@dataclass(frozen=True)
class PhysicalLimit:
    """Outcome of the time-optimal OCP.

    ``time_s``: the least time found (NaN if every start failed); ``sigma``: the path point
    reached; ``verified_error_m``: the path error after re-simulating the optimal thrusts
    with the plant (RK4, 10 substeps per interval); ``starts``/``successes``: multistart.
    """

    scenario: str
    time_s: float
    sigma: float
    verified_error_m: float
    starts: int
    successes: int


def _thrust_bounds(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    lb = np.array(scenario.bounds.lower[:-1])
    ub = np.array(scenario.bounds.upper[:-1])
    limit = scenario.plant.thrust_limit
    if limit is not None:
        lb, ub = np.maximum(lb, -limit), np.minimum(ub, limit)
    return lb, ub


Bounds = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _time_optimal_nlp(scenario: Scenario, x0: np.ndarray, K: int, radius: float
                      ) -> tuple[ca.Function, Bounds]:  # fmt: skip
    """IPOPT on the time-optimal reaching problem from ``x0`` with ``K`` RK4 intervals:
    the solver and its bounds ``(lbx, ubx, lbg, ubg)`` on z = (X, F, T, sigma)."""
    k_in = scenario.nu - 1  # the vehicle's inputs
    X = ca.MX.sym("X", 6, K + 1)
    F = ca.MX.sym("F", k_in, K)
    T = ca.MX.sym("T")
    sigma = ca.MX.sym("sigma")
    rhs = vehicle_dynamics(scenario.experiment)
    h = T / K
    g = [X[:, 0] - x0]
    for k in range(K):
        g.append(X[:, k + 1] - rk4(rhs, X[:, k], F[:, k], k * h, h))
    p_sigma = scenario.path.geometry(sigma)[0]
    miss = ca.sumsqr(X[:2, K] - p_sigma)
    z = ca.vertcat(ca.vec(X), ca.vec(F), T, sigma)
    nlp = {"x": z, "f": T, "g": ca.vertcat(*g, miss)}
    # expanded to SX: faster than the MX graph's virtual machine (docs/scores.md)
    solver = ca.nlpsol("time_optimal", "ipopt", nlp, {
        "expand": True, "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
        "ipopt.tol": 1e-8, "ipopt.max_iter": 500,
    })  # fmt: skip
    f_lb, f_ub = _thrust_bounds(scenario)
    inf = np.inf
    lbx = np.concatenate([np.full(6 * (K + 1), -inf), np.tile(f_lb, K), [1e-3],
                          [scenario.path.s_min]])  # fmt: skip
    ubx = np.concatenate([np.full(6 * (K + 1), inf), np.tile(f_ub, K), [60.0], [inf]])
    ng = 6 * (K + 1)
    lbg = np.concatenate([np.zeros(ng), [0.0]])
    ubg = np.concatenate([np.zeros(ng), [radius**2]])
    return solver, (lbx, ubx, lbg, ubg)


def _reached_error(scenario: Scenario, x0: np.ndarray, thrusts: np.ndarray, T_min: float,
                   K: int) -> float:  # fmt: skip
    """The path distance (m) reached by the plant's own integrator (RK4, 10 substeps an
    interval) under the optimal ``thrusts`` over ``T_min``."""
    k_in = scenario.nu - 1
    plant = rk4_step(scenario.experiment, duration=T_min / K, substeps=10)
    xi = np.concatenate([x0, [0.0]])
    for k in range(K):
        w = np.concatenate([thrusts[k_in * k : k_in * k + k_in], [0.0]])
        xi = np.asarray(plant(xi, w, k * T_min / K)).ravel()
    return float(path_distance(scenario.path, xi[None, :2])[0][0])


def minimum_time(scenario: Scenario, intervals: int = 40, radius: float | None = None
                 ) -> PhysicalLimit:  # fmt: skip
    """Solve the time-optimal reaching problem of ``scenario`` (see module docstring);
    ``radius`` (m) None: the scenario's convergence radius (:func:`scenario_radius_m`)."""
    if radius is None:
        radius = scenario_radius_m(scenario)
    x0 = np.array(scenario.initial_state[:6])
    dist, s_near = path_distance(scenario.path, x0[None, :2])
    if dist[0] <= radius:
        return PhysicalLimit(scenario.name, 0.0, float(s_near[0]), float(dist[0]), 0, 0)
    K, k_in = intervals, scenario.nu - 1  # the vehicle's inputs
    solver, bounds = _time_optimal_nlp(scenario, x0, K, radius)
    lbx, ubx, lbg, ubg = bounds
    best: tuple[float, float, np.ndarray | None] = (math.inf, math.nan, None)
    starts = [float(s_near[0]) + d for d in (0.0, -1.0, 1.0, 2.0)]
    starts = [s for s in starts if s >= scenario.path.s_min]
    successes = 0
    for s0 in starts:
        goal = np.asarray(scenario.path.geometry(s0)[0]).ravel()
        T0 = 2.0 * math.sqrt(max(float(np.hypot(*(goal - x0[:2]))), 0.05) / 2.0) + 0.2
        frac = np.linspace(0.0, 1.0, K + 1)
        X0 = np.tile(x0[:, None], (1, K + 1))
        X0[0] = x0[0] + frac * (goal[0] - x0[0])
        X0[1] = x0[1] + frac * (goal[1] - x0[1])
        guess = np.concatenate([X0.ravel(order="F"), np.zeros(k_in * K), [T0], [s0]])
        sol = solver(x0=guess, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        if solver.stats()["return_status"] != "Solve_Succeeded":
            continue
        successes += 1
        zs = np.asarray(sol["x"]).ravel()
        if zs[-2] < best[0]:
            best = (float(zs[-2]), float(zs[-1]), zs[6 * (K + 1) : 6 * (K + 1) + k_in * K])
    if best[2] is None:
        return PhysicalLimit(scenario.name, math.nan, math.nan, math.nan, len(starts), 0)
    T_min, s_best, thrusts = best
    assert thrusts is not None
    err = _reached_error(scenario, x0, thrusts, T_min, K)
    return PhysicalLimit(scenario.name, T_min, s_best, err, len(starts), successes)


STUDIES = (
    Study("limit", "limit", "T_min per scenario", lambda d: (("limit", "--out", d),),
          (LIMITS_CSV,), alone=False, order=50),
)  # fmt: skip
