"""The contract of a solver whose controller step can be exported as standalone C.

``python -m benchmarks export`` (:mod:`benchmarks.studies.export_c`) writes a dependency-free C
library of one controller step. A solver takes part by declaring ``exportable`` in its
registry entry and implementing :class:`ExportableSolver`: it hands over its CasADi
functions (generated to C by CasADi, from the one problem definition) and the hand-written
C file of its step logic with its header, the library's API (``mompc_controller.h`` in the
export).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import casadi as ca

from formulations.problem import Problem


@dataclass(frozen=True)
class NativeController:
    """A solver's controller step as C, ready for code generation.

    Attributes
    ----------
    source : Path
        The C file of the step logic, exported as ``mompc_controller.c``; the file of the
        same name with ``.h`` declares its API and is exported as ``mompc_controller.h``.
        It calls the generated functions as ``mompc_<role>``.
    functions : dict of str to casadi.Function
        Role -> function; each is generated as ``mompc_<role>`` (``mompc_<role>.c`` and
        ``.h``) with the graph the suite's solver builds, so that both evaluate the same
        instructions.
    constants : dict of str to float, int, bool or tuple of float
        The solver's settings the step logic is compiled with, written as
        ``#define MOMPC_<NAME> value`` into ``mompc_config.h`` (a tuple as an array
        initialiser ``{...}``, e.g. the runtime parameters ``theta`` that the generated
        functions take as their last input).
    """

    source: Path
    functions: dict[str, ca.Function]
    constants: dict[str, float | int | bool | tuple[float, ...]]


class ExportableSolver(Protocol):
    """A solver with a standalone C controller step (its registry entry: ``exportable``)."""

    name: str

    def native_controller(self, problem: Problem) -> NativeController:
        """The functions, C source and constants of this solver's step on ``problem``
        (untimed; no set-up needed). Raises ValueError if these settings cannot be
        exported."""
        ...
