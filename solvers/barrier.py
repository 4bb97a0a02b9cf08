"""The log barrier on the input box, shared by the PMP solvers and IPOPT's barrier reference."""

from __future__ import annotations

import casadi as ca

from solvers.base import FloatArray


def barrier(w: ca.SX, lb: FloatArray, ub: FloatArray) -> ca.SX:
    """``b(w) = sum_j log(w_j - lb_j) + log(ub_j - w_j)`` (the paper's b_1 + b_2)."""
    return ca.sum1(ca.log(w - ca.DM(lb)) + ca.log(ca.DM(ub) - w))
