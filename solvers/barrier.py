"""The log barrier on the input box, shared by the PMP solvers and IPOPT's barrier reference,
and the PMP's barrier-weighted costs built on it (one definition for its residual, merit,
Newton step and trial point)."""

from __future__ import annotations

import casadi as ca

from formulations.problem import Problem
from solvers.base import FloatArray


def barrier(w: ca.SX, lb: FloatArray, ub: FloatArray) -> ca.SX:
    """``b(w) = sum_j log(w_j - lb_j) + log(ub_j - w_j)`` (the paper's b_1 + b_2)."""
    return ca.sum1(ca.log(w - ca.DM(lb)) + ca.log(ca.DM(ub) - w))


def barrier_stage_cost(problem: Problem, x: ca.SX, w: ca.SX, sr: ca.SX, vsr: ca.SX,
                       alpha: ca.SX, gamma: ca.SX | float) -> ca.SX:  # fmt: skip
    """The PMP's stage cost: ``alpha L1 + (1 - alpha) L2 - gamma b(w)``, the scalarised
    stage cost of :meth:`formulations.problem.Problem.stage_costs` with the input barrier."""
    L1, L2 = problem.stage_costs(x, w, sr, vsr)
    return alpha * L1 + (1 - alpha) * L2 - gamma * barrier(w, problem.lb, problem.ub)


def weighted_terminal_cost(problem: Problem, x: ca.SX, w: ca.SX, sr: ca.SX, vsr: ca.SX,
                           alpha: ca.SX) -> ca.SX:  # fmt: skip
    """``alpha E1 + (1 - alpha) E2`` at the terminal state ``x`` (``w``: the last input)."""
    E1, E2 = problem.terminal_costs(x, w, sr, vsr)
    return alpha * E1 + (1 - alpha) * E2
