"""The matrix vehicle: the Falcon as its diagonal case, the refusals of bad matrices, the
supply vessel against its published linear model, and the named vehicles' scenarios."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pytest

from benchmarks.cli.main import main
from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.harness.plant import rk4_step
from benchmarks.policies.policy_spec import logistic
from formulations.errors import ConfigError
from formulations.manifold import feedforward_thrust
from formulations.matrix_vehicle import IDENTITY, MatrixVehicle
from formulations.named_vehicles import (
    GRAVITY,
    NAMED_VEHICLES,
    SUPPLY_BOUNDS,
    SUPPLY_D_BIS,
    SUPPLY_LENGTH,
    SUPPLY_M_BIS,
    SUPPLY_MASS,
)
from formulations.parameters import structure_key
from formulations.problem import FUNCTIONS, build_problem
from formulations.scenario import NAMED_SCENARIOS, scenario_from_mapping
from formulations.vehicle import VehicleParams, as_matrix_vehicle
from reports.study_description import _vehicle_text

FALCON_TABLE: dict[str, Any] = {
    "model": "matrix", "M": [[283.6, 0, 0], [0, 593.2, 0], [0, 0, 29.0]],
    "D_linear": [[26.9, 0, 0], [0, 35.8, 0], [0, 0, 3.5]],
    "D_quadratic": [[241.3, 0, 0], [0, 503.8, 0], [0, 0, 76.9]],
    "B": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "inputs": ["F_u", "F_v", "F_r"],
    "units": ["N", "N", "N m"],
}  # fmt: skip


@pytest.mark.parametrize("name", ["paper", "paper-ff", "current-ofs"])
def test_the_falcon_as_a_matrix_vehicle_has_the_same_functions(name: str) -> None:
    diagonal = NAMED_SCENARIOS[name]()
    assert isinstance(diagonal.vehicle, VehicleParams)
    matrix = as_matrix_vehicle(diagonal.vehicle)
    a = build_problem(diagonal)
    b = build_problem(dataclasses.replace(diagonal, vehicle=matrix, plant_vehicle=matrix))
    assert b.parametric is not a.parametric  # its own graphs, not the diagonal ones
    rng = np.random.default_rng(7)
    for fn in FUNCTIONS:
        fa, fb = getattr(a, fn), getattr(b, fn)
        for _ in range(3):
            args = [ca.DM(rng.uniform(-1.0, 1.0, fa.sparsity_in(i).shape))
                    for i in range(fa.n_in())]  # fmt: skip
            for x, y in zip(fa.call(args), fb.call(args), strict=True):
                np.testing.assert_allclose(np.array(y), np.array(x), rtol=1e-12, atol=1e-12,
                                           err_msg=fn)  # fmt: skip


def test_the_falcons_named_scenarios_keep_the_diagonal_model() -> None:
    paper_ff = build_problem(NAMED_SCENARIOS["paper-ff"]())
    assert "vehicle.m" in paper_ff.parametric.theta_names
    assert build_problem(NAMED_SCENARIOS["vehicle-falcon"]()).parametric is paper_ff.parametric


def test_a_non_identity_b_maps_the_inputs() -> None:
    """The same vehicle with its inputs halved in B gives the same motion under twice the
    inputs, and its feed-forward input is twice as large."""
    sc = NAMED_SCENARIOS["paper-ff"]()
    assert isinstance(sc.vehicle, VehicleParams)
    base = as_matrix_vehicle(sc.vehicle)
    half = dataclasses.replace(base, B=((0.5, 0, 0), (0, 0.5, 0), (0, 0, 0.5)))
    a = build_problem(dataclasses.replace(sc, vehicle=base))
    b = build_problem(dataclasses.replace(sc, vehicle=half))
    xi = np.array([0.3, 0.1, 0.2, 0.8, 0.05, 0.1, 0.4])
    w = np.array([100.0, -50.0, 20.0, 1.0])
    np.testing.assert_allclose(np.array(b.ode(xi, [*(2 * w[:3]), w[3]])),
                               np.array(a.ode(xi, w)), rtol=1e-13)  # fmt: skip
    # the residual's input part: w - w_ff; zero w shows -w_ff
    ra = np.array(a.stage_residual(xi, np.zeros(4), 0.4, 1.0, 1.0)).ravel()
    rb = np.array(b.stage_residual(xi, np.zeros(4), 0.4, 1.0, 1.0)).ravel()
    np.testing.assert_allclose(rb[7:10], 2 * ra[7:10], rtol=1e-12)


@pytest.mark.parametrize(("change", "message"), [
    ({"M": [[283.6, 1, 0], [0, 593.2, 0], [0, 0, 29.0]]}, "vehicle.M: must be symmetric"),
    ({"M": [[283.6, 0, 0], [0, -593.2, 0], [0, 0, 29.0]]}, "vehicle.M: must be positive definite"),
    ({"D_linear": [[26.9, 0, 0], [0, 35.8, 80], [0, 0, 3.5]]}, "vehicle.D_linear: adds energy"),
    ({"D_quadratic": [[241.3, 0, 0], [0, -1, 0], [0, 0, 76.9]]},
     "vehicle.D_quadratic[1][1]: adds energy"),
    ({"D_cubic": [[0, 0, 0], [0, 0, 0], [0, 0, -2]]}, "vehicle.D_cubic[2][2]: adds energy"),
    ({"B": [[1, 0, 0], [0, 1, 0], [1, 1, 0]]}, "vehicle.B: must be of full column rank"),
    ({"B": [[1, 0], [0, 1]]}, "vehicle.B: expected a 3 x k matrix"),
    ({"M": [[283.6, 0, 0], [0, 593.2], [0, 0, 29.0]]}, "vehicle.M[1]: expected a row of 3"),
    ({"D_linear": [[26.9, 0, 0], [0, math.nan, 0], [0, 0, 3.5]]},
     "vehicle.D_linear[1][1]: must be finite"),
    ({"units": ["N", "N"]}, "vehicle.units: expected 3 non-empty strings"),
    ({"units": None}, "vehicle.units: required"),
    ({"model": "tensor"}, "vehicle.model: expected one of diagonal, matrix"),
    ({"X_u": 3.0}, "vehicle.X_u: unknown key"),
])  # fmt: skip
def test_a_bad_matrix_vehicle_is_refused_naming_the_field(change: dict[str, Any],
                                                          message: str) -> None:  # fmt: skip
    table = {**FALCON_TABLE, **change}
    table = {k: v for k, v in table.items() if v is not None}
    with pytest.raises(ConfigError, match=f"^{message}".replace("[", r"\[").replace("]", r"\]")):
        scenario_from_mapping({"vehicle": table})


def test_a_plant_table_names_itself_and_a_named_vehicle_is_a_base() -> None:
    with pytest.raises(ConfigError, match=r"^plant_vehicle\.M: must be positive definite"):
        scenario_from_mapping({"plant_vehicle": {**FALCON_TABLE, "M": [[1, 0, 0], [0, 1, 0],
                                                                       [0, 0, -1]]}})  # fmt: skip
    sc = scenario_from_mapping({"vehicle": {"base": "supply", "D_cubic": [[1, 0, 0], [0, 0, 0],
                                                                         [0, 0, 0]]}})  # fmt: skip
    assert sc.vehicle.M == NAMED_VEHICLES["supply"].vehicle.M  # type: ignore[union-attr]
    assert sc.plant_vehicle == sc.vehicle


def test_the_supply_vessel_is_its_published_model() -> None:
    """M and D_linear are the bis matrices of Fossen, Sagatun and Sorensen (1996)
    dimensionalised; from rest under a constant surge force the plant follows the
    published linear model's u(t) = X/d11 (1 - exp(-d11 t / m11)), and under a constant
    force in every axis it settles at the linear model's nu = D^-1 tau."""
    v = NAMED_VEHICLES["supply"].vehicle
    t_inv = np.diag([1.0, 1.0, SUPPLY_LENGTH])
    M = SUPPLY_MASS * t_inv @ np.array(SUPPLY_M_BIS) @ t_inv
    D = SUPPLY_MASS * math.sqrt(GRAVITY / SUPPLY_LENGTH) * t_inv @ np.array(SUPPLY_D_BIS) @ t_inv
    np.testing.assert_allclose(np.array(v.M), M, rtol=1e-15)  # type: ignore[union-attr]
    np.testing.assert_allclose(np.array(v.D_linear), D, rtol=1e-15)  # type: ignore[union-attr]
    sc = NAMED_SCENARIOS["vehicle-supply"]()
    f = 0.3  # of X_max
    step = rk4_step(sc.experiment, duration=60.0, substeps=600)
    xi = np.array(step(np.zeros(7), [f, 0.0, 0.0, 0.0], 0.0)).ravel()
    m11, d11 = M[0, 0], D[0, 0]
    expected = f * SUPPLY_BOUNDS[0] / d11 * (1.0 - math.exp(-d11 * 60.0 / m11))
    assert xi[3] == pytest.approx(expected, rel=1e-9)
    assert xi[4] == 0.0 and xi[5] == 0.0  # no sway or yaw from a surge force
    # a force in every axis: the turn's C(nu) is second order in the small speeds
    tiny = np.array([1e-5, 1e-5, 1e-5])  # of the bounds: speeds ~1e-4 m/s
    settle = rk4_step(sc.experiment, duration=3000.0, substeps=3000)
    xi = np.array(settle(np.zeros(7), [*tiny, 0.0], 0.0)).ravel()
    linear = np.linalg.solve(D, np.array(SUPPLY_BOUNDS) * tiny)
    np.testing.assert_allclose(xi[3:6], linear, rtol=2e-4)


def test_every_named_vehicle_has_its_scenario() -> None:
    assert next(iter(NAMED_VEHICLES)) == "falcon"
    for name, named in NAMED_VEHICLES.items():
        sc = NAMED_SCENARIOS[f"vehicle-{name}"]()
        assert sc.vehicle == named.vehicle and sc.input_penalty == "deviation"
        assert sc.path.amplitude == named.path_scale  # type: ignore[attr-defined]
    falcon = NAMED_SCENARIOS["vehicle-falcon"]()
    assert dataclasses.replace(falcon, name="paper-ff") == NAMED_SCENARIOS["paper-ff"]()


def test_pmp_and_ipopt_agree_in_closed_loop_on_the_supply_vessel() -> None:
    """The converged solvers' closed loops on vehicle-supply: path RMS within 1e-6 relative
    over 60 steps (the paper scenarios' tolerance), every solve a success."""
    runs = {s: run_case(CaseConfig(solver=s, policy=logistic(1.0), scenario="vehicle-supply",
                                   steps=60))[0]
            for s in ("pmp", "ipopt")}  # fmt: skip
    for summary in runs.values():
        assert summary["failures"] == 0 and summary["success"], summary["message"]
    a, b = runs["pmp"]["path_rms_m"], runs["ipopt"]["path_rms_m"]
    assert abs(a - b) <= 1e-6 * b, (a, b)


def test_the_vehicles_command_lists_the_falcon_first(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["vehicles"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:3] == ["name", "model", "mass"]
    assert lines[1].split()[:3] == ["falcon", "diagonal", "116"]
    assert lines[2].split()[:3] == ["supply", "matrix", "6e+06"]
    assert "Fossen, Sagatun & Sorensen (1996)" in lines[2]


def test_the_falcon_as_a_matrix_vehicle_has_the_same_closed_loop(tmp_path: Path) -> None:
    """pmp's closed loop on paper-ff and on the Falcon written as a matrix vehicle: the
    same trajectory to 1e-12 m over 60 steps."""
    file = tmp_path / "falcon-matrix.toml"
    rows = "\n".join(f"{k} = {v!r}".replace("'", '"') for k, v in FALCON_TABLE.items())
    file.write_text(f'base = "paper-ff"\n[vehicle]\n{rows}\n')
    tracks = [run_case(CaseConfig(solver="pmp", policy=logistic(1.0), scenario=sc,
                                  steps=60))[1][["x", "y"]].to_numpy()
              for sc in ("paper-ff", str(file))]  # fmt: skip
    assert np.abs(tracks[0] - tracks[1]).max() <= 1e-12


def test_the_report_names_a_matrix_vehicle() -> None:
    text = _vehicle_text(NAMED_SCENARIOS["vehicle-supply"]())
    assert text == "; the vehicle: the named vehicle supply (offshore supply vessel, 3 inputs)"


OTTER_TABLE: dict[str, Any] = {
    "base": "otter", "B": [[1, 1], [0, 0], [0.395, -0.395]], "inputs": ["T_port", "T_stbd"],
    "units": ["N", "N"],
}  # fmt: skip


@pytest.mark.parametrize(("change", "message"), [
    ({"inputs": ["a", "b", "c"]}, "vehicle.inputs: expected 2 non-empty strings"),
    ({"B": [[1, 2], [0, 0], [1, 2]]}, "vehicle.B: must be of full column rank"),
    ({"B": [[1, 1], [0, 0, 1], [1, -1]]}, "vehicle.B[1]: expected a row of 2 numbers"),
    ({"B": [[1, 1, 1, 1], [0, 0, 0, 0], [1, -1, 1, -1]]}, "vehicle.B: expected a 3 x k matrix"),
])  # fmt: skip
def test_an_underactuated_vehicle_is_refused_naming_the_field(change: dict[str, Any],
                                                              message: str) -> None:  # fmt: skip
    doc = {"base": "vehicle-otter", "vehicle": {**OTTER_TABLE, **change}}
    with pytest.raises(ConfigError, match=f"^{message}".replace("[", r"\[").replace("]", r"\]")):
        scenario_from_mapping(doc)


def test_the_bounds_and_weights_follow_the_vehicles_inputs() -> None:
    with pytest.raises(ConfigError, match=r"^bounds.lower: expected 3 entries \(the vehicle's 2 "
                                          r"inputs and v_s\), got 4"):  # fmt: skip
        scenario_from_mapping({"base": "paper-ff", "vehicle": {"base": "otter"}})
    with pytest.raises(ConfigError, match=r"^cost_weights.R1: expected 3 entries"):
        scenario_from_mapping({"base": "vehicle-otter", "cost_weights": {"R1": [1, 1, 1, 1]}})
    with pytest.raises(ConfigError, match=r"^plant_vehicle: has 3 inputs, the vehicle 2"):
        scenario_from_mapping({"base": "vehicle-otter", "plant_vehicle": {"base": "falcon"}})


def test_the_input_size_follows_the_vehicle() -> None:
    """NU = k + 1 everywhere: the problem's bounds and functions, theta's B^+ (k x 3) and
    M^-1 B (3 x k), the plant; the Falcon's structure key is unchanged."""
    sc = NAMED_SCENARIOS["vehicle-otter"]()
    p = build_problem(sc)
    assert (p.nu, p.lb.shape, p.ub.shape) == (3, (3,), (3,))
    assert p.step.size1_in(1) == 3 and p.stage_residual.size1_out(0) == 2 * (7 + 3)
    names = p.parametric.theta_names
    assert [n for n in names if "B_pinv" in n][-1] == "vehicle.B_pinv.12"
    assert [n for n in names if "M_inv_B" in n][-1] == "vehicle.M_inv_B.21"
    assert structure_key(sc)[-2:] == ("matrix", 2)
    assert structure_key(NAMED_SCENARIOS["vehicle-supply"]())[-1] == "matrix"
    state = np.asarray(rk4_step(sc.experiment)(np.zeros(7), [50.0, 50.0, 0.5], 0.0)).ravel()
    assert state[3] > 0 and state[4] == 0 and state[5] == 0  # equal thrusts: straight ahead


def test_the_feedforward_of_an_underactuated_vehicle_is_the_least_squares_input() -> None:
    """paper-ff's input reference on the Otter: ``f_ff = B^+ tau_ff``, the input whose
    generalised force is nearest the manifold's (the sway force it cannot give left out)."""
    sc = NAMED_SCENARIOS["vehicle-otter"]()
    vehicle = sc.vehicle
    assert isinstance(vehicle, MatrixVehicle)
    s, sdot = ca.SX.sym("s"), ca.SX.sym("sdot")
    f_ff = ca.Function("f", [s, sdot], [feedforward_thrust(vehicle, sc.path, s, sdot)])
    tau_ff = ca.Function("t", [s, sdot], [feedforward_thrust(
        dataclasses.replace(vehicle, B=IDENTITY, inputs=("X", "Y", "N"), units=("N",) * 3),
        sc.path, s, sdot)])  # fmt: skip
    B = np.array(vehicle.B)
    for point in ((0.3, 0.8), (4.0, 1.1), (11.0, 0.6)):
        tau = np.asarray(tau_ff(*point)).ravel()
        expected = np.linalg.lstsq(B, tau, rcond=None)[0]
        np.testing.assert_allclose(np.asarray(f_ff(*point)).ravel(), expected, rtol=1e-10)
        assert abs(tau[1]) > 0.1  # a turn asks for a sway force the vehicle has not


def test_the_otter_is_its_published_model() -> None:
    """The source (Fossen's Otter model, docs/problem.md) states the maximum speed, 6 knots,
    which both propellers' bollard pull ahead holds (its X_u is set so), and the yaw inertia
    with added mass, 41.4 kg m^2 (3 figures). From rest under full thrust the plant's surge
    settles at 6 knots (1 knot = 1852/3600 m/s), with no sway or yaw."""
    named = NAMED_VEHICLES["otter"]
    assert isinstance(named.vehicle, MatrixVehicle)
    assert round(named.vehicle.M[2][2], 1) == 41.4
    sc = NAMED_SCENARIOS["vehicle-otter"]()
    full = [*sc.bounds.upper[:2], 0.0]
    step = rk4_step(sc.experiment, duration=10.0, substeps=100)
    xi = np.zeros(7)
    for k in range(12):
        xi = np.asarray(step(xi, full, 10.0 * k)).ravel()
    assert xi[3] == pytest.approx(6.0 * 1852.0 / 3600.0, rel=1e-9)
    assert xi[4] == 0.0 and xi[5] == 0.0


def test_pmp_sqp_and_ipopt_agree_in_closed_loop_on_the_otter() -> None:
    """The converged solvers' closed loops on vehicle-otter over 80 steps (20 s; pmp parts
    from ipopt later, at step 153's two local minima, docs/problem.md): every solve a
    success; sqp and pmp within 1e-6 relative of ipopt's path RMS (the paper scenarios'
    tolerance)."""
    cases = {
        s: run_case(CaseConfig(solver=s, policy=logistic(1.0), scenario="vehicle-otter", steps=80))
        for s in ("ipopt", "sqp", "pmp")
    }
    runs = {s: case[0] for s, case in cases.items()}
    for summary in runs.values():
        assert summary["failures"] == 0 and summary["success"], summary["message"]
    # the trace's input slots: the two thrusts, no third input, v_s last
    steps = cases["pmp"][1]
    assert steps.Fu.iloc[:-1].notna().all() and steps.Fr.isna().all() and steps.vs.iloc[0] > 0
    assert set(runs["pmp"]["margin_per_input"]) == {"Fu", "Fv", "vs"}
    ref = runs["ipopt"]["path_rms_m"]
    assert abs(runs["sqp"]["path_rms_m"] - ref) <= 1e-6 * ref, (runs["sqp"]["path_rms_m"], ref)
    assert abs(runs["pmp"]["path_rms_m"] - ref) <= 1e-6 * ref, (runs["pmp"]["path_rms_m"], ref)
