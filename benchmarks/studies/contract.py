"""The study contract: what one study of ``make bench`` declares, in its own module.

A study module defines ``STUDIES``, a tuple of :class:`Study`, and names the files it
writes as its own constants (its report section reads them by these names); the registry
(:mod:`benchmarks.studies.registry`) finds every such module of this package, so adding a
study touches its module, its report section (``reports/sections/``) and its test.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

Argv = tuple[tuple[str, ...], ...]
"""Argument lists of ``python -m benchmarks``, one per command a stage runs."""


@dataclass(frozen=True)
class Command:
    """A study's own sub-command of ``python -m benchmarks``: its one-line help, its
    examples (the help's epilog), the options it adds to its parser and what it runs
    (the exit status)."""

    help: str
    examples: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    main: Callable[[argparse.Namespace], int]


@dataclass(frozen=True)
class Study:
    """One study: ``name`` (for ``bench --only``), a title and what it does (one line
    each), its command lines given the output folder, the files it writes there (relative
    paths), ``alone`` (whether it runs with the machine to itself, its numbers being
    timings, or may share it with its neighbours that need not run alone), ``order`` (its
    place in ``make bench``, smallest first), the solver set-ups it builds (``setups``, for
    ``bench`` to compile ahead; None: none worth it), its own sub-command, if it has one
    (``command``; the name is the study's), and ``core``: whether ``make bench`` runs it
    (the studies that answer the report's questions: which solver, which weighting, at what
    cost); ``make bench-full`` runs every study."""

    name: str
    title: str
    what: str
    argv: Callable[[str], Argv]
    files: tuple[str, ...] = field(default_factory=tuple)
    alone: bool = True
    order: float = 0.0
    setups: Callable[[], list[Any]] | None = None
    command: Command | None = None
    core: bool = False

    def commands(self, out: str) -> Argv:
        """Its argument lists of ``python -m benchmarks`` writing into ``out``."""
        return self.argv(out)


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (argparse's one-line error otherwise)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value
