"""Geometric paths p(s) in the horizontal plane and their derivatives by AD.

A path is anything with a CasADi expression for its position ``p(s) = [p_x, p_y]`` (m) and a
per-point search interval for the nearest-point scorer. Derivatives ``p'`` and ``p''`` are
taken by CasADi AD from that one expression, so a new path is one method long.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar, cast

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from formulations.errors import ConfigError, did_you_mean, field_name

FloatArray = NDArray[np.float64]


class Path(ABC):
    """A planar path parametrised by s in [s_min, inf)."""

    kind: ClassVar[str]
    s_min: float = 0.0
    search_grid: ClassVar[int] = 64
    """Grid points of the nearest-point bracket over each search interval."""
    parameters: ClassVar[tuple[str, ...]] = ()
    """The fields (floats) that are runtime parameters of the problem's functions
    (:mod:`formulations.parameters`); the others shape the graphs."""

    @abstractmethod
    def position(self, s: ca.SX) -> ca.SX:
        """Position ``[p_x(s), p_y(s)]`` (2,), m, as a CasADi expression of scalar ``s``."""

    @abstractmethod
    def search_interval(self, xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Per point of ``xy`` (M, 2), an interval of s (lo, hi) that holds its nearest point."""

    def nearest_exact(self, xy: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """Closed-form (distance (m), nearest s) per point of ``xy`` (M, 2), where the
        geometry has one; None makes the scorer bracket and refine numerically."""
        return None

    def search_interval_expr(self, x: ca.SX, y: ca.SX) -> tuple[ca.SX, ca.SX] | None:
        """:meth:`search_interval` of the one point ``(x, y)`` (m) as CasADi expressions,
        where it depends on that point alone (the exported C driver computes the path error
        from it); None where it depends on the whole batch."""
        return None

    def nearest_exact_expr(self, x: ca.SX, y: ca.SX) -> ca.SX | None:
        """The distance (m) of :meth:`nearest_exact` from the one point ``(x, y)`` as a
        CasADi expression, where the path has a closed form; None otherwise."""
        return None

    def heading(self, s: ca.SX, dp: ca.SX) -> ca.SX:
        """Path heading ``p_psi(s)`` (rad) from the tangent ``dp`` at ``s``, continuous in s.

        ``atan2(p_y', p_x')`` here: right for any path whose heading stays inside
        (-pi, pi) (the sinusoid, a line). A path whose heading passes +-pi overrides this
        with a branch that follows it (:func:`heading_about`): inside the horizon the
        heading error ``psi_k - p_psi(s_k)`` must not jump by 2 pi.
        """
        return ca.atan2(dp[1], dp[0])

    def describe(self) -> str:
        """One line for reports."""
        return self.kind

    def with_symbols(self, q: ca.SX) -> Path:
        """A copy whose :attr:`parameters` are the entries of ``q``, for building the
        problem's parametric graphs only (not validated, no numeric method works on it)."""
        twin = copy.copy(self)
        for i, name in enumerate(self.parameters):
            object.__setattr__(twin, name, q[i])
        object.__setattr__(twin, "_symbolic", True)
        twin.__dict__.pop("geometry", None)
        return twin

    def structure(self) -> Path:
        """This path with its :attr:`parameters` set to 0: equal for two paths whose
        parametric graphs are the same (a key, not a path to use)."""
        twin = copy.copy(self)
        for name in self.parameters:
            object.__setattr__(twin, name, 0.0)
        twin.__dict__.pop("geometry", None)
        return twin

    def frame(self, s: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """``(p, p', p'')`` (each (2,)) at the expression ``s``; on a :meth:`with_symbols`
        copy, expressions of its parameters' symbols too."""
        if not self.__dict__.get("_symbolic", False):
            p, dp, ddp = self.geometry(s)
            return p, dp, ddp
        t = ca.SX.sym("s")
        p = self.position(t)
        dp = ca.jacobian(p, t)
        ddp = ca.jacobian(dp, t)
        p, dp, ddp = ca.substitute([p, dp, ddp], [t], [s])
        return p, dp, ddp

    @cached_property
    def geometry(self) -> ca.Function:
        """Compiled ``s -> (p, p', p'')``, each (2,); call with a (1, M) row to map."""
        s = ca.SX.sym("s")
        p = self.position(s)
        dp = ca.jacobian(p, s)
        ddp = ca.jacobian(dp, s)
        return ca.Function("path_geometry", [s], [p, dp, ddp], ["s"], ["p", "dp", "ddp"])


def heading_about(centre: ca.SX | float, dp: ca.SX) -> ca.SX:
    """The tangent's angle (rad) on the branch ``(centre - pi, centre + pi)``:
    ``centre + atan2`` of ``dp`` rotated by ``-centre``. Continuous in s wherever the path
    heading stays within pi of ``centre``."""
    c, sn = ca.cos(centre), ca.sin(centre)
    return centre + ca.atan2(c * dp[1] - sn * dp[0], c * dp[0] + sn * dp[1])


@dataclass(frozen=True)
class Sinusoid(Path):
    """The paper's path ``p(s) = (s, A sin(k s))``, s >= 0 (A in m, k in rad/m)."""

    kind: ClassVar[str] = "sinusoid"
    parameters: ClassVar[tuple[str, ...]] = ("amplitude", "wavenumber")
    amplitude: float = 1.0
    wavenumber: float = 1.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "wavenumber"):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise ConfigError(f"path.{name}: must be finite, got {value!r}")
        if self.wavenumber <= 0.0:
            raise ConfigError(f"path.wavenumber: must be positive, got {self.wavenumber!r}")

    def position(self, s: ca.SX) -> ca.SX:
        return ca.vertcat(s, self.amplitude * ca.sin(self.wavenumber * s))

    def search_interval(self, xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        # Any s with |s - x| > d is farther than the point (x, p_y(x)) at vertical distance d.
        x, y = xy[:, 0], xy[:, 1]
        d = np.abs(y - self.amplitude * np.sin(self.wavenumber * x))
        lo = np.maximum(x - d, self.s_min)
        hi = np.maximum(x + d, self.s_min)
        return lo, hi

    def search_interval_expr(self, x: ca.SX, y: ca.SX) -> tuple[ca.SX, ca.SX]:
        d = ca.fabs(y - self.amplitude * ca.sin(self.wavenumber * x))
        return ca.fmax(x - d, self.s_min), ca.fmax(x + d, self.s_min)

    def describe(self) -> str:
        return f"sinusoid p(s) = (s, {self.amplitude:g} sin({self.wavenumber:g} s))"


@dataclass(frozen=True)
class StraightLine(Path):
    """``p(s) = (x0 + s cos(theta), y0 + s sin(theta))``, s >= 0 (m, m, rad)."""

    kind: ClassVar[str] = "line"
    parameters: ClassVar[tuple[str, ...]] = ("x0", "y0", "theta")
    x0: float = 0.0
    y0: float = 0.0
    theta: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x0", "y0", "theta"):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise ConfigError(f"path.{name}: must be finite, got {value!r}")

    def position(self, s: ca.SX) -> ca.SX:
        return ca.vertcat(self.x0 + s * ca.cos(self.theta), self.y0 + s * ca.sin(self.theta))

    def search_interval(self, xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        # the nearest point is the projection onto the line, clamped to s >= s_min
        proj = (xy[:, 0] - self.x0) * math.cos(self.theta) + (xy[:, 1] - self.y0) * math.sin(
            self.theta
        )
        s = np.maximum(proj, self.s_min)
        return s, s

    def search_interval_expr(self, x: ca.SX, y: ca.SX) -> tuple[ca.SX, ca.SX]:
        proj = (x - self.x0) * math.cos(self.theta) + (y - self.y0) * math.sin(self.theta)
        s = ca.fmax(proj, self.s_min)
        return s, s

    def describe(self) -> str:
        return f"straight line from ({self.x0:g}, {self.y0:g}) at {self.theta:g} rad"


@dataclass(frozen=True)
class Circle(Path):
    """Arc-length circle of radius R (m) about (cx, cy), counter-clockwise from its lowest
    point: ``p(s) = (cx + R sin(s / R), cy - R cos(s / R))``. At the centre every point of
    the path is nearest: the singular case of closest-point guidance."""

    kind: ClassVar[str] = "circle"
    parameters: ClassVar[tuple[str, ...]] = ("radius", "cx", "cy")
    radius: float = 3.0
    cx: float = 0.0
    cy: float = 3.0

    def __post_init__(self) -> None:
        _finite(self, ("radius", "cx", "cy"))
        if self.radius <= 0.0:
            raise ConfigError(f"path.radius: must be positive, got {self.radius!r}")

    def position(self, s: ca.SX) -> ca.SX:
        R = self.radius
        return ca.vertcat(self.cx + R * ca.sin(s / R), self.cy - R * ca.cos(s / R))

    def heading(self, s: ca.SX, dp: ca.SX) -> ca.SX:
        """``s / R``: the tangent ``(cos(s / R), sin(s / R))``'s angle, accumulated over
        the laps (atan2 would jump by 2 pi at ``s = pi R`` and every lap after)."""
        return s / self.radius

    def search_interval(self, xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        lap = 2.0 * math.pi * self.radius
        return np.full(len(xy), self.s_min), np.full(len(xy), self.s_min + lap)

    def nearest_exact(self, xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        dx, dy = xy[:, 0] - self.cx, xy[:, 1] - self.cy
        angle = np.mod(np.arctan2(dx, -dy), 2.0 * math.pi)  # 0 at the lowest point
        return np.abs(np.hypot(dx, dy) - self.radius), self.radius * angle

    def nearest_exact_expr(self, x: ca.SX, y: ca.SX) -> ca.SX:
        return ca.fabs(ca.hypot(x - self.cx, y - self.cy) - self.radius)

    def describe(self) -> str:
        return f"circle of radius {self.radius:g} m about ({self.cx:g}, {self.cy:g})"


@dataclass(frozen=True)
class Lemniscate(Path):
    """Figure-eight (lemniscate of Gerono) of half-width a (m):
    ``p(s) = (a sin(k s), a sin(k s) cos(k s))``, k in rad/m; it crosses itself at the
    origin, where the nearest point jumps between branches."""

    kind: ClassVar[str] = "lemniscate"
    parameters: ClassVar[tuple[str, ...]] = ("a", "k")
    a: float = 4.0
    k: float = 0.25
    search_grid: ClassVar[int] = 256

    def __post_init__(self) -> None:
        _finite(self, ("a", "k"))
        if self.a <= 0.0 or self.k <= 0.0:
            raise ConfigError(f"path: a and k must be positive, got {self.a!r}, {self.k!r}")

    def position(self, s: ca.SX) -> ca.SX:
        t = self.k * s
        return ca.vertcat(self.a * ca.sin(t), self.a * ca.sin(t) * ca.cos(t))

    def heading(self, s: ca.SX, dp: ca.SX) -> ca.SX:
        """On the branch about ``-pi / 2``: over a lap the tangent
        ``k a (cos ks, cos 2ks)`` turns through ``[-5 pi / 4, pi / 4]`` and back (the two
        lobes turn opposite ways), so this branch never cuts it, where atan2 jumps by 2 pi
        twice a lap (at ``ks = 3 pi / 4`` and ``5 pi / 4``)."""
        return heading_about(-math.pi / 2, dp)

    def search_interval(self, xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        lap = 2.0 * math.pi / self.k
        return np.full(len(xy), self.s_min), np.full(len(xy), self.s_min + lap)

    def search_interval_expr(self, x: ca.SX, y: ca.SX) -> tuple[ca.SX, ca.SX]:
        lap = 2.0 * math.pi / self.k
        return ca.SX(self.s_min), ca.SX(self.s_min + lap)

    def describe(self) -> str:
        return f"figure-eight (Gerono) of half-width {self.a:g} m"


DEFAULT_WAYPOINTS = ((0.0, 0.0), (4.0, 2.0), (8.0, 0.0), (11.0, -3.0), (15.0, -1.0),
                     (18.0, 2.0), (22.0, 1.0), (26.0, -1.0))  # fmt: skip


@dataclass(frozen=True)
class Spline(Path):
    """Natural cubic spline through waypoints (m), parametrised by cumulative chord length,
    extended past the last waypoint along its end tangent. Built as one piecewise CasADi
    expression, so AD differentiates it like any other path."""

    kind: ClassVar[str] = "spline"
    waypoints: tuple[tuple[float, float], ...] = DEFAULT_WAYPOINTS
    search_grid: ClassVar[int] = 512

    def __post_init__(self) -> None:
        pts = np.asarray(self.waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
            raise ConfigError(
                f"path.waypoints: need at least 3 [x, y] pairs, got {self.waypoints!r}"
            )
        if not np.all(np.isfinite(pts)):
            raise ConfigError("path.waypoints: must be finite")
        if np.any(np.hypot(*np.diff(pts, axis=0).T) <= 1e-9):
            raise ConfigError("path.waypoints: consecutive waypoints must differ")
        object.__setattr__(self, "waypoints", tuple(map(tuple, pts.tolist())))

    @cached_property
    def _pieces(self) -> tuple[FloatArray, FloatArray]:
        """(knots (n,), coefficients (n - 1, 4, 2)) of ``sum_j c_j (s - knot)^(3 - j)``."""
        from scipy.interpolate import CubicSpline

        pts = np.asarray(self.waypoints)
        knots = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        spline = CubicSpline(knots, pts, bc_type="natural")
        return knots, np.asarray(spline.c).transpose(1, 0, 2)

    @property
    def length(self) -> float:
        """Chord-length parameter of the last waypoint, m."""
        return float(self._pieces[0][-1])

    def position(self, s: ca.SX) -> ca.SX:
        """The piece that ``s`` lies in, evaluated: its knot and coefficients are selected
        first (piecewise constants), then one cubic is evaluated, so the graph (and its
        derivatives) holds one polynomial instead of one per piece. Beyond the last
        waypoint the piece is the end tangent line (a cubic with zero leading terms)."""
        knots, coef = self._pieces
        end = knots[-1]
        last = coef[-1]
        h = end - knots[-2]
        p_end = sum(last[j] * h ** (3 - j) for j in range(4))
        dp_end = sum((3 - j) * last[j] * h ** (2 - j) for j in range(3))
        tangent = np.array([[0.0, 0.0], [0.0, 0.0], dp_end, p_end])  # (4, 2), about `end`
        rows = [np.r_[knots[i], coef[i].ravel()] for i in range(len(knots) - 1)]
        chosen = _piecewise(s, knots[1:], [*rows, np.r_[end, tangent.ravel()]])
        d = s - chosen[0]
        c = ca.reshape(chosen[1:], 2, 4).T  # (4, 2): row j multiplies d^(3 - j)
        out = ca.vertcat(*(sum(c[j, k] * d ** (3 - j) for j in range(4)) for k in range(2)))
        result: ca.SX = out
        return result

    @cached_property
    def _piece_headings(self) -> FloatArray:
        """The heading (rad) at each piece's middle and on the end tangent, unwrapped
        along the path (one branch centre per piece for :meth:`heading`)."""
        knots, _ = self._pieces
        mids = np.r_[0.5 * (knots[:-1] + knots[1:]), knots[-1] + 1.0]
        dp = np.asarray(self.geometry(mids.reshape(1, -1))[1]).reshape(2, -1)
        headings: FloatArray = np.unwrap(np.arctan2(dp[1], dp[0]))
        return headings

    def heading(self, s: ca.SX, dp: ca.SX) -> ca.SX:
        """Per piece, the tangent's angle on the branch about that piece's unwrapped middle
        heading: continuous where the path heading passes +-pi (a piece turning less than
        pi either side of its middle, as a cubic between nearby waypoints does)."""
        knots, _ = self._pieces
        centres = self._piece_headings
        # the piece's centre, cosine and sine selected first, then one angle evaluated
        chosen = _piecewise(s, knots[1:], [np.r_[c, math.cos(c), math.sin(c)] for c in centres])
        centre, cos_c, sin_c = chosen[0], chosen[1], chosen[2]
        out = centre + ca.atan2(cos_c * dp[1] - sin_c * dp[0], cos_c * dp[0] + sin_c * dp[1])
        result: ca.SX = out
        return result

    def search_interval(self, xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        pts = np.asarray(self.waypoints)
        reach = float(np.max(np.hypot(xy[:, 0:1] - pts[-1, 0], xy[:, 1:2] - pts[-1, 1])))
        return np.full(len(xy), self.s_min), np.full(len(xy), self.length + reach)

    def describe(self) -> str:
        return f"natural cubic spline through {len(self.waypoints)} waypoints"


def _piecewise(s: ca.SX, breaks: FloatArray, values: list[FloatArray]) -> ca.SX:
    """``values[i]`` (constant vectors) for ``breaks[i-1] <= s < breaks[i]``, ``values[0]``
    below ``breaks[0]`` and ``values[-1]`` from ``breaks[-1]`` on (``len(values) ==
    len(breaks) + 1``), as nested ``if_else`` over constants: its derivative in s is 0."""
    out = ca.SX(ca.DM(values[-1]))
    for i in range(len(breaks) - 1, -1, -1):
        out = ca.if_else(s < breaks[i], ca.DM(values[i]), out)
    return out


def _finite(obj: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and np.isfinite(value)):
            raise ConfigError(f"path.{name}: must be finite, got {value!r}")


PATH_KINDS: dict[str, type[Path]] = {
    cls.kind: cls for cls in (Sinusoid, StraightLine, Circle, Lemniscate, Spline)
}


def make_path(spec: dict[str, Any]) -> Path:
    """Build a path from a scenario's ``[path]`` table (``kind`` plus that kind's fields)."""
    spec = dict(spec)
    kind = spec.pop("kind", "sinusoid")
    if kind not in PATH_KINDS:
        known = ", ".join(sorted(PATH_KINDS))
        raise ConfigError(
            f"path.kind: unknown path {kind!r} (known: {known}){did_you_mean(kind, PATH_KINDS)}"
        )
    cls = PATH_KINDS[kind]
    allowed = sorted({"kind", *(f.name for f in dataclasses.fields(cast(Any, cls)))})
    values: dict[str, Any] = {}
    for key, value in spec.items():
        if key not in allowed:
            raise ConfigError(
                f"path.{field_name(key)}: unknown key for path kind {kind!r} "
                f"(known: {', '.join(allowed)}){did_you_mean(key, allowed)}"
            )
        if key == "waypoints":
            if not isinstance(value, list) or not all(
                isinstance(p, list) and len(p) == 2 and all(
                    isinstance(c, (int, float)) and not isinstance(c, bool) for c in p)
                for p in value):  # fmt: skip
                raise ConfigError(f"path.waypoints: expected a list of [x, y] pairs, got {value!r}")
            values[key] = tuple((float(p[0]), float(p[1])) for p in value)
            continue
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ConfigError(f"path.{key}: expected a number, got {value!r}")
        values[key] = float(value)
    return cls(**values)


def path_to_mapping(path: Path) -> dict[str, Any]:
    """The ``[path]`` table that :func:`make_path` turns back into ``path``: its kind and
    every field (m, rad, rad/m as the kind defines them)."""
    table: dict[str, Any] = {"kind": path.kind}
    if dataclasses.is_dataclass(path):
        for f in dataclasses.fields(path):
            value = getattr(path, f.name)
            table[f.name] = [list(p) for p in value] if f.name == "waypoints" else value
    return table
