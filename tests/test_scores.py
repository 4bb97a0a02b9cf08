"""The scorer: nearest-point distance, convergence instant, input margins, progress."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.harness.closed_loop import RunLog
from benchmarks.harness.scores import (
    convergence_index,
    input_margins,
    path_distance,
    path_progress,
    score_run,
)
from benchmarks.policies.policy_spec import fixed, logistic
from formulations.paths import Circle, Sinusoid
from formulations.problem import build_problem
from formulations.scenario import load_scenario


@pytest.mark.parametrize("offset", [-0.5, -0.1, 0.0, 0.02, 0.3, 0.5])
def test_distance_of_points_offset_along_the_normal(offset: float) -> None:
    path = Sinusoid()
    s = np.linspace(0.5, 12.0, 40)
    p, dp, _ = (np.asarray(a) for a in path.geometry(s.reshape(1, -1)))
    normal = np.vstack([-dp[1], dp[0]]) / np.linalg.norm(dp, axis=0)
    q = (p + offset * normal).T
    dist, s_near = path_distance(path, q)
    # the radius of curvature of sin is >= 1 m, so |offset| <= 0.5 m keeps s the nearest point
    assert np.allclose(dist, abs(offset), atol=1e-9)
    if offset != 0.0:
        assert np.allclose(s_near, s, atol=1e-7)


def test_distance_never_exceeds_any_sampled_point() -> None:
    path = Sinusoid()
    rng = np.random.default_rng(1)
    q = np.column_stack([rng.uniform(-1, 15, 200), rng.uniform(-3, 3, 200)])
    dist, _ = path_distance(path, q)
    s = np.linspace(0.0, 20.0, 20001)
    pts = np.asarray(path.geometry(ca.DM(s).T)[0])
    brute = np.min(np.hypot(pts[0][None, :] - q[:, :1], pts[1][None, :] - q[:, 1:2]), axis=1)
    assert np.all(dist <= brute + 1e-12)
    # a 1 mm grid is off by up to (0.5 mm)^2 / (2 d), about 1e-5 m at d = 1 cm
    assert np.allclose(dist, brute, atol=1e-4)


def test_convergence_index() -> None:
    e = np.array([0.4, 0.2, 0.04, 0.06, 0.03, 0.01, 0.0])
    assert convergence_index(e) == 4
    assert convergence_index(np.array([0.01, 0.02])) == 0
    assert convergence_index(np.array([0.01, 0.07])) is None


def test_margins_at_and_beyond_bounds() -> None:
    lb, ub = np.array([-2.0, 0.0]), np.array([2.0, 2.0])
    w = np.array([[0.0, 1.0], [2.0, 0.0], [-2.5, 2.2]])
    m = input_margins(w, lb, ub)
    assert m[0].tolist() == [0.5, 0.5]
    assert m[1].tolist() == [0.0, 0.0]
    assert m[2] == pytest.approx([-0.125, -0.1])


def test_score_run_on_a_known_trajectory() -> None:
    """A trajectory on the path from t = 0.3 s, surge 1 m/s: scores known in closed form."""
    path = Sinusoid()
    t = np.round(np.arange(11) * 0.1, 10)
    s = np.linspace(1.0, 2.0, 11)
    p = np.asarray(path.geometry(s.reshape(1, -1))[0]).T
    off = np.array([0.3, 0.2, 0.1] + [0.0] * 8)
    states = np.zeros((11, 7))
    states[:, 0], states[:, 1] = p[:, 0], p[:, 1] + off
    states[:, 3] = 1.0
    inputs = np.tile([100.0, 0.0, 0.0, 1.0], (10, 1))
    nan = np.full(10, np.nan)
    log = RunLog(t=t, states=states, inputs=inputs, alpha=nan, solve_time_s=np.full(10, 1e-3),
                 iterations=np.full(10, 3), status=["success"] * 10, predicted_J1=nan,
                 predicted_J2=nan, shifted_value=nan, fallback=np.zeros(10, bool))  # fmt: skip
    problem = build_problem(load_scenario("paper"))  # the sinusoid; bounds 2000, 2000, 900, 2
    assert isinstance(problem.spec.path, Sinusoid) and problem.spec.surge_ref == 1.0
    scores = score_run(log, problem)
    assert scores["convergence_time_s"] == pytest.approx(0.3)
    assert scores["path_rms_m"] == pytest.approx(0.0, abs=1e-9)
    assert scores["speed_rms"] == pytest.approx(0.0, abs=1e-12)
    assert scores["effort"] == pytest.approx(10 * 100.0**2 * 0.1)
    assert scores["constraint_margin"] == pytest.approx(1900.0 / 4000.0)
    assert scores["violations"] == 0
    assert scores["failures"] == 0
    assert scores["solve_p95_ms"] == scores["solve_p99_ms"] == scores["solve_max_ms"] == 1.0


@pytest.mark.parametrize("speed", [1.0, 0.5, 0.0, -0.8])
def test_path_progress_is_the_speed_along_the_path_over_the_desired(speed: float) -> None:
    """On a circle of radius 3 m, arc-length parametrised: positions sampled every 0.1 s at
    ``speed`` m/s along it (negative: backwards) give ``speed / u_r``; the first half of the
    run, here a leap onto the path, does not count."""
    path, u_r = Circle(radius=3.0, cy=3.0), 0.8
    t = np.round(np.arange(201) * 0.1, 10)
    s = 2.0 + speed * t
    s[:100] = 0.0  # standing elsewhere until mid-run
    states = np.zeros((201, 7))
    states[:, :2] = np.asarray(path.geometry(s.reshape(1, -1))[0]).T
    states[:100, :2] = [9.0, -4.0]
    expected = speed / u_r
    got = path_progress(path, t, states, u_r)
    assert got == pytest.approx(expected, abs=2e-3)


def test_a_run_that_reaches_its_path_and_stands_still_is_not_a_success() -> None:
    """The case that motivated the criterion: C/GMRES at alpha = 0.99 on paper reaches the
    path within a second and then stays put (its continuation step is cut to nothing by the
    fraction-to-boundary rule at every step); IPOPT on the same weighting moves on."""
    stalled, _, _ = run_case(CaseConfig("pmp-cgmres", policy=fixed(0.99)))
    assert stalled["convergence_time_s"] is not None and stalled["violations"] == 0
    assert abs(stalled["path_progress"]) < 0.05
    assert not stalled["success"]
    assert "of the desired speed" in stalled["message"]
    moving, _, _ = run_case(CaseConfig("ipopt", policy=fixed(0.99)))
    assert moving["path_progress"] > 0.2 and moving["success"]


def test_a_late_solve_is_a_timing_figure_not_a_failure() -> None:
    """A correct solver that sleeps 150 ms in one solve (dt = 100 ms): the run is a
    success with the same scores as the solver without the sleep; only its timing figures
    (the worst step, the late decision, ``realtime_ok``) show the late step."""
    slow_spec = "tests.plugins.slow_solvers:OneSlowSolve"
    slow, _, _ = run_case(CaseConfig(slow_spec, policy=logistic(1.0), steps=30))
    plain, _, _ = run_case(CaseConfig("pmp", policy=logistic(1.0), steps=30))
    assert slow["success"] and slow["status"] == "ok"
    assert slow["solve_max_ms"] >= 150.0
    assert slow["deadline_misses"] >= 1 and slow["realtime_ok"] is False
    assert "ms" not in slow["message"]
    for score in ("convergence_time_s", "path_rms_m", "speed_mean", "constraint_margin"):
        assert slow[score] == plain[score], score
