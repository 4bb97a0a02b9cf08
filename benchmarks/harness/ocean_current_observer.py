"""The controller's estimate of the ocean current, from the measured states alone.

A disturbance observer on the kinematics: over one sampling period the vehicle moves over
ground by its body velocities rotated to the earth frame plus the current,
``p_k - p_{k-1} = int R(psi) [u, v] dt + c dt``. With the integral by the trapezoid rule
on the two measured states, each period gives a raw estimate

    c_raw,k = (p_k - p_{k-1}) / dt - (R(psi_{k-1}) [u, v]_{k-1} + R(psi_k) [u, v]_k) / 2

(m/s, earth frame), and a first-order filter with time constant ``time_constant_s`` smooths
it (a turning current is followed with a lag of that time constant). The estimate enters
the prediction model through the measured state (:meth:`formulations.problem.Problem.augment`),
so that every solver predicts with it (docs/problem.md, Current estimate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

TIME_CONSTANT_S = 0.5
"""Filter time constant of the estimate, s: the lag behind a turning current against the
smoothing of the raw estimate (docs/problem.md, "Current estimate")."""


def earth_velocity(state: FloatArray) -> FloatArray:
    """``R(psi) [u, v]`` (2,), m/s: the body velocity relative to the water, in the earth
    frame, of a measured state ``[x, y, psi, u, v, r, ...]``."""
    psi, u, v = float(state[2]), float(state[3]), float(state[4])
    return np.array([u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi)])


@dataclass
class CurrentObserver:
    """The estimate of the module docstring for a sampling period ``dt`` (s).

    :meth:`update` takes each measured state in turn and returns the estimate (2,, m/s)
    to predict with from that instant; before two measurements it is zero.
    """

    dt: float
    time_constant_s: float = TIME_CONSTANT_S
    estimate: FloatArray = field(default_factory=lambda: np.zeros(2))
    _previous: FloatArray | None = field(default=None, repr=False)

    def reset(self) -> None:
        """Forget every measurement (a new run)."""
        self.estimate = np.zeros(2)
        self._previous = None

    def update(self, measured: FloatArray) -> FloatArray:
        """The estimate after the measured state ``measured`` (7,) of this instant."""
        state = np.asarray(measured, dtype=float)
        previous, self._previous = self._previous, state.copy()
        if previous is None:
            return self.estimate.copy()
        moved = (state[:2] - previous[:2]) / self.dt
        raw = moved - 0.5 * (earth_velocity(previous) + earth_velocity(state))
        gain = 1.0 - math.exp(-self.dt / self.time_constant_s)
        self.estimate = self.estimate + gain * (raw - self.estimate)
        estimate: FloatArray = self.estimate.copy()
        return estimate
