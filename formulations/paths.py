"""Geometric paths p(s) in the horizontal plane and their derivatives by AD.

A path is anything with a CasADi expression for its position ``p(s) = [p_x, p_y]`` (m) and a
per-point search interval for the nearest-point scorer. Derivatives ``p'`` and ``p''`` are
taken by CasADi AD from that one expression, so a new path is one method long.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from formulations.errors import ConfigError, field_name

FloatArray = NDArray[np.float64]


class Path(ABC):
    """A planar path parametrised by s in [s_min, inf)."""

    kind: ClassVar[str]
    s_min: float = 0.0

    @abstractmethod
    def position(self, s: ca.SX) -> ca.SX:
        """Position ``[p_x(s), p_y(s)]`` (2,), m, as a CasADi expression of scalar ``s``."""

    @abstractmethod
    def search_interval(self, xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Per point of ``xy`` (M, 2), an interval of s (lo, hi) that holds its nearest point."""

    def heading(self, dp: ca.SX) -> ca.SX:
        """Path heading ``p_psi = atan2(p_y', p_x')`` (rad) from the tangent ``dp``."""
        return ca.atan2(dp[1], dp[0])

    def describe(self) -> str:
        """One line for reports."""
        return self.kind

    @cached_property
    def geometry(self) -> ca.Function:
        """Compiled ``s -> (p, p', p'')``, each (2,); call with a (1, M) row to map."""
        s = ca.SX.sym("s")
        p = self.position(s)
        dp = ca.jacobian(p, s)
        ddp = ca.jacobian(dp, s)
        return ca.Function("path_geometry", [s], [p, dp, ddp], ["s"], ["p", "dp", "ddp"])


@dataclass(frozen=True)
class Sinusoid(Path):
    """The paper's path ``p(s) = (s, A sin(k s))``, s >= 0 (A in m, k in rad/m)."""

    kind: ClassVar[str] = "sinusoid"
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

    def describe(self) -> str:
        return f"sinusoid p(s) = (s, {self.amplitude:g} sin({self.wavenumber:g} s))"


@dataclass(frozen=True)
class StraightLine(Path):
    """``p(s) = (x0 + s cos(theta), y0 + s sin(theta))``, s >= 0 (m, m, rad)."""

    kind: ClassVar[str] = "line"
    x0: float = 0.0
    y0: float = 0.0
    theta: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x0", "y0", "theta"):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise ConfigError(f"path.{name}: must be finite, got {value!r}")

    def position(self, s: ca.SX) -> ca.SX:
        return ca.vertcat(self.x0 + s * math.cos(self.theta), self.y0 + s * math.sin(self.theta))

    def search_interval(self, xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        # the nearest point is the projection onto the line, clamped to s >= s_min
        proj = (xy[:, 0] - self.x0) * math.cos(self.theta) + (xy[:, 1] - self.y0) * math.sin(
            self.theta
        )
        s = np.maximum(proj, self.s_min)
        return s, s

    def describe(self) -> str:
        return f"straight line from ({self.x0:g}, {self.y0:g}) at {self.theta:g} rad"


PATH_KINDS: dict[str, type[Path]] = {Sinusoid.kind: Sinusoid, StraightLine.kind: StraightLine}


def make_path(spec: dict[str, Any]) -> Path:
    """Build a path from a scenario's ``[path]`` table (``kind`` plus that kind's fields)."""
    spec = dict(spec)
    kind = spec.pop("kind", "sinusoid")
    if kind not in PATH_KINDS:
        known = ", ".join(sorted(PATH_KINDS))
        raise ConfigError(f"path.kind: unknown path {kind!r} (known: {known})")
    cls = PATH_KINDS[kind]
    allowed = set(getattr(cls, "__dataclass_fields__", {}))
    for key, value in spec.items():
        if key not in allowed:
            raise ConfigError(f"path.{field_name(key)}: unknown key for path kind {kind!r}")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ConfigError(f"path.{key}: expected a number, got {value!r}")
    return cls(**{k: float(v) for k, v in spec.items()})
