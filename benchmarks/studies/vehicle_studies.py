"""The horizon study and the C export on each named vehicle but the Falcon (``make
bench-full``): the Falcon's are the paper scenario's own studies (:mod:`.horizon`,
:mod:`.export_c`).

Each vehicle NAME gets ``DIR/per-vehicle/NAME/``: ``horizon.csv`` (``horizon --scenario
vehicle-NAME`` with the ``vehicle_lines`` of ``configs/studies/horizon.toml``) and
``export/export_timing.json`` (``export --solver S --scenario vehicle-NAME --measure``, S
the paper export study's solver, :func:`~benchmarks.studies.export_c.study_solver`);
``reports/sections/per_vehicle.py`` shows both per vehicle. The horizon study sets its
points up itself before it times any, so neither declares set-ups for ``compile-ahead``
(which ``bench`` stops before the last stage that has some: nothing compiles beside the
paper horizon study's timed runs).
"""

from __future__ import annotations

from benchmarks.studies.contract import Argv, Study
from benchmarks.studies.export_c import EXPORT_DIR, EXPORT_TIMING_JSON
from benchmarks.studies.horizon import HORIZON_CSV, LINES
from formulations.errors import ConfigError
from formulations.named_vehicles import NAMED_VEHICLES
from formulations.toml_files import read_toml
from solvers.reference import SolverRef

PER_VEHICLE_DIR = "per-vehicle"
"""One folder per named vehicle but the Falcon, each with the horizon study's file and the
export study's folder."""


def horizon_solvers() -> list[str]:
    """The horizon lines run on each vehicle (``vehicle_lines`` of the horizon study's
    config, each validated), at every N of that config."""
    doc = read_toml(LINES, "horizon config", LINES.name)
    names = doc.get("vehicle_lines", [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ConfigError(f"{LINES.name}: vehicle_lines must be a list of solver specs")
    return [SolverRef.parse(n, f"{LINES.name}: vehicle_lines").label for n in names]


def vehicles() -> list[str]:
    """The named vehicles the studies run on: every one but the Falcon, in registry order."""
    return [name for name in NAMED_VEHICLES if name != "falcon"]


def _horizon_argv(d: str) -> Argv:
    return tuple(("horizon", "--scenario", f"vehicle-{v}", "--solvers", ",".join(horizon_solvers()),
                  "--out", f"{d}/{PER_VEHICLE_DIR}/{v}") for v in vehicles())  # fmt: skip


def _export_argv(d: str) -> Argv:
    from benchmarks.studies.export_c import study_solver

    exported = study_solver()
    return tuple(("export", "--solver", exported, "--scenario", f"vehicle-{v}", "--measure",
                  "--out", f"{d}/{PER_VEHICLE_DIR}/{v}/{EXPORT_DIR}")
                 for v in vehicles())  # fmt: skip


STUDIES = (
    Study("horizon-vehicles", "horizon per vehicle",
          "solve time against the horizon N on each named vehicle but the Falcon",
          _horizon_argv,
          tuple(f"{PER_VEHICLE_DIR}/{v}/{HORIZON_CSV}" for v in vehicles()), order=41),
    Study("export-vehicles", "export per vehicle",
          "the real-time PMP as standalone C on each named vehicle but the Falcon, timed "
          "beside the Python call", _export_argv,
          tuple(f"{PER_VEHICLE_DIR}/{v}/{EXPORT_DIR}/{EXPORT_TIMING_JSON}" for v in vehicles()),
          order=81),
)  # fmt: skip
