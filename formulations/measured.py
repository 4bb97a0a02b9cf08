"""What the controller computes from the measured state before a step, as CasADi functions
of the problem's ``eta_error`` (``xi -> [x - p_x(s), y - p_y(s), psi - p_psi(s)]``): the
heading re-wrap and the logistic weight of paper eq. (18). The Python closed loop evaluates
them (:meth:`formulations.problem.Problem.wrap_heading`,
:class:`formulations.weights.LogisticWeight`) and the exported C is generated from them
(``python -m benchmarks export``): their one definition.
"""

from __future__ import annotations

import math

import casadi as ca

from formulations.numeric import called

TWO_PI = 2.0 * math.pi


def wrap_heading_function(eta_error: ca.Function) -> ca.Function:
    """``xi -> xi`` with ``psi`` (rad) shifted by 2 pi k so that ``psi - p_psi(s)`` lies in
    (-pi, pi]; every other entry unchanged."""
    xi = ca.SX.sym("xi", eta_error.size1_in(0))
    delta = called(eta_error)(xi)[2]
    wrapped = delta - TWO_PI * ca.ceil((delta - math.pi) / TWO_PI)
    out = ca.vertcat(xi[:2], xi[2] + (wrapped - delta), xi[3:])
    return ca.Function("wrap_heading", [xi], [out], ["xi"], ["xi_wrapped"])


def logistic_weight_function(eta_error: ca.Function, A: tuple[float, float, float]
                             ) -> ca.Function:  # fmt: skip
    """``(xi, beta) -> alpha = 1 / (1 + exp(-beta Er))``, the weight on J1, with the
    path-convergence indicator ``Er = sqrt(sum_i A_i e_i^2)`` of ``e = eta_error(xi)`` (m,
    m, rad; the heading difference wrapped to [-pi, pi] by IEEE remainder)."""
    xi, beta = ca.SX.sym("xi", eta_error.size1_in(0)), ca.SX.sym("beta")
    e = called(eta_error)(xi)
    e_psi = ca.remainder(e[2], TWO_PI)
    er = ca.sqrt((A[0] * (e[0] * e[0]) + A[1] * (e[1] * e[1])) + A[2] * (e_psi * e_psi))
    alpha = 1.0 / (1.0 + ca.exp(-beta * er))
    return ca.Function("logistic_weight", [xi, beta], [alpha], ["xi", "beta"], ["alpha"])
