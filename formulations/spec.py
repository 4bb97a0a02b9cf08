"""The problem specification: everything that enters the optimal control problem.

A :class:`ProblemSpec` is what a solver may know (docs/problem.md): the controller's vehicle
model, the path, the cost weights, the input bounds, the horizon, the sampling period, the
desired surge, the input penalty (whether the feed-forward enters the input reference) and
whether the controller estimates the ocean current. The plant, its disturbances, the
duration and the deadline are the experiment's (:mod:`formulations.experiment`); a
scenario (:mod:`formulations.scenario`) is the pair.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import casadi as ca

from formulations.errors import ConfigError, finite_number
from formulations.paths import Path, Sinusoid
from formulations.vehicle import Vehicle, VehicleParams, n_inputs

InputPenalty = Literal["absolute", "deviation"]
"""``absolute``: w_ref = 0 (paper as printed); ``deviation``: w_ref = [tau_ff, v_sr]."""

NX = 7
"""The plant's state size, ``[x, y, psi, u, v, r, s]``."""
NU = 4
"""The input size of a vehicle with a force in every degree of freedom (the Falcon's
``[F_u, F_v, F_r, v_s]``); a spec's own is :attr:`ProblemSpec.nu`, its vehicle's inputs
and ``v_s``."""
MIN_NU = 2
"""The smallest input size: one force input and ``v_s``."""
MAX_HORIZON = 400
"""The longest prediction horizon a scenario may ask for, stages (40 s at dt = 0.1 s, twice
the paper's run). The solvers' set-up grows with N (CasADi graphs, compiled C, factorised
KKT patterns) and beyond this it takes minutes to hours for no study of this suite."""


def vector(name: str, value: Any, size: int | None) -> tuple[float, ...]:
    """``value`` as a tuple of ``size`` finite floats (None: between :data:`MIN_NU` and
    :data:`NU`, an input vector of some vehicle, checked against it by the spec)."""
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{name}: expected a list of {size or NU} numbers, got {value!r}")
    if size is not None and len(value) != size:
        raise ConfigError(f"{name}: expected {size} entries, got {len(value)}")
    if size is None and not MIN_NU <= len(value) <= NU:
        raise ConfigError(f"{name}: expected {MIN_NU} to {NU} entries (the vehicle's inputs "
                          f"and v_s), got {len(value)}")  # fmt: skip
    return tuple(finite_number(f"{name}[{i}]", item) for i, item in enumerate(value))


def positive(name: str, value: Any) -> None:
    """A ConfigError naming ``name`` unless ``value`` is a positive finite number."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ConfigError(f"{name}: expected a number, got {value!r}")
    if not (math.isfinite(value) and value > 0.0):
        raise ConfigError(f"{name}: must be a positive finite number, got {value!r}")


def whole(name: str, value: Any) -> None:
    """A ConfigError naming ``name`` unless ``value`` is an integer >= 1."""
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise ConfigError(f"{name}: must be an integer >= 1, got {value!r}")


@dataclass(frozen=True)
class CostWeights:
    """Diagonals of the paper's weighting matrices (IV-B).

    Q1, Q2, P1, P2 weight the 7 augmented-state errors ``[x, y, psi, u, v, r, s]``;
    R1, R2 weight the inputs ``w``: the vehicle's own and ``v_s`` (the Falcon's 4,
    ``[F_u, F_v, F_r, v_s]``; :attr:`ProblemSpec.nu` entries, checked by the spec).
    """

    Q1: tuple[float, ...] = (1e5, 1e5, 1e2, 0.1, 0.1, 0.1, 0.1)
    Q2: tuple[float, ...] = (1.0, 1.0, 1.0, 1e3, 0.1, 0.1, 0.1)
    P1: tuple[float, ...] = (100.0, 100.0, 10.0, 1e-3, 1e-3, 1e-3, 1e-3)
    P2: tuple[float, ...] = (0.1, 0.1, 0.1, 100.0, 1e-3, 1e-3, 1e-3)
    R1: tuple[float, ...] = (1e-3, 1e-3, 1e-3, 1e-3)
    R2: tuple[float, ...] = (1e-3, 1e-3, 1e-3, 1e-3)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            size = None if f.name.startswith("R") else NX
            values = vector(f"cost_weights.{f.name}", list(getattr(self, f.name)), size)
            for i, v in enumerate(values):
                if v < 0.0:
                    raise ConfigError(f"cost_weights.{f.name}[{i}]: must be >= 0, got {v!r}")
            object.__setattr__(self, f.name, values)


@dataclass(frozen=True)
class InputBounds:
    """Box on the inputs ``w`` (the Falcon's ``[F_u (N), F_v (N), F_r (N m), v_s (1/s)]``;
    a vehicle's own inputs and ``v_s``, :attr:`ProblemSpec.nu` entries, checked by the
    spec); strictly lower < upper."""

    lower: tuple[float, ...] = (-2000.0, -2000.0, -900.0, 0.0)
    upper: tuple[float, ...] = (2000.0, 2000.0, 900.0, 2.0)

    def __post_init__(self) -> None:
        lower = vector("bounds.lower", list(self.lower), None)
        upper = vector("bounds.upper", list(self.upper), None)
        if len(lower) != len(upper):
            raise ConfigError(f"bounds: lower has {len(lower)} entries and upper {len(upper)}: "
                              "both need one per input (the vehicle's inputs and v_s)")  # fmt: skip
        for i, (lo, hi) in enumerate(zip(lower, upper, strict=True)):
            if not lo < hi:
                raise ConfigError(f"bounds: lower[{i}] = {lo!r} must be below upper[{i}] = {hi!r}")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)


@dataclass(frozen=True)
class ProblemSpec:
    """What enters the optimal control problem, and all a solver is given of a scenario.

    Attributes
    ----------
    name : str
        The scenario's name (results and messages).
    path : Path
        The geometric path.
    vehicle : VehicleParams or MatrixVehicle
        Coefficients of the prediction model (the Falcon's diagonal kind or a matrix
        vehicle; the inputs ``w[:k]`` are the vehicle's own ``k``, ``w[k]`` is ``v_s``).
    input_penalty : {"absolute", "deviation"}
        Input reference in the cost (``deviation``: the feed-forward thrust and the desired
        path speed).
    dt : float
        Sampling period, s (the Euler step of the prediction model).
    horizon : int
        Prediction horizon N, stages.
    surge_ref : float
        Desired surge u_r, m/s.
    cost_weights : CostWeights
    bounds : InputBounds
    estimate_current : bool
        The prediction model carries an estimate of the ocean current that the closed
        loop's observer sets (docs/problem.md, Current estimate).
    """

    name: str = "paper"
    path: Path = field(default_factory=Sinusoid)
    vehicle: Vehicle = field(default_factory=VehicleParams)
    input_penalty: InputPenalty = "absolute"
    dt: float = 0.1
    horizon: int = 10
    surge_ref: float = 1.0
    cost_weights: CostWeights = field(default_factory=CostWeights)
    bounds: InputBounds = field(default_factory=InputBounds)
    estimate_current: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"name: expected a non-empty string, got {self.name!r}")
        if self.input_penalty not in get_args(InputPenalty):
            choices = ", ".join(get_args(InputPenalty))
            raise ConfigError(
                f"input_penalty: expected one of {choices}, got {self.input_penalty!r}"
            )
        positive("dt", self.dt)
        positive("surge_ref", self.surge_ref)
        whole("horizon", self.horizon)
        if self.horizon > MAX_HORIZON:
            raise ConfigError(
                f"horizon: at most {MAX_HORIZON} stages, got {self.horizon} (the solvers' "
                "set-up grows with N: compiled functions and KKT patterns of that size take "
                "minutes to hours to build)"
            )
        self._check_input_sizes()
        if not isinstance(self.estimate_current, bool):
            raise ConfigError(f"estimate_current: expected true or false, got "
                              f"{self.estimate_current!r}")  # fmt: skip

    def _check_input_sizes(self) -> None:
        """The bounds and input weights sized for the vehicle's inputs and ``v_s``."""
        k, nu = n_inputs(self.vehicle), self.nu
        for name, value in (("bounds.lower", self.bounds.lower),
                            ("bounds.upper", self.bounds.upper),
                            ("cost_weights.R1", self.cost_weights.R1),
                            ("cost_weights.R2", self.cost_weights.R2)):  # fmt: skip
            if len(value) != nu:
                raise ConfigError(f"{name}: expected {nu} entries (the vehicle's {k} inputs "
                                  f"and v_s), got {len(value)}")  # fmt: skip

    @property
    def nu(self) -> int:
        """Input size: the vehicle's ``k`` force inputs and the path speed ``v_s``."""
        return n_inputs(self.vehicle) + 1


def state_on_path(spec: ProblemSpec) -> tuple[float, ...]:
    """``[x, y, psi, u, v, r, s]`` at the path's first point ``s_min``: there, along the
    path's heading, at the desired surge, without sway or yaw rate. A state of the problem
    alone (no experiment), where a solver's set-up may build a first QP."""
    s = spec.path.s_min
    p, dp, _ = spec.path.geometry(s)
    heading = float(spec.path.heading(ca.SX(s), ca.SX(dp)))
    return (float(p[0]), float(p[1]), heading, spec.surge_ref, 0.0, 0.0, s)
