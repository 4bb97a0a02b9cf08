"""The vehicle model, the Euler prediction model against RK4, and AD derivatives vs FD."""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np
import pytest

from benchmarks.harness.plant import rk4_step
from benchmarks.policies.policy_spec import logistic
from formulations.problem import Problem
from formulations.scenario import Scenario, load_scenario
from tests.tolerances import FD_REL

MOVING = np.array([0.0, 0.0, 0.3, 1.2, -0.4, 0.6, 0.0])


def _kinetic(p: Problem, xi: np.ndarray) -> float:
    veh = p.spec.vehicle
    return 0.5 * (veh.M_x * xi[3] ** 2 + veh.M_y * xi[4] ** 2 + veh.M_psi * xi[5] ** 2)


def test_zero_thrust_decays_kinetic_energy(paper: Problem) -> None:
    step = rk4_step(load_scenario("paper").experiment)
    xi, w = MOVING.copy(), np.zeros(4)
    energies = [_kinetic(paper, xi)]
    for _ in range(100):
        xi = np.asarray(step(xi, w, 0.0)).ravel()
        energies.append(_kinetic(paper, xi))
    assert np.all(np.diff(energies) < 0.0)
    assert energies[-1] < 0.05 * energies[0]


def _error_at(dt: float, integrator: str, horizon_s: float = 0.4) -> float:
    scenario = Scenario(dt=dt)
    exact = rk4_step(scenario.experiment, duration=horizon_s, substeps=400)
    w = np.array([300.0, -200.0, 50.0, 0.7])
    truth = np.asarray(exact(MOVING, w, 0.0)).ravel()
    n = round(horizon_s / dt)
    if integrator == "euler":
        from formulations.problem import build_problem

        step = build_problem(scenario).step
    else:
        rk4 = rk4_step(scenario.experiment, substeps=1)
        step = lambda xi, w: rk4(xi, w, 0.0)  # noqa: E731
    xi = MOVING.copy()
    for _ in range(n):
        xi = np.asarray(step(xi, w)).ravel()
    return float(np.linalg.norm(xi - truth))


@pytest.mark.parametrize(("integrator", "order"), [("euler", 1), ("rk4", 4)])
def test_integrator_convergence_order(integrator: str, order: int) -> None:
    e1, e2 = _error_at(0.02, integrator), _error_at(0.01, integrator)
    observed = np.log2(e1 / e2)
    assert observed == pytest.approx(order, abs=0.3)


def _fd_jacobian(f: ca.Function, args: list[np.ndarray], which: int, h: float = 1e-6) -> np.ndarray:
    base = [np.array(a, dtype=float) for a in args]
    cols = []
    for i in range(base[which].size):
        plus = [a.copy() for a in base]
        minus = [a.copy() for a in base]
        scale = max(1.0, abs(base[which].flat[i]))
        plus[which].flat[i] += h * scale
        minus[which].flat[i] -= h * scale
        cols.append(
            (np.asarray(f(*plus)).ravel() - np.asarray(f(*minus)).ravel()) / (2 * h * scale)
        )
    return np.array(cols).T


def _ad_jacobian(f: ca.Function, args: list[np.ndarray], which: int) -> np.ndarray:
    syms = [
        ca.SX.sym(f"a{i}", *np.atleast_1d(a).reshape(a.shape[0], -1).shape)
        for i, a in enumerate(args)
    ]
    out = f(*syms)
    jac = ca.Function("ad_jacobian", syms, [ca.jacobian(out, syms[which])])
    return np.asarray(jac(*args))


@pytest.mark.parametrize("name", ["step", "stage_residual", "terminal_residual"])
def test_ad_derivatives_match_finite_differences(paper_ff: Problem, name: str) -> None:
    f = getattr(paper_ff, name)
    xi = np.array([1.1, 0.7, 0.4, 0.9, 0.05, -0.2, 1.0])
    w = np.array([250.0, -40.0, 12.0, 0.8])
    args = (
        [xi, w] if name == "step" else [xi, w, np.array([1.05]), np.array([0.75]), np.array([0.6])]
    )
    for which in (0, 1):
        ad = _ad_jacobian(f, args, which)
        fd = _fd_jacobian(f, args, which)
        scale = np.maximum(np.abs(ad), 1.0)
        assert np.max(np.abs(ad - fd) / scale) < FD_REL * 1e2  # FD truncation ~ h^2 * f'''


def test_reduced_gradient_matches_finite_differences(paper: Problem) -> None:
    xi0 = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    rng = np.random.default_rng(3)
    U = np.column_stack([rng.normal(0, 300, (10, 3)), rng.uniform(0.2, 1.5, 10)])
    Us = ca.SX.sym("U", 4, 10)
    J1, J2 = paper.objectives(xi0, Us)
    grad = ca.Function("g", [Us], [ca.gradient(0.3 * J1 + 0.7 * J2, Us)])
    ad = np.asarray(grad(U.T)).T
    fd = np.zeros_like(U)
    for k in range(10):
        for i in range(4):
            h = 1e-6 * max(1.0, abs(U[k, i]))
            Up, Um = U.copy(), U.copy()
            Up[k, i] += h
            Um[k, i] -= h
            fd[k, i] = (paper.evaluate(xi0, Up, 0.3)[0] - paper.evaluate(xi0, Um, 0.3)[0]) / (2 * h)
    assert np.allclose(ad, fd, rtol=FD_REL * 1e2, atol=1e-6 * np.max(np.abs(ad)))


def test_a_vehicle_scaled_k_times_with_its_thrust_follows_the_same_path(tmp_path: Any) -> None:
    """The model is linear in its coefficients and the forces: every coefficient and the
    force bounds times k, the force entries of R1 and R2 over k^2, is the same optimal
    control problem in scaled forces. The closed loop (the PMP, the paper's scenario, 40
    steps) follows the same path, and every force is k times as large."""
    from benchmarks.harness.cases import CaseConfig, run_case
    from formulations.vehicle import VehicleParams

    k = 2.0
    veh = {f.name: getattr(VehicleParams(), f.name) * k for f in dataclasses.fields(VehicleParams)}
    lines = ['name = "double"', "[vehicle]", *(f"{n} = {v!r}" for n, v in veh.items()),
             "[bounds]", f"lower = [{-2000 * k}, {-2000 * k}, {-900 * k}, 0.0]",
             f"upper = [{2000 * k}, {2000 * k}, {900 * k}, 2.0]", "[cost_weights]",
             f"R1 = [{1e-3 / k**2}, {1e-3 / k**2}, {1e-3 / k**2}, 1e-3]",
             f"R2 = [{1e-3 / k**2}, {1e-3 / k**2}, {1e-3 / k**2}, 1e-3]"]  # fmt: skip
    scaled = tmp_path / "double.toml"
    scaled.write_text("\n".join(lines) + "\n")
    runs = [run_case(CaseConfig(solver="pmp", policy=logistic(1.0), scenario=sc, steps=40))[1]
            for sc in ("paper", str(scaled))]  # fmt: skip
    base, big = runs
    assert np.max(np.abs(base[["x", "y", "psi", "u"]].to_numpy()
                         - big[["x", "y", "psi", "u"]].to_numpy())) < 1e-6  # fmt: skip
    forces = base[["Fu", "Fv", "Fr"]].dropna().to_numpy()
    np.testing.assert_allclose(big[["Fu", "Fv", "Fr"]].dropna().to_numpy(), k * forces,
                               rtol=1e-6, atol=1e-6 * np.abs(forces).max())  # fmt: skip
