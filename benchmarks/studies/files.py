"""The names of the files the studies write into their output folder: the commands
that write them and the report that reads them use these (one definition)."""

from __future__ import annotations

RESULTS_CSV = "results.csv"
"""The suites' summary table (one row per run; ``runs/`` holds the per-step traces)."""
HORIZON_CSV = "horizon.csv"
LIMITS_CSV = "limits.csv"
PARETO_DIR = "pareto"
"""One folder per scenario, each with :data:`PARETO_CSV` and :data:`PARETO_MARKS_CSV`."""
PARETO_CSV = "pareto.csv"
PARETO_MARKS_CSV = "marks.csv"
CONFORMANCE_INSTANCES_CSV = "conformance.csv"
CONFORMANCE_LOOPS_CSV = "conformance_loops.csv"
CONFORMANCE_VERDICTS_CSV = "conformance_verdicts.csv"
SPEED_DIR = "speed"
"""Where a store of ``configs/speed.toml``'s runs is read from, if a user made one
(``make bench`` times those solvers under the timing protocol instead)."""
TIMING_CSV = "timing.csv"
"""The timing protocol's rows (:mod:`benchmarks.studies.timing`)."""
TIMING_CONDITIONS_JSON = "timing_conditions.json"
EXPORT_DIR = "export"
EXPORT_TIMING_JSON = "export_timing.json"
"""Written by ``export --measure`` into its folder."""
PER_VEHICLE_DIR = "per-vehicle"
"""One folder per named vehicle but the Falcon, each with :data:`HORIZON_CSV` and
:data:`EXPORT_DIR` (:mod:`benchmarks.studies.vehicle_studies`)."""
FIRST_MINIMA_CSV = "first_state_minima.csv"
"""The multi-start at the study's first states (:mod:`benchmarks.studies.first_minima`)."""
PRECISION_CSV = "precision.csv"
PRECISION_INSTANCES_CSV = "precision_instances.csv"
STAGES_JSON = "stages.json"
"""Written by ``bench``: the wall and CPU time of each stage."""
