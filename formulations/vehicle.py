"""Falcon 3-DOF vehicle: parameters and the continuous horizontal-plane dynamics.

Conventions: state ``x = [x, y, psi, u, v, r]`` (m, m, rad, m/s, m/s, rad/s), thrust
``tau = [F_u, F_v, F_r]`` (N, N, N m). Model (paper eq. 1-3; equation 2 as stated in
docs/problem.md)::

    M_x u' - M_y v r + X_u u + D_u u|u| = F_u
    M_y v' + M_x u r + Y_v v + D_v v|v| = F_v
    M_psi r' - (M_x - M_y) u v + N_r r + D_r r|r| = F_r

The functions accept CasADi symbols or numbers, so the same lines serve the prediction model,
the plant and the feed-forward thrust. :func:`vehicle_ode` and :func:`inverse_dynamics` also
take a matrix vehicle (:mod:`formulations.matrix_vehicle`), of which the Falcon is the
diagonal case.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import casadi as ca

from formulations.errors import ConfigError
from formulations.matrix_vehicle import (
    MatrixTerms,
    MatrixVehicle,
    diagonal_matrix,
    matrix_acceleration,
    matrix_inverse_dynamics,
)


@dataclass(frozen=True)
class VehicleParams:
    """Identified Saab SeaEye Falcon coefficients (paper IV-B).

    Attributes
    ----------
    m : float
        Mass, kg.
    I_z : float
        Yaw moment of inertia, kg m^2.
    X_udot, Y_vdot, N_rdot : float
        Added-mass coefficients (kg, kg, kg m^2); negative by convention.
    X_u, Y_v, N_r : float
        Linear damping (N s/m, N s/m, N m s/rad).
    D_u, D_v, D_r : float
        Quadratic damping (N s^2/m^2, N s^2/m^2, N m s^2/rad^2).
    """

    m: float = 116.0
    I_z: float = 13.1
    X_udot: float = -167.6
    Y_vdot: float = -477.2
    N_rdot: float = -15.9
    X_u: float = 26.9
    Y_v: float = 35.8
    N_r: float = 3.5
    D_u: float = 241.3
    D_v: float = 503.8
    D_r: float = 76.9

    def __post_init__(self) -> None:
        check_vehicle({f.name: getattr(self, f.name) for f in fields(self)}, "vehicle")

    @property
    def M_x(self) -> float:
        """Surge inertia m - X_udot, kg."""
        return self.m - self.X_udot

    @property
    def M_y(self) -> float:
        """Sway inertia m - Y_vdot, kg."""
        return self.m - self.Y_vdot

    @property
    def M_psi(self) -> float:
        """Yaw inertia I_z - N_rdot, kg m^2."""
        return self.I_z - self.N_rdot


RANGES: dict[str, tuple[str, str]] = {
    "m": ("> 0", "kg"), "I_z": ("> 0", "kg m^2"),
    "X_udot": ("any, with M_x = m - X_udot > 0", "kg"),
    "Y_vdot": ("any, with M_y = m - Y_vdot > 0", "kg"),
    "N_rdot": ("any, with M_psi = I_z - N_rdot > 0", "kg m^2"),
    "X_u": (">= 0", "N s/m"), "Y_v": (">= 0", "N s/m"), "N_r": (">= 0", "N m s/rad"),
    "D_u": (">= 0", "N s^2/m^2"), "D_v": (">= 0", "N s^2/m^2"), "D_r": (">= 0", "N m s^2/rad^2"),
}  # fmt: skip
"""Each coefficient's physical range and unit: a body's mass and inertia are positive,
damping dissipates energy (a negative one feeds it in), and the rigid-body plus added mass
of each axis is positive (else the accelerations of eq. 1-3 are undefined or reversed)."""
_TOTALS = (("M_x", "m", "X_udot", "kg"), ("M_y", "m", "Y_vdot", "kg"),
           ("M_psi", "I_z", "N_rdot", "kg m^2"))  # fmt: skip


def check_vehicle(values: Mapping[str, Any], where: str) -> None:
    """A ConfigError (``where`` names the table, e.g. ``plant_vehicle``) for the first
    coefficient of ``values`` (every field of :class:`VehicleParams`) that is not a finite
    number in its physical range (:data:`RANGES`)."""
    for name, value in values.items():
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ConfigError(f"{where}.{name}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}.{name}: must be finite, got {value!r}")
    for name, (bound, unit) in RANGES.items():
        value = values[name]
        if (bound == "> 0" and not value > 0) or (bound == ">= 0" and not value >= 0):
            raise ConfigError(f"{where}.{name}: must be {bound} ({unit}), got {value!r}")
    for total, body, added, unit in _TOTALS:
        if not values[body] - values[added] > 0:
            raise ConfigError(
                f"{where}.{added}: {total} = {body} - {added} must be > 0 ({unit}), got "
                f"{values[body]!r} - {values[added]!r} = {values[body] - values[added]:g}"
            )


def hydrodynamic_load(p: VehicleParams, nu: ca.SX) -> ca.SX:
    """Coriolis and damping terms ``C(nu) nu + D(nu) nu`` (3,), N and N m, for nu = [u, v, r]."""
    u, v, r = nu[0], nu[1], nu[2]
    return ca.vertcat(
        -p.M_y * v * r + p.X_u * u + p.D_u * u * ca.fabs(u),
        p.M_x * u * r + p.Y_v * v + p.D_v * v * ca.fabs(v),
        -(p.M_x - p.M_y) * u * v + p.N_r * r + p.D_r * r * ca.fabs(r),
    )


def inertia(p: VehicleParams) -> ca.DM | ca.SX:
    """Diagonal of the (diagonal) inertia matrix, [M_x, M_y, M_psi] (symbolic where the
    coefficients are)."""
    return ca.vertcat(p.M_x, p.M_y, p.M_psi)


Vehicle = VehicleParams | MatrixVehicle
"""A vehicle of either model kind: the Falcon's diagonal one or the matrix one."""
ModelTerms = VehicleParams | MatrixVehicle | MatrixTerms
"""What the model's functions take: a vehicle, or a matrix vehicle's (symbolic) terms."""


def model_kind(vehicle: Vehicle) -> str:
    """``"diagonal"`` (:class:`VehicleParams`) or ``"matrix"`` (:class:`MatrixVehicle`)."""
    return "diagonal" if isinstance(vehicle, VehicleParams) else "matrix"


def n_inputs(vehicle: ModelTerms) -> int:
    """The vehicle's number of force inputs ``k``: 3 for the diagonal model (``[F_u, F_v,
    F_r]``), a matrix vehicle's columns of ``B``. A problem's input ``w`` is these and the
    path speed ``v_s``, ``k + 1`` entries."""
    return 3 if isinstance(vehicle, VehicleParams) else vehicle.n_inputs


def _terms(p: MatrixVehicle | MatrixTerms) -> MatrixTerms:
    return p.terms() if isinstance(p, MatrixVehicle) else p


def vehicle_ode(p: ModelTerms, x: ca.SX, tau: ca.SX) -> ca.SX:
    """Time derivative of the 6-state ``x`` under the inputs ``tau`` (continuous model,
    eq. 4; for a matrix vehicle ``tau`` is its inputs ``f``)."""
    psi = x[2]
    u, v, r = x[3], x[4], x[5]
    eta_dot = ca.vertcat(u * ca.cos(psi) - v * ca.sin(psi), u * ca.sin(psi) + v * ca.cos(psi), r)
    if isinstance(p, VehicleParams):
        nu_dot = (tau - hydrodynamic_load(p, x[3:6])) / inertia(p)
    else:
        nu_dot = matrix_acceleration(_terms(p), x[3:6], tau)
    return ca.vertcat(eta_dot, nu_dot)


def inverse_dynamics(p: ModelTerms, nu: ca.SX, nu_dot: ca.SX) -> ca.SX:
    """Inputs that produce the body acceleration ``nu_dot`` at velocity ``nu`` (3,): the
    thrust, or for a matrix vehicle its inputs ``f = B^+ tau`` (k,; the least-squares
    input when ``B`` has fewer columns than rows)."""
    if isinstance(p, VehicleParams):
        return inertia(p) * nu_dot + hydrodynamic_load(p, nu)
    out: ca.SX = matrix_inverse_dynamics(_terms(p), nu, nu_dot)
    return out


def as_matrix_vehicle(p: VehicleParams) -> MatrixVehicle:
    """The diagonal vehicle ``p`` written as a matrix vehicle: ``M = diag(M_x, M_y, M_psi)``,
    ``D_linear = diag(X_u, Y_v, N_r)``, ``D_quadratic = diag(D_u, D_v, D_r)``, ``B = I``."""
    return MatrixVehicle(
        M=diagonal_matrix((p.M_x, p.M_y, p.M_psi)),
        D_linear=diagonal_matrix((p.X_u, p.Y_v, p.N_r)),
        D_quadratic=diagonal_matrix((p.D_u, p.D_v, p.D_r)),
        B=diagonal_matrix((1.0, 1.0, 1.0)),
        inputs=("F_u", "F_v", "F_r"), units=("N", "N", "N m"),
    )  # fmt: skip
