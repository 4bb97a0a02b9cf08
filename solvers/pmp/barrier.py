"""The log barrier on the input box, shared by the PMP solvers and IPOPT's barrier reference,
and the PMP's barrier-weighted costs built on it (one definition for its residual, merit,
Newton step and trial point).

The PMP's graphs are built from a :class:`BarrierModel`: the problem's parametric functions
(the runtime parameters ``theta`` their last input, :mod:`formulations.parameters`) with the
horizon, sizes and bounds they are built for. Problems whose scenarios differ only in
``theta`` have the same model, so the PMP's graphs (memoised per process on it) and their
compiled library are shared, and ``theta`` is passed at run time.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from formulations.problem import ParametricFunctions, Problem
from solvers.base import FloatArray


@dataclass(frozen=True)
class BarrierModel:
    """What the PMP's graphs are built from: the problem's parametric functions
    (``theta`` last), the horizon ``N`` (stages), the state and input sizes, and the input
    bounds ``lb``, ``ub`` (the input's units: N, N, N m, 1/s). Hashable: the key of the
    PMP's per-process graph memos, free of ``theta``'s values."""

    functions: ParametricFunctions
    N: int
    nx: int
    nu: int
    lb: tuple[float, ...]
    ub: tuple[float, ...]

    @property
    def n_theta(self) -> int:
        """The length of ``theta``."""
        return len(self.functions.theta_names)

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """``(lb, ub)`` as arrays (4,)."""
        return np.array(self.lb), np.array(self.ub)


def barrier_model(problem: Problem) -> BarrierModel:
    """The :class:`BarrierModel` of ``problem``."""
    return BarrierModel(problem.parametric, problem.N, problem.nx, problem.nu,
                        tuple(float(v) for v in problem.lb),
                        tuple(float(v) for v in problem.ub))  # fmt: skip


def barrier(w: ca.SX, lb: FloatArray, ub: FloatArray) -> ca.SX:
    """``b(w) = sum_j log(w_j - lb_j) + log(ub_j - w_j)`` (the paper's b_1 + b_2)."""
    return ca.sum1(ca.log(w - ca.DM(lb)) + ca.log(ca.DM(ub) - w))


def barrier_stage_cost(model: BarrierModel, x: ca.SX, w: ca.SX, sr: ca.SX, vsr: ca.SX,
                       alpha: ca.SX, gamma: ca.SX | float, theta: ca.SX) -> ca.SX:  # fmt: skip
    """The PMP's stage cost: ``alpha L1 + (1 - alpha) L2 - gamma b(w)``, the scalarised
    stage cost of :meth:`formulations.problem.Problem.stage_costs` (with the runtime
    parameters ``theta``) with the input barrier."""
    L1, L2 = model.functions.stage_costs(x, w, sr, vsr, theta)
    lb, ub = model.bounds()
    return alpha * L1 + (1 - alpha) * L2 - gamma * barrier(w, lb, ub)


def weighted_terminal_cost(model: BarrierModel, x: ca.SX, w: ca.SX, sr: ca.SX, vsr: ca.SX,
                           alpha: ca.SX, theta: ca.SX) -> ca.SX:  # fmt: skip
    """``alpha E1 + (1 - alpha) E2`` at the terminal state ``x`` (``w``: the last input;
    ``theta``: the runtime parameters)."""
    E1, E2 = model.functions.terminal_costs(x, w, sr, vsr, theta)
    return alpha * E1 + (1 - alpha) * E2
