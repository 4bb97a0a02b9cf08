"""The named vehicles (docs/problem.md, Named vehicles): each with its source, its input
bounds and the scale of its ``vehicle-NAME`` scenario.

Each named vehicle's coefficients are the published ones (cited in docs/problem.md); the
Falcon is the diagonal model of :class:`~formulations.vehicle.VehicleParams`, the others
matrix vehicles (:mod:`formulations.matrix_vehicle`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formulations.matrix_vehicle import Matrix, MatrixVehicle, as_matrix, diagonal_matrix
from formulations.vehicle import Vehicle, VehicleParams, model_kind

SUPPLY_LENGTH = 76.2
"""Length of the supply vessel (m), the bis system's length unit."""
SUPPLY_MASS = 6.0e6
"""Mass of the supply vessel (kg), the bis system's mass unit."""
GRAVITY = 9.81
"""Acceleration of gravity (m/s^2) of the bis system's time unit ``sqrt(L / g)``."""
SUPPLY_M_BIS = ((1.1274, 0.0, 0.0), (0.0, 1.8902, -0.0744), (0.0, -0.0744, 0.1278))
"""Nondimensional (bis) inertia matrix of the supply vessel, Fossen, Sagatun and Sorensen
(1996), as reproduced in Fossen (2021), App. D."""
SUPPLY_D_BIS = ((0.0358, 0.0, 0.0), (0.0, 0.1183, -0.0124), (0.0, -0.0041, 0.0308))
"""Nondimensional (bis) linear damping matrix of the supply vessel (same sources)."""


def from_bis(bis: tuple[tuple[float, ...], ...], scale: float) -> Matrix:
    """A dimensional 3x3 matrix from its bis form: ``scale * T^-1 bis T^-1`` with
    ``T^-1 = diag(1, 1, L)`` (the yaw row and column carry the length ``L``)."""
    t = np.diag([1.0, 1.0, SUPPLY_LENGTH])
    return as_matrix("bis", (scale * t @ np.array(bis) @ t).tolist())


SUPPLY_BOUNDS = (9.0e5, 3.0e5, 7.8e6)
"""The supply vessel's generalised-force bounds (N, N, N m): two main propellers of
2 x 17.6 x 160^2 N, two bow tunnel thrusters of 2 x 2.4 x 250^2 N, and their yaw moment at
the tunnels' arms of 30 m and 22 m (docs/problem.md, Named vehicles)."""


def supply_vessel() -> MatrixVehicle:
    """The offshore supply vessel (L = 76.2 m, 6000 t): its published linear DP model
    ``M = m T^-1 M'' T^-1``, ``D = m sqrt(g/L) T^-1 D'' T^-1``, no quadratic damping. Its
    inputs are the generalised forces ``[X, Y, N]`` as fractions of their bounds
    (:data:`SUPPLY_BOUNDS`): ``B = diag(SUPPLY_BOUNDS)``, each input in [-1, 1]."""
    return MatrixVehicle(
        M=from_bis(SUPPLY_M_BIS, SUPPLY_MASS),
        D_linear=from_bis(SUPPLY_D_BIS, SUPPLY_MASS * math.sqrt(GRAVITY / SUPPLY_LENGTH)),
        B=diagonal_matrix(SUPPLY_BOUNDS),
        inputs=("X/X_max", "Y/Y_max", "N/N_max"), units=("1", "1", "1"),
    )  # fmt: skip


@dataclass(frozen=True)
class NamedVehicle:
    """A named vehicle and what its ``vehicle-NAME`` scenario takes from it.

    Attributes
    ----------
    name : str
    vehicle : VehicleParams or MatrixVehicle
    mass : float
        Rigid-body mass, kg.
    source : str
        One line: the publication of the coefficients.
    thrust_bounds : 3 floats
        The inputs' symmetric bounds (units of the vehicle's inputs).
    path_scale : float
        The sinusoid's amplitude (m) and wavelength / 2 pi (m): the paper's path times this.
    start_x : float
        The initial position's x, m (at rest, y = 0, heading 0; the paper's is 0.5 m).
    dt : float
        Sampling period of its scenario, s.
    horizon : int
        Prediction horizon of its scenario, stages.
    duration_s : float
        Simulated time of its scenario, s.
    input_weight_scale : 3 floats
        The paper's input weights R1, R2 of each input times these: the Falcon's bounds over
        the vehicle's, squared, so a fraction of an input's range costs what it costs the
        Falcon.
    length : float or None
        Length overall, m: the scores' convergence radius on this vehicle is a fixed
        fraction of it (:func:`formulations.vehicle_identity.convergence_radius_m`). None:
        ``path_scale`` times the Falcon's length (its scenario is scaled so).
    """

    name: str
    vehicle: Vehicle
    mass: float
    source: str
    thrust_bounds: tuple[float, float, float]
    path_scale: float = 1.0
    start_x: float = 0.5
    dt: float = 0.1
    horizon: int = 10
    duration_s: float = 20.0
    input_weight_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    length: float | None = None

    @property
    def length_m(self) -> float:
        """The vehicle's length, m: its declared ``length``, else ``path_scale`` times the
        Falcon's :data:`FALCON_LENGTH`."""
        return self.length if self.length is not None else self.path_scale * FALCON_LENGTH

    @property
    def model(self) -> str:
        """The model kind: ``diagonal`` or ``matrix``."""
        return model_kind(self.vehicle)


FALCON_BOUNDS = (2000.0, 2000.0, 900.0)
"""The Falcon's thrust bounds (N, N, N m), the paper's."""
FALCON_LENGTH = 1.0
"""The Falcon's length overall (m), Saab Seaeye's specification of the Falcon ROV."""

NAMED_VEHICLES: dict[str, NamedVehicle] = {
    "falcon": NamedVehicle(
        "falcon", VehicleParams(), mass=116.0,
        source="Saab SeaEye Falcon ROV, identified coefficients of the paper (IV-B)",
        thrust_bounds=FALCON_BOUNDS, length=FALCON_LENGTH),
    "supply": NamedVehicle(
        "supply", supply_vessel(), mass=SUPPLY_MASS,
        source="offshore supply vessel, linear DP model of Fossen, Sagatun & Sorensen "
               "(1996), Control Eng. Practice 4(3)",
        thrust_bounds=(1.0, 1.0, 1.0), path_scale=SUPPLY_LENGTH, start_x=7.62,
        dt=2.0, horizon=20, duration_s=600.0, length=SUPPLY_LENGTH,
        input_weight_scale=tuple((f / s) ** 2 for f, s in zip(FALCON_BOUNDS, (1.0, 1.0, 1.0),
                                                              strict=True))),  # type: ignore[arg-type]
}  # fmt: skip
"""The named vehicles, the Falcon first."""
