"""The SQP's QP backends, one module each, registered here by name.

Every backend solves ``min 1/2 d^T P d + q^T d  s.t.  l <= A d <= u`` on the fixed sparsity
of :class:`~solvers.sqp.transcription.QpTranscription` and returns the primal step and the
row multipliers ``y`` in OSQP's convention (``P d + q + A^T y = 0``); the contract is
:mod:`solvers.sqp.backends.base`. Each entry of :data:`BACKENDS` declares the SQP options
the backend reads (the SQP passes and records only those) and the Hessians it takes (the
SQP refuses the others before any run). Any other name is a ``qpsolvers`` solver
(:mod:`solvers.sqp.backends.qpsolvers_backend`). Backend modules are imported only when
their backend is made.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from formulations.errors import ConfigError, did_you_mean
from solvers.sqp.backends.base import QpBackend, QpResult

__all__ = ["BACKENDS", "QpBackend", "QpResult", "backend_entry", "make_backend"]

HESSIANS = ("exact", "gauss-newton")


@dataclass(frozen=True)
class BackendEntry:
    """Where a backend lives (``factory``: ``module:function`` taking ``rti`` and the
    options it ``reads``, returning the backend), the SQP options it reads, the Hessians it
    takes, and whether it needs a convex QP (``needs_convex``; False: a stage-wise Riccati
    recursion, which needs only each stage's reduced input Hessian positive definite, takes
    the exact Hessian's blocks unconvexified and reports a QP where one is not with
    :attr:`~solvers.sqp.backends.base.QpResult.not_definite`), and whether its set-up reads
    the values of the first QP (``reads_first_qp``: OSQP's equilibration; the SQP then sets
    it up again at its first solve's state)."""

    factory: str
    reads: tuple[str, ...] = ()
    hessians: tuple[str, ...] = HESSIANS
    needs_convex: bool = True
    reads_first_qp: bool = False

    def make(self, rti: bool, options: Mapping[str, Any]) -> QpBackend:
        module, function = self.factory.split(":")
        made: QpBackend = getattr(importlib.import_module(module), function)(
            rti=rti, **{k: options[k] for k in self.reads if k in options}
        )
        return made


_HERE = "solvers.sqp.backends"
BACKENDS: dict[str, BackendEntry] = {
    "osqp": BackendEntry(
        f"{_HERE}.osqp_backend:for_sqp", reads=("qp_max_iter",), reads_first_qp=True
    ),
    "daqp-condensed": BackendEntry(f"{_HERE}.daqp_condensed:for_sqp"),
    "hpipm": BackendEntry(f"{_HERE}.hpipm_backend:for_sqp"),
    "riccati": BackendEntry(f"{_HERE}.riccati_backend:for_sqp", needs_convex=False),
    "qpoases": BackendEntry(f"{_HERE}.qpoases_backend:for_sqp"),
    "cvxpy": BackendEntry(f"{_HERE}.cvxpy_backend:for_sqp", hessians=("gauss-newton",)),
}
"""The backends of this repository by name (the default, ``osqp``, first)."""


def _qpsolvers_names() -> list[str]:
    import qpsolvers

    return [s for s in qpsolvers.available_solvers if s not in BACKENDS]


def describe_backends() -> list[tuple[str, str]]:
    """Every backend this machine has, the default first, with the SQP options it reads,
    the Hessians it takes and whether it needs a convex QP."""
    rows = []
    for name, entry in BACKENDS.items():
        notes = ["default" if name == "osqp" else ""]
        notes.append(f"reads {', '.join(entry.reads)}" if entry.reads else "")
        if entry.hessians != HESSIANS:
            notes.append(f"hessian {' or '.join(entry.hessians)} only")
        if not entry.needs_convex:
            notes.append("takes the exact Hessian's stage blocks unconvexified")
        rows.append((name, "; ".join(n for n in notes if n)))
    rows += [(name, "through qpsolvers") for name in _qpsolvers_names()]
    return rows


def check_backend_name(name: str) -> str:
    """``name`` if it is a QP backend this machine has, else a ConfigError listing them."""
    known = [*BACKENDS, *_qpsolvers_names()]
    if name not in known:
        hint = did_you_mean(name, known)
        raise ConfigError(f"qp_solver: unknown or not installed {name!r} "
                          f"(available: {', '.join(known)}){hint}")  # fmt: skip
    return name


def backend_entry(name: str) -> BackendEntry:
    """The entry of backend ``name`` (a qpsolvers solver: the generic one); ConfigError
    for an unknown name."""
    check_backend_name(name)
    if name in BACKENDS:
        return BACKENDS[name]
    return BackendEntry(f"{_HERE}.qpsolvers_backend:for_sqp", reads=("solver",))


def make_backend(name: str, rti: bool, options: Mapping[str, Any]) -> QpBackend:
    """Backend ``name`` for an SQP (``rti``: the real-time iteration) given the SQP's
    backend ``options`` (those the backend does not read are not passed)."""
    entry = backend_entry(name)
    return entry.make(rti, {**options, "solver": name})
