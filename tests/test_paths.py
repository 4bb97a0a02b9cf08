"""The paths beyond the paper: AD derivatives, their nearest-point scorers, the spline's
construction and the singular start at a circle's centre."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from benchmarks.harness.scores import path_distance
from formulations.errors import ConfigError
from formulations.manifold import manifold_state
from formulations.paths import Circle, Lemniscate, Path, Sinusoid, Spline, StraightLine, make_path
from tests.tolerances import FD_REL

PATHS = [Sinusoid(), StraightLine(theta=0.5), Circle(), Lemniscate(), Spline()]
IDS = [p.kind for p in PATHS]


def _points(path: Path, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = (-4.0, 6.0) if path.kind in ("circle", "lemniscate") else (-2.0, 24.0)
    return rng.uniform(lo, hi, size=(n, 2))


@pytest.mark.parametrize("path", PATHS, ids=IDS)
def test_ad_derivatives_match_finite_differences(path: Path) -> None:
    h = 1e-5
    for s in np.linspace(0.3, 25.0, 17):
        if path.kind == "spline" and any(abs(s - k) < 1e-3 for k in path._pieces[0]):  # type: ignore[attr-defined]
            continue  # the third derivative jumps at a knot; p' and p'' do not
        _, dp, ddp = (np.asarray(a).ravel() for a in path.geometry(s))
        pp, pm = (np.asarray(path.geometry(s + d)[0]).ravel() for d in (h, -h))
        dpp, dpm = (np.asarray(path.geometry(s + d)[1]).ravel() for d in (h, -h))
        scale = max(1.0, float(np.max(np.abs(dp))))
        assert np.max(np.abs((pp - pm) / (2 * h) - dp)) <= FD_REL * scale * 10
        assert np.max(np.abs((dpp - dpm) / (2 * h) - ddp)) <= 1e-4 * max(1.0, np.max(np.abs(ddp)))


@pytest.mark.parametrize("path", PATHS, ids=IDS)
def test_scorer_matches_a_dense_search(path: Path) -> None:
    xy = _points(path, 60, seed=5)
    dist, s = path_distance(path, xy)
    lo, hi = path.search_interval(xy)
    dense = np.linspace(float(lo.min()), float(hi.max()), 400_001)
    curve = np.asarray(path.geometry(dense.reshape(1, -1))[0])
    brute = np.array([np.min(np.hypot(curve[0] - q[0], curve[1] - q[1])) for q in xy])
    assert np.max(np.abs(dist - brute)) <= 1e-6
    # the returned s is where that distance is attained
    at = np.asarray(path.geometry(s.reshape(1, -1))[0])
    assert np.allclose(np.hypot(at[0] - xy[:, 0], at[1] - xy[:, 1]), dist, atol=1e-9)


def test_circle_closed_form_against_the_numerical_scorer() -> None:
    circle = Circle(radius=2.0, cx=1.0, cy=-1.0)
    xy = _points(circle, 50, seed=9)
    exact, _ = path_distance(circle, xy)
    numeric, _ = path_distance(circle, xy, grid=512)
    assert np.max(np.abs(exact - numeric)) <= 1e-6
    # the centre is equidistant from every path point: the singular closest-point case
    centre, _ = path_distance(circle, np.array([[1.0, -1.0]]))
    assert centre[0] == pytest.approx(2.0, abs=1e-12)


def test_circle_is_arc_length_and_lemniscate_crosses_itself() -> None:
    circle = Circle(radius=3.0)
    speeds = np.hypot(*np.asarray(circle.geometry(np.linspace(0, 20, 50).reshape(1, -1))[1]))
    assert np.allclose(speeds, 1.0)
    eight = Lemniscate(a=4.0, k=0.25)
    p0 = np.asarray(eight.geometry(0.0)[0]).ravel()
    p_half = np.asarray(eight.geometry(math.pi / 0.25)[0]).ravel()
    assert np.allclose(p0, 0.0, atol=1e-12) and np.allclose(p_half, 0.0, atol=1e-12)


def test_spline_interpolates_its_waypoints_and_continues_straight() -> None:
    spline = Spline()
    knots, _ = spline._pieces
    at = np.asarray(spline.geometry(knots.reshape(1, -1))[0]).T
    assert np.allclose(at, np.asarray(spline.waypoints), atol=1e-9)
    # C2 at the interior knots
    for k in knots[1:-1]:
        left = np.asarray(spline.geometry(k - 1e-9)[2]).ravel()
        right = np.asarray(spline.geometry(k + 1e-9)[2]).ravel()
        assert np.allclose(left, right, atol=1e-6)
    # past the end: a straight line along the end tangent
    beyond = np.asarray(spline.geometry(np.array([[knots[-1] + 1.0, knots[-1] + 5.0]]))[2])
    assert np.allclose(beyond, 0.0)


@pytest.mark.parametrize(("spec", "message"), [
    ({"kind": "ellipse"}, "path.kind: unknown path 'ellipse'"),
    ({"kind": "circle", "radius": -1.0}, "path.radius: must be positive"),
    ({"kind": "spline", "waypoints": [[0, 0], [1, 1]]}, "path.waypoints: need at least 3"),
    ({"kind": "spline", "waypoints": [[0, 0], [1], [2, 2]]}, "path.waypoints: expected a list"),
    ({"kind": "spline", "waypoints": [[0, 0], [0, 0], [2, 2]]}, "consecutive waypoints"),
    ({"kind": "lemniscate", "colour": 1}, "path.colour: unknown key"),
])  # fmt: skip
def test_bad_path_specs(spec: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        make_path(spec)


def test_spline_from_a_table() -> None:
    path = make_path({"kind": "spline", "waypoints": [[0, 0], [3, 1], [6, 0], [9, -1]]})
    assert isinstance(path, Spline) and path.length == pytest.approx(
        2 * math.hypot(3, 1) + math.hypot(3, 1)
    )


@pytest.mark.parametrize(
    "path",
    [*PATHS, Spline(waypoints=((0, 0), (4, 2), (0, 4), (-4, 2), (0, 0), (4, -2)))],
    ids=[*IDS, "spline-loop"],
)
def test_reference_heading_is_continuous_and_the_tangent_angle(path: Path) -> None:
    """p_psi(s) never jumps (the circle and the figure-eight pass +-pi, the looping spline
    turns through 2 pi) and equals atan2(p_y', p_x') modulo 2 pi."""
    s = ca.SX.sym("s")
    heading = ca.Function("h", [s], [manifold_state(path, s, ca.SX(1.0))[2]])
    grid = np.linspace(0.0, 60.0, 20_001)
    h = np.asarray(heading(grid.reshape(1, -1))).ravel()
    dp = np.asarray(path.geometry(grid.reshape(1, -1))[1]).reshape(2, -1)
    assert np.max(np.abs(np.diff(h))) < 0.01  # at most |p_psi'| ds, no 2 pi step
    gap = np.remainder(h - np.arctan2(dp[1], dp[0]) + math.pi, 2 * math.pi) - math.pi
    assert np.max(np.abs(gap)) <= 1e-12


def test_sinusoid_heading_is_the_plain_atan2() -> None:
    """The paper's path keeps its numbers: its heading is atan2 itself."""
    s = ca.SX.sym("s")
    path = Sinusoid()
    dp = path.geometry(s)[1]
    f = ca.Function("d", [s], [path.heading(s, dp) - ca.atan2(dp[1], dp[0])])
    assert float(np.max(np.abs(np.asarray(f(np.linspace(0, 30, 301).reshape(1, -1)))))) == 0.0
