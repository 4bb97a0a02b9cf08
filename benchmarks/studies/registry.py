"""The studies of ``make bench``, registered once.

Each :class:`Study` gives its command lines (``python -m benchmarks ...`` writing into the
output folder) and the files it writes there. ``bench`` runs :data:`STUDIES` in order
(consecutive studies that need not run alone side by side, as one stage), ``bench --list``
prints them, ``bench --only`` runs some of them, and the report reads each study's results
from the file names below, which the commands that write them use too.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from formulations.errors import ConfigError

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
PRECISION_CSV = "precision.csv"
PRECISION_INSTANCES_CSV = "precision_instances.csv"
STAGES_JSON = "stages.json"
"""Written by ``bench``: the wall and CPU time of each stage."""


@dataclass(frozen=True)
class Study:
    """One study: ``name`` (for ``bench --only``), a title and what it does (one line each),
    its command lines given the output folder, the files it writes there (relative
    paths), and ``alone``: whether it runs with the machine to itself (its numbers are
    timings, or it reads every other study's results) or may share it with its
    neighbours in :data:`STUDIES` that need not run alone."""

    name: str
    title: str
    what: str
    argv: Callable[[str], tuple[tuple[str, ...], ...]]
    files: tuple[str, ...] = field(default_factory=tuple)
    alone: bool = True
    setups: Callable[[], list[Any]] | None = None
    """The solver set-ups its commands build (``SolverSetup`` of
    :mod:`benchmarks.studies.compile_ahead`), for ``bench`` to compile ahead; None: none
    worth it."""

    def commands(self, out: str) -> tuple[tuple[str, ...], ...]:
        """Its argument lists of ``python -m benchmarks`` writing into ``out``."""
        return self.argv(out)


def _suite(config: str, *extra: str, sub: str = "") -> Callable[[str], tuple[tuple[str, ...], ...]]:
    return lambda d: (("suite", "--config", config, *extra, "--out", f"{d}{sub}"),)


def _suite_setups(config: str) -> Callable[[], list[Any]]:
    def setups() -> list[Any]:
        from benchmarks.studies.compile_ahead import suite_setups

        return suite_setups(config)

    return setups


def _horizon_setups() -> list[Any]:
    from benchmarks.studies.compile_ahead import horizon_setups

    return horizon_setups()


def speed_variants() -> list[str]:
    """The solver specs with options (the QP-backend variants) that the speed runs time
    (``configs/speed.toml``)."""
    from benchmarks.harness.suite_config import CONFIG_DIR
    from formulations.toml_files import read_toml

    doc = read_toml(CONFIG_DIR / "speed.toml", "config", "speed")
    return [s for s in doc.get("solvers", []) if isinstance(s, str) and "[" in s]


def _conformance(d: str) -> tuple[tuple[str, ...], ...]:
    """Every registered solver at its default options and the speed runs' QP-backend
    variants: each solver the report gives a speed verdict has a conformance verdict."""
    solvers = ",".join(["registered", *speed_variants()])
    return (("conformance", "--solver", solvers, "--workers", "2", "--out", d, "--no-fail"),)


def _pareto(d: str) -> tuple[tuple[str, ...], ...]:
    return tuple(
        ("pareto", "--solvers", "ipopt,pmp,sqp", "--scenario", scenario, "--out",
         f"{d}/{PARETO_DIR}/{scenario}")
        for scenario in ("paper", "paper-ff")
    )  # fmt: skip


STUDIES: tuple[Study, ...] = (
    Study("default", "default study",
          "every solver, the paper's weightings, paper and paper-ff",
          _suite("default"), (RESULTS_CSV,)),
    Study("realtime", "real time",
          "the deadline mode: every scenario against the 100 ms period; the runs whose "
          "deadline never acted are also the scenarios' nominal results",
          _suite("realtime"), (RESULTS_CSV,), setups=_suite_setups("realtime")),
    Study("robustness", "robustness", "the Monte-Carlo sweep of seeded initial conditions",
          _suite("robustness"), (RESULTS_CSV,), setups=_suite_setups("robustness")),
    Study("horizon", "horizon", "solve time against the horizon N",
          lambda d: (("horizon", "--out", d),), (HORIZON_CSV,), setups=_horizon_setups),
    Study("limit", "limit", "T_min per scenario",
          lambda d: (("limit", "--out", d),), (LIMITS_CSV,), alone=False),
    Study("pareto", "Pareto fronts", "the fronts at the initial states of paper and paper-ff",
          _pareto, (f"{PARETO_DIR}/",), alone=False),
    Study("conformance", "conformance",
          "every registered solver's and the speed runs' QP-backend variants' cold solves "
          "on the certified set", _conformance,
          (CONFORMANCE_INSTANCES_CSV, CONFORMANCE_LOOPS_CSV, CONFORMANCE_VERDICTS_CSV),
          alone=False),
    Study("export", "export", "the real-time PMP as standalone C, timed beside the Python call",
          lambda d: (("export", "--solver", "pmp-rt", "--measure", "--out",
                      f"{d}/{EXPORT_DIR}"),),
          (f"{EXPORT_DIR}/{EXPORT_TIMING_JSON}",)),
    Study("precision", "precision",
          "each solver's accuracy knob swept over two instances of each class of the "
          "certified set, two solvers at a time",
          lambda d: (("precision", "--solvers", "registered", "--per-class", "2",
                      "--workers", "2", "--out", d),),
          (PRECISION_CSV, PRECISION_INSTANCES_CSV)),
    Study("timing", "timing protocol",
          "the default study's fixed and logistic runs timed again on one pinned CPU, every "
          "solver set up first, the solvers interleaved pass by pass (the report's step times)",
          lambda d: (("timing", "--out", d),), (TIMING_CSV, TIMING_CONDITIONS_JSON)),
    Study("report", "report", "report.md and report.html",
          lambda d: (("report", d),), ("report.md", "report.html")),
)  # fmt: skip
"""The studies in ``make bench``'s order; the report comes last, reading the others'."""


def study_names() -> list[str]:
    return [s.name for s in STUDIES]


def select_studies(only: str | None) -> list[Study]:
    """The registry in order, or the comma-separated ``only`` of it (ConfigError naming an
    unknown study)."""
    if only is None:
        return list(STUDIES)
    wanted = [n.strip() for n in only.split(",") if n.strip()]
    unknown = [n for n in wanted if n not in study_names()]
    if unknown or not wanted:
        raise ConfigError(f"--only: unknown study {', '.join(unknown) or repr(only)}; "
                          f"expected some of {', '.join(study_names())}")  # fmt: skip
    return [s for s in STUDIES if s.name in wanted]


def ahead_of_time(studies: list[Study]) -> list[Study]:
    """The studies of ``studies`` whose solvers ``bench`` compiles ahead: those with set-ups
    after its first stage (the first stage's own start at once)."""
    groups = grouped(studies)
    return [s for group in groups[1:] for s in group if s.setups is not None]


def grouped(studies: list[Study]) -> list[list[Study]]:
    """``studies`` as the stages of ``bench``: each study that runs alone on its own, each
    run of consecutive ones that need not, together."""
    groups: list[list[Study]] = []
    for study in studies:
        if groups and not study.alone and not groups[-1][-1].alone:
            groups[-1].append(study)
        else:
            groups.append([study])
    return groups


def describe(studies: list[Study], out: str = "DIR") -> str:
    """The studies as ``bench --list`` prints them: name, what, commands, files."""
    lines = []
    for s in studies:
        shared = "" if s.alone else " (side by side with its neighbours that need not run alone)"
        lines.append(f"{s.name}: {s.what}{shared}")
        lines += [f"    python -m benchmarks {' '.join(argv)}" for argv in s.commands(out)]
        lines.append(f"    writes {', '.join(f'{out}/{f}' for f in s.files)}")
    return "\n".join(lines)
