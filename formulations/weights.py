"""Weight policies: how alpha of ``alpha J1 + (1 - alpha) J2`` is chosen per sampling instant."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from formulations.errors import ConfigError
from formulations.problem import Problem


class WeightPolicy(Protocol):
    """Chooses alpha once per sampling instant from the measured, heading-wrapped state."""

    @property
    def kind(self) -> str:
        """Stable policy name, e.g. ``fixed`` or ``logistic``."""
        ...

    def alpha(self, problem: Problem, xi: NDArray[np.float64]) -> float:
        """The weight on J1 (path convergence), in (0, 1)."""
        ...


@dataclass(frozen=True)
class FixedWeight:
    """A constant alpha in (0, 1)."""

    value: float
    kind: str = "fixed"

    def __post_init__(self) -> None:
        if not (isinstance(self.value, (int, float)) and 0.0 < self.value < 1.0):
            raise ConfigError(f"alpha: must be in (0, 1), got {self.value!r}")

    def alpha(self, problem: Problem, xi: NDArray[np.float64]) -> float:
        return float(self.value)


@dataclass(frozen=True)
class LogisticWeight:
    """Paper eq. (18): ``alpha = 1 / (1 + exp(-beta Er))``, ``Er = |eta - eta_p(s)|_A``.

    ``eta = [x, y, psi]`` with the heading difference wrapped to (-pi, pi], evaluated at the
    controller's own path parameter s. ``A`` holds the diagonal of the weighting matrix.
    """

    beta: float
    A: tuple[float, float, float] = (1.0, 1.0, 1.0)
    kind: str = "logistic"

    def __post_init__(self) -> None:
        if not (isinstance(self.beta, (int, float)) and math.isfinite(self.beta) and self.beta > 0):
            raise ConfigError(f"beta: must be a positive finite number, got {self.beta!r}")
        if len(self.A) != 3 or any(not (math.isfinite(a) and a > 0) for a in self.A):
            raise ConfigError(f"A: expected 3 positive finite numbers, got {self.A!r}")

    def error(self, problem: Problem, xi: NDArray[np.float64]) -> float:
        """The path-convergence indicator Er (dimensionless mix of m and rad)."""
        e = problem.pose_error(xi)
        e[2] = math.remainder(e[2], 2.0 * math.pi)
        return float(np.sqrt(np.sum(np.asarray(self.A) * e**2)))

    def alpha(self, problem: Problem, xi: NDArray[np.float64]) -> float:
        return 1.0 / (1.0 + math.exp(-self.beta * self.error(problem, xi)))
