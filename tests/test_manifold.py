"""The zero-path-error manifold, v_sr and the feed-forward thrust."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from benchmarks.harness.scores import path_distance
from formulations.manifold import desired_path_speed, feedforward_thrust, manifold_state
from formulations.problem import Problem
from formulations.scenario import ProblemSpec, Scenario
from formulations.vehicle import vehicle_ode


def _on_manifold(scenario: Scenario | ProblemSpec, s: float, sdot: float) -> np.ndarray:
    return np.asarray(ca.evalf(manifold_state(scenario.path, ca.DM(s), ca.DM(sdot)))).ravel()


@pytest.mark.parametrize("sdot", [0.4, 0.707, 1.1])
def test_feedforward_holds_vehicle_on_path(sdot: float) -> None:
    """Start on the manifold, apply tau_ff(s(t), sdot) continuously: the vehicle stays on p(s).

    The closed system (vehicle ODE with the thrust evaluated at the running s) is integrated
    by RK4 with 1 ms steps, so the result is the continuous dynamics to ~1e-10.
    """
    scenario = Scenario()
    xi = ca.SX.sym("xi", 7)
    tau = feedforward_thrust(scenario.vehicle, scenario.path, xi[6], ca.DM(sdot))
    rhs = ca.Function("rhs", [xi], [ca.vertcat(vehicle_ode(scenario.vehicle, xi[:6], tau), sdot)])
    h = 1e-3
    k1 = rhs(xi)
    k2 = rhs(xi + h / 2 * k1)
    k3 = rhs(xi + h / 2 * k2)
    k4 = rhs(xi + h * k3)
    step = ca.Function("step", [xi], [xi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    state = _on_manifold(scenario, 0.3, sdot)
    worst = 0.0
    for _ in range(5000):  # 5 s
        state = np.asarray(step(state)).ravel()
        ref = _on_manifold(scenario, state[6], sdot)
        worst = max(worst, float(np.linalg.norm(state[:6] - ref[:6])))
    assert worst < 1e-7
    dist, _ = path_distance(scenario.path, state[None, :2])
    assert dist[0] < 1e-7


def test_objective_references_vanish_on_manifold(paper_ff: Problem) -> None:
    """On the manifold at the reference speed, both residuals of ``paper-ff`` are zero."""
    sc = paper_ff.spec
    s = 1.3
    vsr = float(ca.evalf(desired_path_speed(sc.path, ca.DM(s), sc.surge_ref)))
    xi = _on_manifold(sc, s, vsr)
    tau = np.asarray(
        ca.evalf(feedforward_thrust(sc.vehicle, sc.path, ca.DM(s), ca.DM(vsr)))
    ).ravel()
    w = np.concatenate([tau, [vsr]])
    l1, l2 = paper_ff.stage_costs(xi, w, s, vsr)
    e1, e2 = paper_ff.terminal_costs(xi, w, s, vsr)
    assert max(float(l1), float(l2), float(e1), float(e2)) < 1e-18


def test_absolute_penalty_state_errors_vanish(paper: Problem) -> None:
    """With w_ref = 0 only the input term remains on the manifold: L = |w|^2_R."""
    s, vs = 2.0, 0.6
    xi = _on_manifold(paper.spec, s, vs)
    w = np.array([10.0, -20.0, 3.0, vs])
    l1, _ = paper.stage_costs(xi, w, s, vs)
    assert float(l1) == pytest.approx(1e-3 * float(np.sum(w**2)), rel=1e-12)


def test_surge_reference_is_desired_surge(paper: Problem) -> None:
    sc = paper.spec
    for s in (0.0, 0.7, 2.5):
        vsr = float(ca.evalf(desired_path_speed(sc.path, ca.DM(s), sc.surge_ref)))
        assert _on_manifold(sc, s, vsr)[3] == pytest.approx(sc.surge_ref, rel=1e-12)


def test_heading_wrap_puts_difference_in_half_open_interval(paper: Problem) -> None:
    for psi in (7.0, -7.0, np.pi / 4 + np.pi, np.pi / 4 - np.pi, 100.0):
        xi = np.array([0.0, 0.0, psi, 0, 0, 0, 0.0])
        out = paper.wrap_heading(xi)
        delta = out[2] - np.pi / 4  # p_psi(0) = atan2(1, 1)
        assert -np.pi < delta <= np.pi + 1e-12
        assert (out[2] - psi) / (2 * np.pi) == pytest.approx(round((out[2] - psi) / (2 * np.pi)))
