"""Scenarios: the named set-ups and TOML scenario files (both in docs/scenarios.md).

A scenario is everything that defines one closed-loop experiment apart from the solver and
the weight policy: path, vehicle (prediction model and plant), horizon, weights, bounds,
input penalty, initial state and duration. Files are validated on load; any problem raises
:class:`~formulations.errors.ConfigError` with one line naming the field.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any, Literal, get_args

from formulations.errors import ConfigError, did_you_mean, finite_number, unknown_key
from formulations.matrix_vehicle import MATRIX_FIELDS, MatrixVehicle, matrix_vehicle_from_mapping
from formulations.named_vehicles import NAMED_VEHICLES, NamedVehicle
from formulations.paths import (
    Circle,
    Lemniscate,
    Path,
    Sinusoid,
    Spline,
    StraightLine,
    make_path,
    path_to_mapping,
)
from formulations.toml_files import dumps_toml, read_toml
from formulations.vehicle import Vehicle, VehicleParams, check_vehicle, n_inputs

InputPenalty = Literal["absolute", "deviation"]
"""``absolute``: w_ref = 0 (paper as printed); ``deviation``: w_ref = [tau_ff, v_sr]."""

NX = 7
NU = 4
"""The input size of a vehicle with a force in every degree of freedom (the Falcon's
``[F_u, F_v, F_r, v_s]``); a scenario's own is :attr:`Scenario.nu`, its vehicle's inputs
and ``v_s``."""
MIN_NU = 2
"""The smallest input size: one force input and ``v_s``."""
MAX_HORIZON = 400
"""The longest prediction horizon a scenario may ask for, stages (40 s at dt = 0.1 s, twice
the paper's run). The solvers' set-up grows with N (CasADi graphs, compiled C, factorised
KKT patterns) and beyond this it takes minutes to hours for no study of this suite."""


def _vector(name: str, value: Any, size: int | None) -> tuple[float, ...]:
    """``value`` as a tuple of ``size`` finite floats (None: between :data:`MIN_NU` and
    :data:`NU`, an input vector of some vehicle, checked against it by the scenario)."""
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{name}: expected a list of {size or NU} numbers, got {value!r}")
    if size is not None and len(value) != size:
        raise ConfigError(f"{name}: expected {size} entries, got {len(value)}")
    if size is None and not MIN_NU <= len(value) <= NU:
        raise ConfigError(f"{name}: expected {MIN_NU} to {NU} entries (the vehicle's inputs "
                          f"and v_s), got {len(value)}")  # fmt: skip
    return tuple(finite_number(f"{name}[{i}]", item) for i, item in enumerate(value))


@dataclass(frozen=True)
class CostWeights:
    """Diagonals of the paper's weighting matrices (IV-B).

    Q1, Q2, P1, P2 weight the 7 augmented-state errors ``[x, y, psi, u, v, r, s]``;
    R1, R2 weight the inputs ``w``: the vehicle's own and ``v_s`` (the Falcon's 4,
    ``[F_u, F_v, F_r, v_s]``; :attr:`Scenario.nu` entries, checked by the scenario).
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
            values = _vector(f"cost_weights.{f.name}", list(getattr(self, f.name)), size)
            for i, v in enumerate(values):
                if v < 0.0:
                    raise ConfigError(f"cost_weights.{f.name}[{i}]: must be >= 0, got {v!r}")
            object.__setattr__(self, f.name, values)


@dataclass(frozen=True)
class InputBounds:
    """Box on the inputs ``w`` (the Falcon's ``[F_u (N), F_v (N), F_r (N m), v_s (1/s)]``;
    a vehicle's own inputs and ``v_s``, :attr:`Scenario.nu` entries, checked by the
    scenario); strictly lower < upper."""

    lower: tuple[float, ...] = (-2000.0, -2000.0, -900.0, 0.0)
    upper: tuple[float, ...] = (2000.0, 2000.0, 900.0, 2.0)

    def __post_init__(self) -> None:
        lower = _vector("bounds.lower", list(self.lower), None)
        upper = _vector("bounds.upper", list(self.upper), len(lower))
        for i, (lo, hi) in enumerate(zip(lower, upper, strict=True)):
            if not lo < hi:
                raise ConfigError(f"bounds: lower[{i}] = {lo!r} must be below upper[{i}] = {hi!r}")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)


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
        object.__setattr__(self, "current", _vector("plant.current", list(self.current), 2))
        noise = _vector("plant.noise_std", list(self.noise_std), NX)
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


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment set-up (docs/scenarios.md, docs/problem.md).

    Attributes
    ----------
    name : str
        Identifier used in results.
    path : Path
        The geometric path.
    vehicle : VehicleParams or MatrixVehicle
        Coefficients of the prediction model (the Falcon's diagonal kind or a matrix
        vehicle; the inputs ``w[:k]`` are the vehicle's own ``k``, ``w[k]`` is ``v_s``).
    plant_vehicle : VehicleParams or MatrixVehicle
        Coefficients of the simulated truth (equal to ``vehicle`` unless mismatch is studied;
        the same inputs).
    input_penalty : {"absolute", "deviation"}
        Input reference in the cost.
    dt : float
        Sampling period, s.
    horizon : int
        Prediction horizon N, stages.
    duration_s : float
        Simulated time T, s.
    surge_ref : float
        Desired surge u_r, m/s.
    initial_state : tuple of 7 floats
        ``[x, y, psi, u, v, r, s]`` at t = 0.
    plant_substeps : int
        RK4 substeps of the plant per sampling period.
    plant : PlantDisturbance
        Current, measurement noise and actuator saturation of the plant only.
    deadline_ms : float or None
        The closed loop's deadline mode: each decision must take at most this, ms (None:
        off); see docs/solvers.md, Deadlines.
    estimate_current : bool
        Offset-free path following under current: the controller estimates the ocean
        current from the measured states (a disturbance observer) and predicts with it
        (docs/problem.md, Current estimate). Off in the paper's scenarios.
    """

    name: str = "paper"
    path: Path = field(default_factory=Sinusoid)
    vehicle: Vehicle = field(default_factory=VehicleParams)
    plant_vehicle: Vehicle = field(default_factory=VehicleParams)
    input_penalty: InputPenalty = "absolute"
    dt: float = 0.1
    horizon: int = 10
    duration_s: float = 20.0
    surge_ref: float = 1.0
    initial_state: tuple[float, ...] = (0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    cost_weights: CostWeights = field(default_factory=CostWeights)
    bounds: InputBounds = field(default_factory=InputBounds)
    plant_substeps: int = 10
    plant: PlantDisturbance = field(default_factory=PlantDisturbance)
    deadline_ms: float | None = None
    estimate_current: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"name: expected a non-empty string, got {self.name!r}")
        if self.input_penalty not in get_args(InputPenalty):
            choices = ", ".join(get_args(InputPenalty))
            raise ConfigError(
                f"input_penalty: expected one of {choices}, got {self.input_penalty!r}"
            )
        for key in ("dt", "duration_s", "surge_ref"):
            value = getattr(self, key)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ConfigError(f"{key}: expected a number, got {value!r}")
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{key}: must be a positive finite number, got {value!r}")
        for key in ("horizon", "plant_substeps"):
            value = getattr(self, key)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"{key}: must be an integer >= 1, got {value!r}")
        if self.horizon > MAX_HORIZON:
            raise ConfigError(
                f"horizon: at most {MAX_HORIZON} stages, got {self.horizon} (the solvers' "
                "set-up grows with N: compiled functions and KKT patterns of that size take "
                "minutes to hours to build)"
            )
        self._check_input_sizes()
        state = _vector("initial_state", list(self.initial_state), NX)
        object.__setattr__(self, "initial_state", state)
        object.__setattr__(self, "deadline_ms", check_deadline_ms(self.deadline_ms))
        if not isinstance(self.estimate_current, bool):
            raise ConfigError(f"estimate_current: expected true or false, got "
                              f"{self.estimate_current!r}")  # fmt: skip
        if self.steps < 1:
            raise ConfigError(f"duration_s: shorter than one sampling period dt = {self.dt!r}")

    def _check_input_sizes(self) -> None:
        """The bounds, input weights and plant vehicle sized for the vehicle's inputs."""
        k, nu = n_inputs(self.vehicle), self.nu
        if n_inputs(self.plant_vehicle) != k:
            raise ConfigError(f"plant_vehicle: has {n_inputs(self.plant_vehicle)} inputs, the "
                              f"vehicle {k} (the plant takes the controller's inputs)")  # fmt: skip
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

    @property
    def steps(self) -> int:
        """Number of sampling instants with an applied input, round(T / dt)."""
        return round(self.duration_s / self.dt)


def check_deadline_ms(value: Any) -> float | None:
    """A deadline (ms): None (off) or a positive finite number, else a ConfigError."""
    if value is None:
        return None
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ConfigError(f"deadline_ms: expected a number of ms, got {value!r}")
    if not (math.isfinite(value) and value > 0.0):
        raise ConfigError(f"deadline_ms: must be a positive number of ms, got {value!r}")
    return float(value)


HYDRODYNAMIC = ("X_udot", "Y_vdot", "N_rdot", "X_u", "Y_v", "N_r", "D_u", "D_v", "D_r")


def scaled_vehicle(vehicle: VehicleParams, factor: float) -> VehicleParams:
    """Every added-mass and damping coefficient times ``factor`` (mass and I_z kept)."""
    return dataclasses.replace(vehicle, **{k: getattr(vehicle, k) * factor for k in HYDRODYNAMIC})


def _paper() -> Scenario:
    return Scenario()


def _paper_ff() -> Scenario:
    return Scenario(name="paper-ff", input_penalty="deviation")


def _beyond(name: str, **changes: Any) -> Callable[[], Scenario]:
    """A scenario beyond the paper: paper-ff's cost (the surge can reach 1 m/s) with
    ``changes``."""
    return lambda: dataclasses.replace(_paper_ff(), name=name, **changes)


NAMED_SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "paper": _paper,
    "paper-ff": _paper_ff,
    "line": _beyond("line", path=StraightLine(theta=math.pi / 6),
                    initial_state=(0.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
    # the start at the centre of the circle: every path point is nearest (singular for
    # closest-point guidance, harmless for the virtual target s)
    "circle-centre": _beyond("circle-centre", path=Circle(radius=3.0, cx=0.0, cy=3.0),
                             initial_state=(0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
    "figure-eight": _beyond("figure-eight", path=Lemniscate(a=4.0, k=0.25)),
    "spline": _beyond("spline", path=Spline()),
    "current": _beyond("current", plant=PlantDisturbance(current=(0.0, 0.2))),
    "turning-current": _beyond("turning-current",
                               plant=PlantDisturbance(current=(0.0, 0.2), current_turn_rate=0.1)),
    # the same plants, the controller estimating the current (offset-free)
    "current-ofs": _beyond("current-ofs", plant=PlantDisturbance(current=(0.0, 0.2)),
                           estimate_current=True),
    "turning-current-ofs": _beyond("turning-current-ofs", estimate_current=True,
                                   plant=PlantDisturbance(current=(0.0, 0.2),
                                                          current_turn_rate=0.1)),
    "mismatch+20": _beyond("mismatch+20", plant_vehicle=scaled_vehicle(VehicleParams(), 1.2)),
    "mismatch-20": _beyond("mismatch-20", plant_vehicle=scaled_vehicle(VehicleParams(), 0.8)),
    "noise": _beyond("noise", plant=PlantDisturbance(
        noise_std=(0.02, 0.02, 0.01, 0.02, 0.02, 0.01, 0.0))),
    "thrust-500N": _beyond("thrust-500N", plant=PlantDisturbance(thrust_limit=500.0)),
}  # fmt: skip


def vehicle_scenario(named: NamedVehicle) -> Scenario:
    """``vehicle-NAME``: paper-ff (the sinusoid, the deviation input penalty, the paper's
    weights) on the named vehicle, the path scaled by its
    :attr:`~formulations.named_vehicles.NamedVehicle.path_scale`, its start, ``dt`` and
    ``horizon``, its
    input bounds, the input weights scaled by its ``input_weight_scale``."""
    base, k = _paper_ff(), named.path_scale
    w = base.cost_weights
    n = n_inputs(named.vehicle)
    scale = (*named.input_weight_scale, 1.0)
    weights = dataclasses.replace(
        w,
        R1=tuple(r * c for r, c in zip((*w.R1[:n], w.R1[-1]), scale, strict=True)),
        R2=tuple(r * c for r, c in zip((*w.R2[:n], w.R2[-1]), scale, strict=True)),
    )
    hi = named.thrust_bounds
    lo = tuple(-h for h in hi) if named.lower_bounds is None else named.lower_bounds
    return dataclasses.replace(
        base, name=f"vehicle-{named.name}", vehicle=named.vehicle, plant_vehicle=named.vehicle,
        path=Sinusoid(amplitude=k, wavenumber=1.0 / k), dt=named.dt, horizon=named.horizon,
        duration_s=named.duration_s, cost_weights=weights,
        initial_state=(named.start_x, *base.initial_state[1:]),
        bounds=InputBounds(lower=(*lo, base.bounds.lower[-1]), upper=(*hi, base.bounds.upper[-1])),
    )  # fmt: skip


def _of_vehicle(named: NamedVehicle) -> Callable[[], Scenario]:
    return lambda: vehicle_scenario(named)


NAMED_SCENARIOS.update({f"vehicle-{v.name}": _of_vehicle(v) for v in NAMED_VEHICLES.values()})

_TOP_KEYS = {
    "name", "base", "input_penalty", "dt", "horizon", "duration_s", "surge_ref",
    "initial_state", "plant_substeps", "path", "vehicle", "plant_vehicle", "cost_weights",
    "bounds", "plant", "deadline_ms", "estimate_current",
}  # fmt: skip
LEGACY_WEIGHTS = "weights"
"""The old name of ``[cost_weights]``, still read (scenario files stored before the rename)."""


def _table(doc: Mapping[str, Any], key: str) -> dict[str, Any]:
    value = doc.get(key, {})
    if not isinstance(value, dict):
        raise ConfigError(f"{key}: expected a table, got {value!r}")
    return dict(value)


MODELS = ("diagonal", "matrix")
"""The vehicle model kinds of a ``[vehicle]`` table's ``model``."""
_MATRIX_KEYS = {*MATRIX_FIELDS, "inputs", "units", "model", "base"}


def _vehicle(base: Vehicle, table: dict[str, Any], key: str) -> Vehicle:
    """The vehicle of a ``[vehicle]`` (or ``[plant_vehicle]``) table over ``base``: its
    ``base`` (a named vehicle) and ``model`` (``diagonal`` or ``matrix``) choose what the
    other keys override; without them the table overrides ``base``'s fields."""
    if "base" in table:
        name = table.pop("base")
        if not isinstance(name, str) or name not in NAMED_VEHICLES:
            raise ConfigError(f"{key}.base: unknown vehicle {name!r} (known: "
                              f"{', '.join(NAMED_VEHICLES)})"
                              + did_you_mean(name, NAMED_VEHICLES))  # fmt: skip
        base = NAMED_VEHICLES[name].vehicle
    model = table.get("model", "matrix" if isinstance(base, MatrixVehicle) else "diagonal")
    if model not in MODELS:
        raise ConfigError(f"{key}.model: expected one of {', '.join(MODELS)}, got {model!r}")
    if model == "matrix":
        for name in table:
            if name not in _MATRIX_KEYS:
                raise unknown_key(key, name, _MATRIX_KEYS)
        start = base if isinstance(base, MatrixVehicle) else None
        return matrix_vehicle_from_mapping(table, key, start)
    table.pop("model", None)
    diagonal = base if isinstance(base, VehicleParams) else VehicleParams()
    known = {f.name for f in dataclasses.fields(VehicleParams)} | {"model", "base"}
    for name in table:
        if name not in known:
            raise unknown_key(key, name, known)
    check_vehicle({**dataclasses.asdict(diagonal), **table}, key)  # the table's name in errors
    return dataclasses.replace(diagonal, **table)


def scenario_from_mapping(doc: Mapping[str, Any], source: str = "scenario") -> Scenario:
    """Build a validated :class:`Scenario` from a parsed TOML document.

    ``base`` names the scenario whose values are the defaults (``paper`` if absent); every
    other key overrides one field. Unknown keys are rejected.
    """
    for key in doc:
        if key not in _TOP_KEYS | {LEGACY_WEIGHTS}:
            raise unknown_key("", key, _TOP_KEYS, source)
    base_name = doc.get("base", "paper")
    if not isinstance(base_name, str) or base_name not in NAMED_SCENARIOS:
        raise ConfigError(
            f"base: unknown scenario {base_name!r} (known: {', '.join(NAMED_SCENARIOS)})"
            + did_you_mean(base_name, NAMED_SCENARIOS)
        )
    base = NAMED_SCENARIOS[base_name]()
    changes: dict[str, Any] = {}
    for key in ("name", "input_penalty", "dt", "horizon", "duration_s", "surge_ref",
                "plant_substeps", "deadline_ms", "estimate_current"):  # fmt: skip
        if key in doc:
            changes[key] = doc[key]
    if "initial_state" in doc:
        changes["initial_state"] = _vector("initial_state", doc["initial_state"], NX)
    if "path" in doc:
        changes["path"] = make_path(_table(doc, "path"))
    vehicle = _vehicle(base.vehicle, _table(doc, "vehicle"), "vehicle")
    changes["vehicle"] = vehicle
    # The plant follows the model unless it is given on its own.
    plant_base = vehicle if "plant_vehicle" not in doc else base.plant_vehicle
    changes["plant_vehicle"] = _vehicle(plant_base, _table(doc, "plant_vehicle"), "plant_vehicle")
    if "cost_weights" in doc and LEGACY_WEIGHTS in doc:
        raise ConfigError("scenario: give [cost_weights] only ([weights] is its old name)")
    key = LEGACY_WEIGHTS if LEGACY_WEIGHTS in doc else "cost_weights"
    weights = _table(doc, key)
    for name in weights:
        if name not in {f.name for f in dataclasses.fields(CostWeights)}:
            raise unknown_key(key, name, [f.name for f in dataclasses.fields(CostWeights)])
    changes["cost_weights"] = dataclasses.replace(base.cost_weights, **weights)
    bounds = _table(doc, "bounds")
    for name in bounds:
        if name not in ("lower", "upper"):
            raise unknown_key("bounds", name, ("lower", "upper"))
    changes["bounds"] = dataclasses.replace(base.bounds, **bounds)
    plant = _table(doc, "plant")
    known = {f.name for f in dataclasses.fields(PlantDisturbance)}
    for name in plant:
        if name not in known:
            raise unknown_key("plant", name, known)
    changes["plant"] = dataclasses.replace(base.plant, **plant)
    return dataclasses.replace(base, **changes)


def load_scenario(spec: str) -> Scenario:
    """A named scenario (:data:`NAMED_SCENARIOS`) or the path of a TOML scenario file."""
    if spec in NAMED_SCENARIOS:
        return NAMED_SCENARIOS[spec]()
    file = FsPath(spec)
    if file.suffix != ".toml":
        known = ", ".join(NAMED_SCENARIOS)
        raise ConfigError(
            f"scenario: unknown name {spec!r} (known: {known}, or a .toml file)"
            + did_you_mean(spec, NAMED_SCENARIOS)
        )
    doc = read_toml(file, "scenario", spec)
    doc.setdefault("name", file.stem)
    try:
        return scenario_from_mapping(doc, source=spec)
    except ConfigError as exc:  # say which file, as a top-level key's message does
        if spec in str(exc):
            raise
        raise ConfigError(f"{exc} (in {spec})") from None


def _plain(value: Any) -> Any:
    """A scenario field as TOML-ready plain data: tuples become lists, dataclasses tables,
    paths their ``[path]`` table; None (no value) stays None and is left out by callers."""
    if isinstance(value, Path):
        return path_to_mapping(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        items = ((f.name, _plain(getattr(value, f.name))) for f in dataclasses.fields(value))
        return {k: v for k, v in items if v is not None}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def scenario_to_mapping(scenario: Scenario) -> dict[str, Any]:
    """Every value of ``scenario`` as plain data (the resolved scenario: ``base`` and the
    overrides applied). :func:`scenario_from_mapping` of it gives ``scenario`` back."""
    resolved: dict[str, Any] = _plain(scenario)
    return resolved


def scenario_to_toml(scenario: Scenario) -> str:
    """The resolved ``scenario`` as a scenario file (every field written out)."""
    header = (
        f"# scenario {scenario.name}, resolved: every value after base and the overrides\n"
        "# (units: see the scenario format; load it with --scenario FILE)\n"
    )
    return header + dumps_toml(scenario_to_mapping(scenario))
