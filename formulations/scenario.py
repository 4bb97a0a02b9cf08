"""Scenarios: the named set-ups and TOML scenario files (both in docs/scenarios.md).

A scenario is everything that defines one closed-loop experiment apart from the solver and
the weight policy, as a scenario file spells it: path, vehicle (prediction model and plant),
horizon, weights, bounds, input penalty, initial state and duration. It is the pair of a
:class:`~formulations.spec.ProblemSpec` (what enters the optimal control problem, all a
solver is given: :attr:`Scenario.spec`) and an :class:`~formulations.experiment.Experiment`
(the plant, its disturbances, the initial state, the duration and the deadline:
:attr:`Scenario.experiment`). Files are validated on load; any problem raises
:class:`~formulations.errors.ConfigError` with one line naming the field.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

from formulations.errors import ConfigError, did_you_mean, unknown_key
from formulations.experiment import Experiment, PlantDisturbance, check_deadline_ms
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
from formulations.spec import (
    MAX_HORIZON,
    MIN_NU,
    NU,
    NX,
    CostWeights,
    InputBounds,
    InputPenalty,
    ProblemSpec,
    vector,
)
from formulations.toml_files import dumps_toml, read_toml
from formulations.vehicle import Vehicle, VehicleParams, check_vehicle, n_inputs

__all__ = [
    "MAX_HORIZON",
    "MIN_NU",
    "NAMED_SCENARIOS",
    "NU",
    "NX",
    "CostWeights",
    "Experiment",
    "InputBounds",
    "InputPenalty",
    "PlantDisturbance",
    "ProblemSpec",
    "Scenario",
    "check_deadline_ms",
    "load_scenario",
    "scaled_vehicle",
    "scenario_from_mapping",
    "scenario_to_mapping",
    "scenario_to_toml",
    "vehicle_scenario",
]  # fmt: skip

SPEC_FIELDS = tuple(f.name for f in dataclasses.fields(ProblemSpec))
"""The scenario's fields that are its spec's (``dt`` is also the experiment's)."""
EXPERIMENT_FIELDS = tuple(f.name for f in dataclasses.fields(Experiment))
"""The scenario's fields that are its experiment's (``dt`` is both's)."""


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment set-up (docs/scenarios.md, docs/problem.md), the fields
    of a scenario file: those of its :attr:`spec` (documented on
    :class:`~formulations.spec.ProblemSpec`) and of its :attr:`experiment` (on
    :class:`~formulations.experiment.Experiment`), ``dt`` shared. The plant's vehicle has
    the prediction vehicle's inputs (the plant takes the controller's inputs).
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
        spec = ProblemSpec(**{k: getattr(self, k) for k in SPEC_FIELDS})
        k = n_inputs(self.vehicle)
        if n_inputs(self.plant_vehicle) != k:
            raise ConfigError(f"plant_vehicle: has {n_inputs(self.plant_vehicle)} inputs, the "
                              f"vehicle {k} (the plant takes the controller's inputs)")  # fmt: skip
        experiment = Experiment(**{k: getattr(self, k) for k in EXPERIMENT_FIELDS})
        object.__setattr__(self, "initial_state", experiment.initial_state)
        object.__setattr__(self, "deadline_ms", experiment.deadline_ms)
        object.__setattr__(self, "_parts", (spec, experiment))

    @property
    def spec(self) -> ProblemSpec:
        """What enters the optimal control problem: all a solver is given."""
        spec: ProblemSpec = self.__dict__["_parts"][0]
        return spec

    @property
    def experiment(self) -> Experiment:
        """What only the plant and the harness use."""
        experiment: Experiment = self.__dict__["_parts"][1]
        return experiment

    @property
    def nu(self) -> int:
        """Input size: the vehicle's ``k`` force inputs and the path speed ``v_s``."""
        return self.spec.nu

    @property
    def steps(self) -> int:
        """Number of sampling instants with an applied input, round(T / dt)."""
        return self.experiment.steps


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
RENAMED = {"weights": "cost_weights"}
"""Keys of an older scenario file and their names now: unknown, named in the error's hint."""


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
        if key not in _TOP_KEYS:
            raise unknown_key("", key, _TOP_KEYS, source, RENAMED)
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
        changes["initial_state"] = vector("initial_state", doc["initial_state"], NX)
    if "path" in doc:
        changes["path"] = make_path(_table(doc, "path"))
    vehicle = _vehicle(base.vehicle, _table(doc, "vehicle"), "vehicle")
    changes["vehicle"] = vehicle
    # The plant follows the model unless it is given on its own.
    plant_base = vehicle if "plant_vehicle" not in doc else base.plant_vehicle
    changes["plant_vehicle"] = _vehicle(plant_base, _table(doc, "plant_vehicle"), "plant_vehicle")
    weights = _table(doc, "cost_weights")
    for name in weights:
        if name not in {f.name for f in dataclasses.fields(CostWeights)}:
            raise unknown_key("cost_weights", name,
                              [f.name for f in dataclasses.fields(CostWeights)])  # fmt: skip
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
