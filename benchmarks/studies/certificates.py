"""Optimality certificates of the open-loop problem in its bound-constrained form.

With the states eliminated (the Euler rollout of :attr:`Problem.objectives`), the problem
is ``min_U f(U) = alpha J1 + (1 - alpha) J2`` subject to ``lb <= w_k <= ub`` only. A point
``U`` is certified a strict local minimum when

- **first order (KKT)**: the projected gradient vanishes. Measured in range-scaled
  units, relative to the cost: ``max_i |P_i(g)| (ub_i - lb_i) / max(1, |f|)`` where
  ``P_i(g) = g_i`` on a free input, ``min(g_i, 0)`` at a lower bound and ``max(g_i, 0)``
  at an upper bound (the bound multipliers are ``g_i`` and ``-g_i``: they must not be
  negative);
- **second order**: the Hessian reduced to the inputs that are not strongly active (at a
  bound with a positive multiplier), in range-scaled units, is positive definite. Weakly
  active inputs are kept in the reduced set: a stronger condition than needed.

Derivatives are exact (CasADi AD of the problem's own functions); :meth:`Certifier.polish`
refines a solver's answer by Newton steps on the free inputs with the active set fixed
(a projected Newton method), which takes IPOPT's 1e-10 answers to round-off.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import casadi as ca
import numpy as np

from formulations.problem import Problem
from solvers.base import FloatArray

ACTIVE_FRAC = 1e-7
"""An input within this fraction of its range from a bound counts as at the bound."""
KKT_TOL = 1e-9
"""Largest scaled projected gradient of a certified minimum, relative to the cost. Polishing
reaches the gradient's round-off floor, about machine epsilon times the scaled reduced
Hessian's largest eigenvalue over the cost (the floor grows with that ratio, the largest
on the supply ship; docs/adding-a-solver.md gives the shipped set's); IPOPT at tol 1e-10
alone leaves up to ~1e-8."""
CURVATURE_REL = 1e-12
"""Smallest eigenvalue of the scaled reduced Hessian that counts as positive, relative to
its largest (the AD Hessian is exact to ~1e-15 of its norm)."""
MULTIPLIER_FLOOR = 1e-12
"""A bound multiplier (scaled, relative to the cost) below this counts as weakly active."""


@dataclass(frozen=True)
class Certificate:
    """The certificate of one point (numbers as stored in the certified set).

    Attributes
    ----------
    cost, J1, J2 : float
        ``alpha J1 + (1 - alpha) J2`` and both objectives on the Euler rollout.
    kkt_residual : float
        Scaled projected gradient (see module docstring); dimensionless.
    active_lower, active_upper : list of int
        Stage-major flat indices ``nu k + j`` (nu inputs a stage) of the inputs at their
        lower / upper bound.
    multiplier_min : float or None
        Smallest bound multiplier on the active set, scaled by the range, relative to the
        cost (None: no active bound); > 0 is strict complementarity.
    reduced_min_eig, reduced_max_eig : float
        Extreme eigenvalues of the range-scaled reduced Hessian (cost units).
    second_order : bool
        ``reduced_min_eig > CURVATURE_REL * reduced_max_eig``.
    """

    cost: float
    J1: float
    J2: float
    kkt_residual: float
    active_lower: list[int]
    active_upper: list[int]
    multiplier_min: float | None
    reduced_min_eig: float
    reduced_max_eig: float
    second_order: bool

    @property
    def active(self) -> int:
        """Number of inputs at a bound."""
        return len(self.active_lower) + len(self.active_upper)

    def holds(self) -> bool:
        """First- and second-order conditions within :data:`KKT_TOL`."""
        return self.kkt_residual <= KKT_TOL and self.second_order

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


class Certifier:
    """Exact derivatives of one problem's bound-constrained form and what rests on them."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        xi0 = ca.SX.sym("xi0", problem.nx)
        U = ca.SX.sym("U", problem.nu, problem.N)
        alpha = ca.SX.sym("alpha")
        j1, j2 = problem.objectives(xi0, U)
        f = alpha * j1 + (1 - alpha) * j2
        H, g = ca.hessian(f, ca.vec(U))  # vec is column-major: index nu k + j, stage-major
        self._fgh = ca.Function("certify_fgh", [xi0, U, alpha], [f, g, H])
        self._fg = ca.Function("certify_fg", [xi0, U, alpha], [f, g])
        self.lb = np.tile(problem.lb, problem.N)
        self.ub = np.tile(problem.ub, problem.N)
        self.width = self.ub - self.lb

    def value_gradient(self, xi0: FloatArray, U: FloatArray, alpha: float
                       ) -> tuple[float, FloatArray]:  # fmt: skip
        """(f, gradient (nu N,)) at ``U`` (N, nu)."""
        f, g = self._fg(np.asarray(xi0, float), np.asarray(U, float).T, alpha)
        return float(f), np.asarray(g).ravel()

    def derivatives(self, xi0: FloatArray, U: FloatArray, alpha: float
                    ) -> tuple[float, FloatArray, FloatArray]:  # fmt: skip
        """(f, gradient (nu N,), Hessian (nu N, nu N)) at ``U`` (N, nu), stage-major."""
        f, g, H = self._fgh(np.asarray(xi0, float), np.asarray(U, float).T, alpha)
        return float(f), np.asarray(g).ravel(), np.asarray(H)

    def _sides(self, u: FloatArray) -> tuple[np.ndarray, np.ndarray]:
        tol = ACTIVE_FRAC * self.width
        return u <= self.lb + tol, u >= self.ub - tol

    def polish(self, xi0: FloatArray, U: FloatArray, alpha: float, max_iter: int = 30
               ) -> FloatArray:  # fmt: skip
        """Projected Newton from ``U`` (N, nu): inputs at a bound with a multiplier of the
        right sign are fixed there, Newton on the others (a step that would leave the box
        is cut at the boundary, which makes that input active), Armijo backtracking on f.
        Returns the refined inputs (``U`` clipped onto the box if no step helps)."""
        u = np.clip(np.asarray(U, float).ravel(), self.lb, self.ub)
        D = self.width
        for _ in range(max_iter):
            f, g, H = self.derivatives(xi0, u.reshape(U.shape), alpha)
            lo, hi = self._sides(u)
            fixed = (lo & (g > 0)) | (hi & (g < 0))
            u = np.where(fixed & lo, self.lb, np.where(fixed & hi, self.ub, u))
            free = ~fixed
            Hs = (H * D[:, None] * D[None, :])[np.ix_(free, free)]
            gs = (g * D)[free]
            try:
                factor = np.linalg.cholesky(0.5 * (Hs + Hs.T))
            except np.linalg.LinAlgError:
                break  # not convex on the free inputs: no Newton step to trust
            ds = -np.linalg.solve(factor.T, np.linalg.solve(factor, gs))
            d = np.zeros_like(u)
            d[free] = ds * D[free]
            if np.max(np.abs(ds)) < 1e-15:
                break
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(
                    d > 0, (self.ub - u) / d, np.where(d < 0, (self.lb - u) / d, np.inf)
                )
            t = float(min(1.0, np.min(room)))
            slope = float(g @ d)
            tiny = 10 * np.finfo(float).eps * max(1.0, abs(f))
            for _ in range(40):
                trial = np.clip(u + t * d, self.lb, self.ub)
                f_trial, _ = self.value_gradient(xi0, trial.reshape(U.shape), alpha)
                if f_trial <= f + 1e-4 * t * slope or f_trial <= f + tiny:
                    break
                t *= 0.5
            else:
                break
            if not f_trial <= f + tiny:
                break
            u = trial
        out: FloatArray = u.reshape(U.shape)
        return out

    def certify(self, xi0: FloatArray, U: FloatArray, alpha: float) -> Certificate:
        """The :class:`Certificate` of ``U`` (N, nu) at the state ``xi0`` and weight ``alpha``."""
        u = np.asarray(U, float).ravel()
        f, g, H = self.derivatives(xi0, U, alpha)
        _, j1, j2 = self.problem.evaluate(xi0, U, alpha)
        lo, hi = self._sides(u)
        scale = max(1.0, abs(f))
        projected = np.where(lo, np.minimum(g, 0.0), np.where(hi, np.maximum(g, 0.0), g))
        kkt = float(np.max(np.abs(projected) * self.width)) / scale
        multipliers = np.abs(g) * self.width / scale
        strong = (lo & (g > 0) | hi & (g < 0)) & (multipliers > MULTIPLIER_FLOOR)
        active = lo | hi
        keep = ~strong
        D = self.width
        Hs = (H * D[:, None] * D[None, :])[np.ix_(keep, keep)]
        eig = np.linalg.eigvalsh(0.5 * (Hs + Hs.T)) if keep.any() else np.array([math.inf])
        lam_min, lam_max = float(eig[0]), float(eig[-1])
        return Certificate(
            cost=f, J1=j1, J2=j2, kkt_residual=kkt,
            active_lower=[int(i) for i in np.flatnonzero(lo)],
            active_upper=[int(i) for i in np.flatnonzero(hi)],
            multiplier_min=float(np.min(multipliers[active])) if active.any() else None,
            reduced_min_eig=lam_min, reduced_max_eig=lam_max,
            second_order=bool(lam_min > CURVATURE_REL * abs(lam_max)),
        )  # fmt: skip
