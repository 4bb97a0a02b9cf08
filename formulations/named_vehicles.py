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


WATER_DENSITY = 1025.0
"""Density of sea water of the Otter's displacement (kg/m^3)."""
CROSSFLOW_DENSITY = 1026.0
"""Density of sea water of the Otter model's cross-flow drag (kg/m^3), as published."""
OTTER_LENGTH = 2.0
"""Length of the Otter USV (m)."""
OTTER_HULL_MASS = 55.0
"""The Otter's hull mass (kg)."""
OTTER_PAYLOAD = 25.0
"""The payload of the Otter's published model (kg), at ``(0, 0, -0.35)`` m."""
OTTER_HULL_CG_X = 0.2
"""Longitudinal position of the hull's centre of gravity ahead of midships (m)."""
OTTER_PONTOON_ARM = 0.395
"""Lateral distance of each pontoon's centreline, and its propeller, from the centreline (m)."""
OTTER_PONTOON_BEAM = 0.25
"""Beam of one pontoon (m)."""
OTTER_BLOCK = 0.4
"""Block coefficient of one pontoon."""
OTTER_MAX_SPEED = 6.0 * 1852.0 / 3600.0
"""The Otter's maximum forward speed, 6 knots (m/s)."""
OTTER_BOLLARD_AHEAD = 24.4 * GRAVITY
"""Bollard pull of both propellers ahead, 24.4 kgf (N); each propeller gives half."""
OTTER_BOLLARD_ASTERN = 13.6 * GRAVITY
"""Bollard pull of both propellers astern, 13.6 kgf (N); each propeller gives half."""
OTTER_YAW_TIME_CONSTANT = 1.0
"""The time constant of the Otter's linear yaw damping, ``T = M_66 / N_r`` (s)."""
OTTER_CROSSFLOW_CD = 1.0042
"""Hoerner's 2-D cross-flow drag coefficient at the Otter's ``B / (2 T) = 0.641``, linear
between the curve's points (0.5585, 1.0836) and (0.6464, 0.9986)."""


def otter_draft() -> float:
    """Draft of the Otter's two pontoons at the model's displacement (m):
    ``nabla / (2 C_b B_pont L)`` with ``nabla = (m + m_p) / rho``."""
    nabla = (OTTER_HULL_MASS + OTTER_PAYLOAD) / WATER_DENSITY
    return nabla / (2.0 * OTTER_BLOCK * OTTER_PONTOON_BEAM * OTTER_LENGTH)


def otter() -> MatrixVehicle:
    """The Otter USV (Maritime Robotics; Fossen's model, docs/problem.md, Named vehicles)
    reduced to surge, sway and yaw, with its two propellers' thrusts as inputs
    ``f = [T_port, T_starboard]`` (N).

    - ``M``: the rigid body of hull and payload (80 kg, the centre of gravity 0.1375 m ahead
      of midships: the sway-yaw coupling ``m x_g``; the yaw inertia of the hull's radius of
      gyration 0.25 L about its own centre, moved to midships) plus the added mass
      ``-X_udot = 0.1 m``, ``-Y_vdot = 1.5 m``, ``-N_rdot = 1.7 I_z`` (``m`` the hull's).
    - ``D_linear = diag(X_u, 0, N_r)``: ``X_u`` so that both propellers' bollard pull ahead
      holds the maximum speed, ``N_r = M_66 / T_yaw``; no linear sway damping.
    - ``D_quadratic = diag(0, Y_|v|v, N_|r|r)``: the model's strip-theory cross-flow drag
      (strips of area ``T dx`` over the length, the drag coefficient of one pontoon's
      section) in pure sway (``rho T C_d L / 2``) and pure yaw (``rho T C_d L^4 / 64``),
      and the model's extra yaw damping ``10 N_r |r| r``; the
      cross-flow drag's sway-yaw coupling ``|v + x r| (v + x r)`` is left out (the matrix
      model has no such term).
    - ``B = [[1, 1], [0, 0], [l, -l]]``: both propellers push in surge, at the lateral arm
      ``l`` (port at ``y = -l``: its thrust turns the bow to starboard, ``r > 0``).
    """
    m_rb = OTTER_HULL_MASS + OTTER_PAYLOAD
    x_g = OTTER_HULL_MASS * OTTER_HULL_CG_X / m_rb  # the payload on the centreline, x = 0
    # the published inertia dyadic I_g: the hull's radius of gyration 0.25 L plus its mass
    # at the combined centre of gravity's distance; the rigid body moved from that centre to
    # midships adds m x_g^2
    i_z = OTTER_HULL_MASS * (0.25 * OTTER_LENGTH) ** 2 + OTTER_HULL_MASS * x_g**2
    m66_rb = i_z + m_rb * x_g**2
    added = (0.1 * OTTER_HULL_MASS, 1.5 * OTTER_HULL_MASS, 1.7 * i_z)
    M = ((m_rb + added[0], 0.0, 0.0), (0.0, m_rb + added[1], m_rb * x_g),
         (0.0, m_rb * x_g, m66_rb + added[2]))  # fmt: skip
    x_u = OTTER_BOLLARD_AHEAD / OTTER_MAX_SPEED
    n_r = M[2][2] / OTTER_YAW_TIME_CONSTANT
    draft = otter_draft()
    # strips of lateral area T dx over the length, C_d of one pontoon's section
    sway = 0.5 * CROSSFLOW_DENSITY * draft * OTTER_CROSSFLOW_CD * OTTER_LENGTH
    yaw = 0.5 * CROSSFLOW_DENSITY * draft * OTTER_CROSSFLOW_CD * OTTER_LENGTH**4 / 32.0
    arm = OTTER_PONTOON_ARM
    return MatrixVehicle(
        M=M, D_linear=diagonal_matrix((x_u, 0.0, n_r)),
        D_quadratic=diagonal_matrix((0.0, sway, yaw + 10.0 * n_r)),
        B=((1.0, 1.0), (0.0, 0.0), (arm, -arm)),
        inputs=("T_port", "T_starboard"), units=("N", "N"),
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
    thrust_bounds : k floats
        The inputs' upper bounds (units of the vehicle's inputs).
    lower_bounds : k floats or None
        The inputs' lower bounds (None: ``-thrust_bounds``).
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
    input_weight_scale : k floats
        The paper's input weights R1, R2 of each input (the first ``k`` of the Falcon's)
        times these: the Falcon's bounds over the vehicle's, squared, so a fraction of an
        input's range costs what it costs the Falcon.
    length : float or None
        Length overall, m: the scores' convergence radius on this vehicle is a fixed
        fraction of it (:func:`formulations.vehicle_identity.convergence_radius_m`). None:
        ``path_scale`` times the Falcon's length (its scenario is scaled so).
    """

    name: str
    vehicle: Vehicle
    mass: float
    source: str
    thrust_bounds: tuple[float, ...]
    path_scale: float = 1.0
    start_x: float = 0.5
    dt: float = 0.1
    horizon: int = 10
    duration_s: float = 20.0
    input_weight_scale: tuple[float, ...] = (1.0, 1.0, 1.0)
    lower_bounds: tuple[float, ...] | None = None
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
                                                              strict=True))),
    "otter": NamedVehicle(
        "otter", otter(), mass=OTTER_HULL_MASS + OTTER_PAYLOAD,
        source="Otter USV (Maritime Robotics), Fossen (2021) Handbook of Marine Craft "
               "Hydrodynamics and Motion Control, 2nd ed., its MSS model otter.m",
        thrust_bounds=(OTTER_BOLLARD_AHEAD / 2, OTTER_BOLLARD_AHEAD / 2),
        lower_bounds=(-OTTER_BOLLARD_ASTERN / 2, -OTTER_BOLLARD_ASTERN / 2),
        path_scale=5.0, dt=0.25, horizon=20, duration_s=60.0, length=OTTER_LENGTH,
        input_weight_scale=((FALCON_BOUNDS[0] / (OTTER_BOLLARD_AHEAD / 2)) ** 2,) * 2),
}  # fmt: skip
"""The named vehicles, the Falcon first."""
