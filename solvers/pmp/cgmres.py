"""Continuation/GMRES (C/GMRES) on the barrier PMP conditions.

Method: T. Ohtsuka, "A continuation/GMRES method for fast computation of nonlinear receding
horizon control", Automatica 40(4), 2004. Instead of iterating Newton to convergence at
every sampling instant, the input sequence is continued in time so that the optimality
residual decays, ``dF/dt = -zeta F``: one linear system ``F_U dU = -zeta dt F`` per sampling
instant, solved matrix-free by GMRES with forward-difference products
``F_U v ~ (F(U + h v) - F(U)) / h``. Here the horizon is discrete and aligned with the
sampling period, so the shift of the previous solution by one stage plays the role of the
time derivative ``F_t`` and the new measurement enters through ``F(U, x)``.

Not part of the method but needed to keep the log barrier defined: an update that would
leave the bounds is cut by the fraction-to-boundary rule. Such cuts, and GMRES solves that
do not reduce the linear residual below ``gmres_tol``, are counted as *stalls*
(``info["stalled"] = 1``); they are expected when bounds are active, because the barrier
makes ``F_U`` ill-conditioned there. The first solve (no warm start) is a full Newton
solve, as Ohtsuka initialises the continuation from an optimal solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import scipy.linalg

from solvers.base import FloatArray, SolveResult, Status
from solvers.pmp.graphs import max_interior_step
from solvers.pmp.newton import PmpNewtonSolver


def gmres(matvec: Any, b: FloatArray, k_max: int) -> tuple[FloatArray, float, int]:
    """Unrestarted GMRES from x0 = 0 with at most ``k_max`` Krylov vectors.

    Returns (x, relative residual |b - A x| / |b|, iterations).
    """
    n = b.size
    beta = float(np.linalg.norm(b))
    if beta == 0.0:
        return np.zeros(n), 0.0, 0
    V = np.zeros((k_max + 1, n))
    Hm = np.zeros((k_max + 1, k_max))
    V[0] = b / beta
    cs, sn = np.zeros(k_max), np.zeros(k_max)
    g = np.zeros(k_max + 1)
    g[0] = beta
    k = 0
    for k in range(k_max):
        w = matvec(V[k])
        for i in range(k + 1):  # modified Gram-Schmidt
            Hm[i, k] = w @ V[i]
            w = w - Hm[i, k] * V[i]
        Hm[k + 1, k] = np.linalg.norm(w)
        if Hm[k + 1, k] > 1e-14 * beta:
            V[k + 1] = w / Hm[k + 1, k]
        for i in range(k):  # apply previous Givens rotations
            Hm[i, k], Hm[i + 1, k] = (cs[i] * Hm[i, k] + sn[i] * Hm[i + 1, k],
                                      -sn[i] * Hm[i, k] + cs[i] * Hm[i + 1, k])  # fmt: skip
        r = math.hypot(Hm[k, k], Hm[k + 1, k])
        cs[k], sn[k] = (Hm[k, k] / r, Hm[k + 1, k] / r) if r > 0 else (1.0, 0.0)
        Hm[k, k], Hm[k + 1, k] = r, 0.0
        g[k + 1] = -sn[k] * g[k]
        g[k] = cs[k] * g[k]
        if abs(g[k + 1]) <= 1e-12 * beta:
            break
    m = k + 1
    R = Hm[:m, :m]
    if np.any(np.diag(R) == 0.0):
        return np.zeros(n), 1.0, m
    y = scipy.linalg.solve_triangular(R, g[:m])
    return V[:m].T @ y, abs(float(g[m])) / beta, m


@dataclass
class PmpCgmresSolver(PmpNewtonSolver):
    """C/GMRES on the barrier PMP residual (see module docstring).

    Parameters
    ----------
    zeta_dt : float
        ``zeta * dt``: the fraction of the residual removed per sampling instant.
    k_max : int
        Krylov vectors per instant (one residual evaluation each).
    fd_step : float
        Forward-difference step, as a fraction of each input's range.
    gmres_tol : float
        Relative linear residual above which the instant counts as a stall.
    """

    option_units: ClassVar[dict[str, str]] = {
        "zeta_dt": "fraction of the residual per sampling instant",
        "k_max": "Krylov vectors per instant",
        "fd_step": "fraction of each input's range",
        "gmres_tol": "dimensionless",
    }
    """Each option's unit (solvers.describe)."""
    python_functions: ClassVar[bool] = True
    """The residual, merit and states functions are evaluated here."""

    zeta_dt: float = 1.0
    k_max: int = 10
    fd_step: float = 1e-8
    gmres_tol: float = 1e-2
    name: str = "pmp-cgmres"

    def settings(self) -> dict[str, Any]:
        return {
            **super().settings(), "method": "C/GMRES", "zeta_dt": self.zeta_dt,
            "k_max": self.k_max, "fd_step": self.fd_step, "gmres_tol": self.gmres_tol,
        }  # fmt: skip

    def _F(self, xi0: FloatArray, u: FloatArray, alpha: float) -> FloatArray:
        return self._residual(xi0, u, alpha, self.gamma, self._theta)[0].copy()

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        if warm_start is None or not shift:  # no time step to continue over: full Newton
            return super().solve(xi0, alpha, warm_start, shift)
        if self._problem is None:
            raise RuntimeError("PmpCgmresSolver.solve called before setup")
        xi0 = np.asarray(xi0, dtype=float)
        u = self.initial_guess(xi0, warm_start).ravel()
        width = self._width
        F0 = self._F(xi0, u, alpha)
        if not np.all(np.isfinite(F0)):
            return self._result(xi0, u, math.nan, Status.NUMERICAL_ERROR, "non-finite residual",
                                0, {})  # fmt: skip
        h = self.fd_step

        def matvec(v: FloatArray) -> FloatArray:  # scaled: D F_U D v
            return (self._F(xi0, u + h * width * v, alpha) - F0) / h * width

        dv, lin_res, k = gmres(matvec, -self.zeta_dt * F0 * width, self.k_max)
        d = dv * width
        t = max_interior_step(u, d, self._lb, self._ub)
        u_new = u + t * d
        F1 = self._F(xi0, u_new, alpha)
        finite = bool(np.all(np.isfinite(F1)) and np.all(np.isfinite(lin_res)))
        stalled = t < 1.0 or not lin_res <= self.gmres_tol
        phi = float(self._merit(xi0, u_new, alpha, self.gamma, self._theta)[0][0])
        info = {"stalled": float(stalled), "step_fraction": t, "gmres_residual": lin_res,
                "residual_before": self.residual_norm(F0, phi),
                "residual": self.residual_norm(F1, phi)}  # fmt: skip
        status = Status.SUCCESS if finite else Status.NUMERICAL_ERROR
        message = "stalled" if stalled else "continued"
        return self._result(xi0, u_new, phi, status, message, k, info)
