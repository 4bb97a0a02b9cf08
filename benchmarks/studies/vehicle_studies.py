"""The horizon study and the C export on each named vehicle but the Falcon (``make
bench-full``): the Falcon's are the paper scenario's own studies (:mod:`.horizon`,
:mod:`.export_c`).

Each vehicle NAME gets ``DIR/per-vehicle/NAME/``: ``horizon.csv`` (``horizon --scenario
vehicle-NAME`` with :data:`HORIZON_SOLVERS`) and ``export/export_timing.json`` (``export
--solver pmp-rt --scenario vehicle-NAME --measure``); ``reports/sections/per_vehicle.py``
shows both per vehicle. The horizon study sets its points up itself before it times any,
so neither declares set-ups for ``compile-ahead`` (which ``bench`` stops before the last
stage that has some: nothing compiles beside the paper horizon study's timed runs).
"""

from __future__ import annotations

from benchmarks.studies.contract import Argv, Study
from benchmarks.studies.files import EXPORT_DIR, EXPORT_TIMING_JSON, HORIZON_CSV, PER_VEHICLE_DIR
from formulations.named_vehicles import NAMED_VEHICLES

HORIZON_SOLVERS = ("pmp", "pmp-rt", "ipopt", "fatrop", "acados-rti")
"""The horizon lines run on each vehicle: one per method family of the paper-scenario
study (barrier PMP, its real-time variant, interior point, structure-exploiting interior
point, a real-time SQP peer), each at every N of ``configs/studies/horizon.toml``. Left
out: the paper study's backend variants, sqp-rti (its failed solves on both vehicles are
declared in the registry) and sqp, whose solves fail on vehicle-otter beyond N = 20
(docs/cli.md, horizon)."""
EXPORTED = "pmp-rt"
"""The solver exported as C on each vehicle (the paper scenario's export study's)."""


def vehicles() -> list[str]:
    """The named vehicles the studies run on: every one but the Falcon, in registry order."""
    return [name for name in NAMED_VEHICLES if name != "falcon"]


def _horizon_argv(d: str) -> Argv:
    return tuple(("horizon", "--scenario", f"vehicle-{v}", "--solvers", ",".join(HORIZON_SOLVERS),
                  "--out", f"{d}/{PER_VEHICLE_DIR}/{v}") for v in vehicles())  # fmt: skip


def _export_argv(d: str) -> Argv:
    return tuple(("export", "--solver", EXPORTED, "--scenario", f"vehicle-{v}", "--measure",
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
