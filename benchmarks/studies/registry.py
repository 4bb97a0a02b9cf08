"""The studies of ``make bench``, found in their modules.

Every module of :mod:`benchmarks.studies` that defines ``STUDIES`` (a tuple of
:class:`~benchmarks.studies.contract.Study`) is one; :func:`studies` gives them in their
declared order, the report last. ``bench`` runs them in that order (consecutive studies
that need not run alone side by side, as one stage), ``bench --list`` prints them, ``bench
--only`` runs some of them, and ``python -m benchmarks`` adds the sub-command of each that
declares one. A study names the files it writes in its own module (``Study.files``, from
the module's constants that its report section reads them by).
"""

from __future__ import annotations

import importlib
import pkgutil
from functools import cache

import benchmarks.studies as package
from benchmarks.studies.contract import Study
from formulations.errors import ConfigError, did_you_mean

REPORT = Study("report", "report", "report.md and report.html",
               lambda d: (("report", d),), ("report.md", "report.html"),
               order=float("inf"), core=True)  # fmt: skip
"""The last stage: the report, reading every other study's results."""


@cache
def studies() -> tuple[Study, ...]:
    """The studies in ``make bench``'s order; the report comes last, reading the others'.
    Found on first use (a study module may import this one)."""
    found: list[Study] = []
    for info in pkgutil.iter_modules(package.__path__):
        module = importlib.import_module(f"{package.__name__}.{info.name}")
        found += getattr(module, "STUDIES", ())
    names = [s.name for s in found]
    if len(set(names)) != len(names):
        raise RuntimeError(f"studies: two studies share a name ({sorted(names)})")
    return tuple(sorted([*found, REPORT], key=lambda s: (s.order, s.name)))


def study_names() -> list[str]:
    return [s.name for s in studies()]


def core_names() -> str:
    """The studies ``make bench`` runs (the core ones and the report), comma-separated as
    ``--only`` takes them; ``make bench-full`` runs every study."""
    return ",".join(s.name for s in studies() if s.core)


def not_run(names: list[str]) -> list[Study]:
    """The studies of the registry (the report aside) whose names are not in ``names``."""
    return [s for s in studies() if s.name not in names and s is not REPORT]


def select_studies(only: str | None) -> list[Study]:
    """The registry in order, or the comma-separated ``only`` of it (ConfigError naming an
    unknown study)."""
    if only is None:
        return list(studies())
    wanted = [n.strip() for n in only.split(",") if n.strip()]
    unknown = [n for n in wanted if n not in study_names()]
    if unknown or not wanted:
        hint = did_you_mean(unknown[0], study_names()) if unknown else ""
        raise ConfigError(f"--only: unknown study {', '.join(unknown) or repr(only)}; "
                          f"expected some of {', '.join(study_names())}{hint}")  # fmt: skip
    return [s for s in studies() if s.name in wanted]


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
