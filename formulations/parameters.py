"""The problem's runtime parameters ``theta``: the numbers of a problem spec that its problem's
functions take as their last input instead of holding them as constants.

``theta`` (docs/problem.md, Runtime parameters) is, in this order: the path's parameters
(its kind's :attr:`~formulations.paths.Path.parameters`, e.g. a sinusoid's amplitude and
wavenumber), the prediction vehicle's coefficients (a diagonal vehicle: every field of
:class:`~formulations.vehicle.VehicleParams`; a matrix vehicle: the 3x3 matrices of
:data:`~formulations.matrix_vehicle.TERMS`, row by row, ``M^-1``, ``M^-1 B`` and the
pseudo-inverse ``B^+`` computed at set-up) and the desired surge ``surge_ref`` (m/s). What
stays in the graphs' structure is :func:`structure_key`: the path's kind (and a spline's
waypoints), the vehicle's model kind (a matrix vehicle's number of inputs), the input
penalty (the absolute one folds the feed-forward terms away), the horizon, dt, the cost
weights, the bounds and the current estimate. Two scenarios with the same structure key have
the same parametric functions, so a solver that compiles them with ``theta`` as an input
builds one library for both.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import TypeVar

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from formulations.matrix_vehicle import MatrixTerms, MatrixVehicle, term_names
from formulations.paths import Path
from formulations.spec import ProblemSpec
from formulations.vehicle import VehicleParams, model_kind, n_inputs

FloatArray = NDArray[np.float64]
T = TypeVar("T")

VEHICLE_FIELDS = tuple(f.name for f in dataclasses.fields(VehicleParams))
"""The vehicle's coefficients, in ``theta``'s order."""

STRUCTURE_FIELDS = ("input_penalty", "horizon", "dt", "cost_weights", "bounds",
                    "estimate_current")  # fmt: skip
"""The spec fields (beside the path's structure) that shape the problem's graphs."""


def _vehicle_names(spec: ProblemSpec) -> tuple[str, ...]:
    if isinstance(spec.vehicle, VehicleParams):
        return VEHICLE_FIELDS
    return term_names(n_inputs(spec.vehicle))


def parameter_names(spec: ProblemSpec) -> tuple[str, ...]:
    """The names of ``theta``'s entries: ``path.<field>``, ``vehicle.<field>`` (a matrix
    vehicle's ``vehicle.<term>.<i><j>``), ``surge_ref``."""
    return (*(f"path.{n}" for n in spec.path.parameters),
            *(f"vehicle.{n}" for n in _vehicle_names(spec)), "surge_ref")  # fmt: skip


def parameter_values(spec: ProblemSpec) -> FloatArray:
    """``theta`` of ``spec`` (see :func:`parameter_names`)."""
    path, vehicle = spec.path, spec.vehicle
    if isinstance(vehicle, VehicleParams):
        coefficients = [float(getattr(vehicle, n)) for n in VEHICLE_FIELDS]
    else:
        coefficients = [float(v) for v in vehicle.term_values()]
    return np.array([*(float(getattr(path, n)) for n in path.parameters), *coefficients,
                     float(spec.surge_ref)])  # fmt: skip


def structure_key(spec: ProblemSpec) -> tuple[object, ...]:
    """What the parametric functions of ``spec``'s problem are built from: the path
    with its parameters set to zero (its kind and structure), :data:`STRUCTURE_FIELDS`,
    and for a matrix vehicle its model kind (``"matrix"``) and, with fewer than 3 inputs,
    their number ``k`` last (a diagonal vehicle's key is the one it had before matrix
    vehicles existed, a 3-input matrix vehicle's the one before ``k`` could differ, so
    caches keyed on them stay valid)."""
    key = (spec.path.structure(), *(getattr(spec, n) for n in STRUCTURE_FIELDS))
    if model_kind(spec.vehicle) == "diagonal":
        return key
    k = n_inputs(spec.vehicle)
    return (*key, "matrix") if k == 3 else (*key, "matrix", k)


@dataclasses.dataclass(frozen=True)
class SymbolicParts:
    """The parts of a spec that ``theta`` holds, as expressions of the symbol ``theta``:
    the path and vehicle (copies whose parameter fields are entries of ``theta``) and the
    desired surge (m/s). A matrix vehicle is its
    :class:`~formulations.matrix_vehicle.MatrixTerms` of ``theta``'s entries."""

    theta: ca.SX
    path: Path
    vehicle: VehicleParams | MatrixTerms
    surge_ref: ca.SX


def symbolic_parts(spec: ProblemSpec) -> SymbolicParts:
    """A fresh symbol ``theta`` (:func:`parameter_names` long) and the parts of
    ``spec`` written in it."""
    names = parameter_names(spec)
    theta = ca.SX.sym("theta", len(names))
    n_path = len(spec.path.parameters)
    path = spec.path.with_symbols(theta[:n_path])
    entries = theta[n_path : len(names) - 1]
    vehicle: VehicleParams | MatrixTerms
    if isinstance(spec.vehicle, MatrixVehicle):
        vehicle = MatrixTerms.of_entries(entries, n_inputs(spec.vehicle))
    else:
        vehicle = _with_entries(spec.vehicle, VEHICLE_FIELDS, entries)
    return SymbolicParts(theta, path, vehicle, theta[-1])


def _with_entries(value: T, names: tuple[str, ...], entries: ca.SX) -> T:
    """A copy of the frozen dataclass ``value`` whose fields ``names`` are ``entries``
    (not validated: for building graphs only)."""
    twin = copy.copy(value)
    for i, name in enumerate(names):
        object.__setattr__(twin, name, entries[i])
    return twin


def bind(f: ca.Function, theta: FloatArray) -> ca.Function:
    """``f`` (SX, ``theta`` its last input) with ``theta`` fixed: the same name, inputs and
    outputs but the last, the parameters folded into the graph as constants."""
    n = f.n_in() - 1
    args = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(n)]
    out = f.call([*args, ca.DM(theta)])
    return ca.Function(f.name(), args, out, f.name_in()[:n], f.name_out())
