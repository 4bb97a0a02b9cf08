"""Which named vehicle a scenario predicts with, and the convergence radius that follows.

A scenario's vehicle is named after the named vehicle
(:data:`~formulations.named_vehicles.NAMED_VEHICLES`) whose coefficients it has: the
prediction model's, compared in matrix form (so the Falcon written as a matrix vehicle is
still the Falcon); any other vehicle (a scenario file's own coefficients) is
:data:`CUSTOM`. The plant's vehicle does not enter: a model-mismatch scenario predicts
with the Falcon and is the Falcon's.

The convergence radius of the scores (docs/scores.md) is :data:`CONVERGENCE_FRACTION` of
the vehicle's length: 5 cm for the 1 m Falcon. A custom vehicle has the length of the
named vehicle closest to it in surge inertia ``M[0][0]`` (rigid body plus added mass, kg;
on a log scale): a Falcon or a supply vessel with changed coefficients keeps its radius.
"""

from __future__ import annotations

import math

from formulations.matrix_vehicle import MATRIX_FIELDS, MatrixVehicle
from formulations.named_vehicles import NAMED_VEHICLES
from formulations.vehicle import Vehicle, VehicleParams, as_matrix_vehicle

CUSTOM = "custom"
"""The vehicle name of a scenario whose prediction vehicle is no named vehicle."""
CONVERGENCE_FRACTION = 0.05
"""The convergence radius as a fraction of the vehicle's length (5 cm on the 1 m Falcon)."""


def _matrix(vehicle: Vehicle) -> MatrixVehicle:
    return as_matrix_vehicle(vehicle) if isinstance(vehicle, VehicleParams) else vehicle


def _coefficients(vehicle: Vehicle) -> tuple[object, ...]:
    matrix = _matrix(vehicle)
    return tuple(getattr(matrix, name) for name in MATRIX_FIELDS)


def vehicle_name(vehicle: Vehicle) -> str:
    """The name of the named vehicle with ``vehicle``'s coefficients, else :data:`CUSTOM`."""
    mine = _coefficients(vehicle)
    for name, named in NAMED_VEHICLES.items():
        if _coefficients(named.vehicle) == mine:
            return name
    return CUSTOM


def surge_inertia(vehicle: Vehicle) -> float:
    """``M[0][0]`` of the vehicle's matrix form: mass plus surge added mass, kg."""
    return float(_matrix(vehicle).M[0][0])


def vehicle_length_m(vehicle: Vehicle) -> float:
    """The vehicle's length, m: a named vehicle's own; a custom one's that of the named
    vehicle closest to it in surge inertia (module docstring)."""
    name = vehicle_name(vehicle)
    if name != CUSTOM:
        return NAMED_VEHICLES[name].length_m
    m = surge_inertia(vehicle)
    nearest = min(NAMED_VEHICLES.values(),
                  key=lambda k: abs(math.log(m / surge_inertia(k.vehicle))))  # fmt: skip
    return nearest.length_m


def convergence_radius_m(vehicle: Vehicle) -> float:
    """Path error (m) below which a run on ``vehicle`` counts as converged:
    :data:`CONVERGENCE_FRACTION` of its length."""
    return CONVERGENCE_FRACTION * vehicle_length_m(vehicle)
