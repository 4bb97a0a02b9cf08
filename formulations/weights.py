"""Weight policies: how alpha of ``alpha J1 + (1 - alpha) J2`` is chosen per sampling instant."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from formulations.errors import ConfigError
from formulations.measured import logistic_weight_function
from formulations.numeric import BufferedFunction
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

    ``eta = [x, y, psi]`` with the heading difference wrapped to [-pi, pi], evaluated at the
    controller's own path parameter s. ``A`` holds the diagonal of the weighting matrix.
    Evaluated by :func:`formulations.measured.logistic_weight_function`.
    """

    beta: float
    A: tuple[float, float, float] = (1.0, 1.0, 1.0)
    kind: str = "logistic"

    def __post_init__(self) -> None:
        if not (isinstance(self.beta, (int, float)) and math.isfinite(self.beta) and self.beta > 0):
            raise ConfigError(f"beta: must be a positive finite number, got {self.beta!r}")
        if len(self.A) != 3 or any(not (math.isfinite(a) and a > 0) for a in self.A):
            raise ConfigError(f"A: expected 3 positive finite numbers, got {self.A!r}")

    def function(self, problem: Problem) -> BufferedFunction:
        """``(xi, beta) -> alpha`` of this policy's ``A`` on ``problem``
        (:func:`formulations.measured.logistic_weight_function`), on numpy buffers."""
        return problem.measured_function(f"logistic_weight{self.A!r}",
                                         partial(logistic_weight_function, A=self.A))  # fmt: skip

    def alpha(self, problem: Problem, xi: NDArray[np.float64]) -> float:
        return float(self.function(problem)(np.asarray(xi, dtype=float), float(self.beta))[0][0])
