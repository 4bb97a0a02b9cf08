"""The oracle of the SQP's C engine: the same solver with the Python loop of
:mod:`solvers.sqp.loop` for every solve (no engine), against which the tests compare the
engine's iterations on the backends it serves (``riccati``, ``osqp``)."""

from __future__ import annotations

import dataclasses
from typing import Any

from formulations.problem import Problem
from solvers.registry import solver_instance
from solvers.sqp.engine import SqpEngine
from solvers.sqp.solver import SqpSolver


@dataclasses.dataclass
class PythonLoopSqp(SqpSolver):
    """:class:`SqpSolver` without its C engine: every solve in the Python loop."""

    def _make_engine(self) -> SqpEngine | None:
        return None


def python_loop(name: str, problem: Problem, **options: Any) -> PythonLoopSqp:
    """The registered SQP variant ``name`` with ``options``, set up on ``problem``, its
    solves in the Python loop."""
    solver = solver_instance(name, **options)
    if not isinstance(solver, SqpSolver):
        raise TypeError(f"{name} is no SQP variant")
    fields = {f.name: getattr(solver, f.name) for f in dataclasses.fields(solver) if f.init}
    oracle = PythonLoopSqp(**fields)
    oracle.setup(problem)
    return oracle
