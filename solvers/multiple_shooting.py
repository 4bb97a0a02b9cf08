"""The multiple-shooting NLP of the problem, in stage order, for CasADi's NLP solvers.

One transcription of :func:`formulations.problem.build_problem` that IPOPT, FATROP and
CasADi's SQP all consume (Bock and Plitt, IFAC 1984). Decision vector, stage-interleaved:
``z = [xi_0, w_0, xi_1, w_1, ..., w_{N-1}, xi_N]`` (n = 11 N + 7); parameters
``p = [xi0 (nx), alpha, theta]`` (``[xi0, alpha, j1_max, theta]`` for the J1-bounded
variant), ``theta`` the problem's runtime parameters (:mod:`formulations.parameters`);
constraints in stage order
``g = [xi_0 - xi0, xi_1 - h_d(xi_0, w_0), ..., xi_N - h_d(xi_{N-1}, w_{N-1})] = 0``
(the order FATROP's structure detection reads: stage k's path rows, then its gap).
Input bounds are simple bounds on ``z``; states are free.

The NLP is built from the problem's parametric functions (``problem.parametric``) with
``theta`` a symbol, so that scenarios that differ only in ``theta`` (paper and paper-ff, another
vehicle or sinusoid) have the very same NLP (built once per process,
:mod:`formulations.graph_memo`) and the same compiled library; the solvers pass
``problem.theta`` with every solve (:meth:`MultipleShootingNlp.parameters`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from formulations.graph_memo import per_process
from formulations.problem import ParametricFunctions, Problem
from solvers.base import FloatArray
from solvers.pmp.barrier import barrier


def pack_stagewise(states: FloatArray, inputs: FloatArray) -> FloatArray:
    """The stage-interleaved decision vector ``z = (x_0, w_0, x_1, w_1, ..., x_N)`` from
    states (N+1, nx) and inputs (N, nu)."""
    body = np.hstack([states[:-1], inputs]).ravel()
    return np.concatenate([body, states[-1]])


def unpack_stagewise(z: FloatArray, N: int, nx: int) -> tuple[FloatArray, FloatArray]:
    """(states (N+1, nx), inputs (N, nu)) from a stage-interleaved ``z``
    (:func:`pack_stagewise`)."""
    block = (z.size - nx) // N
    body = z[: N * block].reshape(N, block)
    return np.vstack([body[:, :nx], z[N * block :][None, :]]), body[:, nx:].copy()


@dataclass
class Duals:
    """Multipliers of one NLP solution: simple bounds ``lam_x`` (n,), rows ``lam_g``."""

    lam_x: FloatArray
    lam_g: FloatArray


class MultipleShootingNlp:
    """The NLP (see module docstring) with its bounds, packing and dual shift.

    Parameters
    ----------
    problem : Problem
    barrier_gamma : float or None
        If set, the objective gains the PMP solver's log barrier ``-gamma sum_k b(w_k)``.
    j1_bounded : bool
        Add the row ``J1 - j1_max <= 0`` (parameter ``j1_max`` after ``alpha``): the
        epsilon-constraint problem of lexicographic MO-MPC.
    """

    def __init__(self, problem: Problem, barrier_gamma: float | None = None,
                 j1_bounded: bool = False) -> None:  # fmt: skip
        self.problem = problem
        N, nx, nu = problem.N, problem.nx, problem.nu
        self.N, self.nx, self.nu = N, nx, nu
        self.block = nx + nu
        self.theta: FloatArray = np.asarray(problem.theta, dtype=float)
        """The runtime parameters' values, the last entries of every solve's ``p``."""
        self.j1_bounded = j1_bounded
        self.nlp: dict[str, Any] = dict(_nlp_of(
            problem.parametric, N, tuple(problem.lb), tuple(problem.ub), barrier_gamma,
            j1_bounded))  # fmt: skip
        self.n_dynamics = nx * (N + 1)
        """Rows of the initial-state and dynamics constraints (all equalities)."""
        self.ng = self.n_dynamics + int(j1_bounded)
        inf = np.full(nx, np.inf)
        self.lbz = np.concatenate([np.concatenate([-inf, problem.lb])] * N + [-inf])
        self.ubz = np.concatenate([np.concatenate([inf, problem.ub])] * N + [inf])
        self.lbg = np.r_[np.zeros(self.n_dynamics), [-np.inf] * int(j1_bounded)]
        self.ubg = np.zeros(self.ng)

    def parameters(self, xi0: FloatArray, alpha: float, j1_max: float | None = None
                   ) -> FloatArray:  # fmt: skip
        """The NLP's ``p`` of one solve: ``[xi0, alpha, theta]``, with ``j1_max`` before
        ``theta`` for the J1-bounded NLP (required there, refused otherwise)."""
        if (j1_max is not None) != self.j1_bounded:
            raise ValueError("j1_max: given exactly when the NLP is J1-bounded")
        bound = [] if j1_max is None else [float(j1_max)]
        return np.concatenate([np.asarray(xi0, dtype=float), [float(alpha)], bound, self.theta])

    def pack(self, states: FloatArray, inputs: FloatArray) -> FloatArray:
        """``z`` (n,) from states (N+1, 7) and inputs (N, 4)."""
        return pack_stagewise(states, inputs)

    def unpack(self, z: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(states (N+1, 7), inputs (N, 4)) from ``z``."""
        return unpack_stagewise(z, self.N, self.nx)

    def shift_duals(self, duals: Duals) -> Duals:
        """Multipliers advanced by one stage: the dynamics rows' with the last stage's
        repeated, the bounds' with the tail filled from the old last stage (the states are
        free, so in effect the last input's bound multipliers start at zero); a J1 row's
        multiplier is kept as it is."""
        block, nx = self.block, self.nx
        lam_x = np.concatenate([duals.lam_x[block:], duals.lam_x[-block - nx : -nx], np.zeros(nx)])
        dyn = duals.lam_g[: self.n_dynamics]
        lam_g = np.concatenate([dyn[nx:], dyn[-nx:], duals.lam_g[self.n_dynamics :]])
        return Duals(lam_x[: duals.lam_x.size], lam_g)


@per_process
def _nlp_of(parametric: ParametricFunctions, N: int, lb: tuple[float, ...],
            ub: tuple[float, ...], barrier_gamma: float | None, j1_bounded: bool
            ) -> tuple[tuple[str, ca.SX], ...]:  # fmt: skip
    """The NLP's ``x``, ``p``, ``f`` and ``g`` (module docstring) from the parametric
    functions of horizon ``N`` with input bounds ``lb``, ``ub``: a graph free of ``theta``'s
    values, shared by every scenario of the same structure."""
    nx, nu = parametric.nx, len(lb)
    X = ca.SX.sym("X", nx, N + 1)
    U = ca.SX.sym("U", nu, N)
    xi0 = ca.SX.sym("xi0", nx)
    alpha = ca.SX.sym("alpha")
    theta = ca.SX.sym("theta", len(parametric.theta_names))
    J1, J2 = parametric.horizon_costs(X, U, xi0[6], theta)
    step = parametric.step
    g = [X[:, 0] - xi0] + [X[:, k + 1] - step(X[:, k], U[:, k], theta) for k in range(N)]
    z = ca.vertcat(*[ca.vertcat(X[:, k], U[:, k]) for k in range(N)], X[:, N])
    f = alpha * J1 + (1 - alpha) * J2
    if barrier_gamma is not None:
        lower, upper = np.array(lb), np.array(ub)
        f -= barrier_gamma * sum(barrier(U[:, k], lower, upper) for k in range(N))
    params = [xi0, alpha]
    if j1_bounded:
        j1_max = ca.SX.sym("j1_max")
        params.append(j1_max)
        g.append(J1 - j1_max)
    params.append(theta)
    return (("x", z), ("p", ca.vertcat(*params)), ("f", f), ("g", ca.vertcat(*g)))
