"""The experiment: what only the simulated plant and the harness use of a scenario.

An :class:`Experiment` holds the plant's vehicle, its disturbances (ocean current,
measurement noise, actuator saturation), its integration, the initial state, the duration
and the deadline. No solver is given it: the problem (:mod:`formulations.spec`) is all a
solver sees, and the closed loop runs the two together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from formulations.errors import ConfigError
from formulations.spec import NX, positive, vector, whole
from formulations.vehicle import Vehicle, VehicleParams


@dataclass(frozen=True)
class PlantDisturbance:
    """What only the simulated plant sees (the controller never models it).

    Attributes
    ----------
    current : (float, float)
        Ocean current over ground at t = 0, m/s, earth frame; added to the kinematics
        (``x' = u cos psi - v sin psi + V_x``), the body velocities being relative to water.
    current_turn_rate : float
        The current's direction turns at this rate, rad/s (0: constant current).
    noise_std : 7 floats
        Standard deviations of zero-mean Gaussian noise on the measured
        ``[x, y, psi, u, v, r, s]`` (m, rad, m/s, rad/s; s is the controller's own: 0),
        drawn from the run's seed. Scores use the true state.
    thrust_limit : float or None
        The actuators saturate at this magnitude, N (N m for F_r), per axis, whatever the
        controller asks (its own bounds are unchanged).
    """

    current: tuple[float, ...] = (0.0, 0.0)
    current_turn_rate: float = 0.0
    noise_std: tuple[float, ...] = (0.0,) * NX
    thrust_limit: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "current", vector("plant.current", list(self.current), 2))
        noise = vector("plant.noise_std", list(self.noise_std), NX)
        if any(v < 0.0 for v in noise):
            raise ConfigError(f"plant.noise_std: must be >= 0, got {list(noise)!r}")
        object.__setattr__(self, "noise_std", noise)
        rate = self.current_turn_rate
        if not isinstance(rate, (int, float)) or isinstance(rate, bool) or not math.isfinite(rate):
            raise ConfigError(f"plant.current_turn_rate: expected a finite number, got {rate!r}")
        limit = self.thrust_limit
        if limit is not None and (not isinstance(limit, (int, float)) or isinstance(limit, bool)
                                  or not (math.isfinite(limit) and limit > 0)):  # fmt: skip
            raise ConfigError(f"plant.thrust_limit: must be a positive number, got {limit!r}")


def check_deadline_ms(value: Any) -> float | None:
    """A deadline (ms): None (off) or a positive finite number, else a ConfigError."""
    if value is None:
        return None
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ConfigError(f"deadline_ms: expected a number of ms, got {value!r}")
    if not (math.isfinite(value) and value > 0.0):
        raise ConfigError(f"deadline_ms: must be a positive number of ms, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Experiment:
    """The plant's side of one closed-loop run (docs/scenarios.md).

    Attributes
    ----------
    plant_vehicle : VehicleParams or MatrixVehicle
        Coefficients of the simulated truth (the prediction model's unless mismatch is
        studied; the same inputs).
    dt : float
        Sampling period, s: the plant holds each input this long (the controller's).
    initial_state : tuple of 7 floats
        The true ``[x, y, psi, u, v, r, s]`` at t = 0.
    duration_s : float
        Simulated time T, s.
    plant_substeps : int
        RK4 substeps of the plant per sampling period.
    plant : PlantDisturbance
        Current, measurement noise and actuator saturation.
    deadline_ms : float or None
        The closed loop's deadline mode: each decision must take at most this, ms (None:
        off); see docs/solvers.md, Deadlines.
    """

    plant_vehicle: Vehicle = field(default_factory=VehicleParams)
    dt: float = 0.1
    initial_state: tuple[float, ...] = (0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    duration_s: float = 20.0
    plant_substeps: int = 10
    plant: PlantDisturbance = field(default_factory=PlantDisturbance)
    deadline_ms: float | None = None

    def __post_init__(self) -> None:
        positive("dt", self.dt)
        positive("duration_s", self.duration_s)
        whole("plant_substeps", self.plant_substeps)
        state = vector("initial_state", list(self.initial_state), NX)
        object.__setattr__(self, "initial_state", state)
        object.__setattr__(self, "deadline_ms", check_deadline_ms(self.deadline_ms))
        if self.steps < 1:
            raise ConfigError(f"duration_s: shorter than one sampling period dt = {self.dt!r}")

    @property
    def steps(self) -> int:
        """Number of sampling instants with an applied input, round(T / dt)."""
        return round(self.duration_s / self.dt)
