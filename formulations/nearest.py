"""The nearest point of a path to a point of the plane, as one CasADi function.

The scorer (:func:`benchmarks.harness.scores.path_distance`) evaluates it point by point and
the exported C closed loop is generated from it (``python -m benchmarks export``), so the
bracket-and-refine search below is its one definition.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from formulations.numeric import called
from formulations.paths import Path

NEAREST_NEWTON_STEPS = 12
"""Newton refinements of the nearest path point after the grid bracket."""


def nearest_function(path: Path, grid: int, newton: int = NEAREST_NEWTON_STEPS) -> ca.Function:
    """``(x, y, lo, hi) -> (distance (m), s)``: the nearest point of ``path`` to ``(x, y)``
    (m) with s in ``[lo, hi]``, made on first use per equal path, grid and newton and kept
    for the process (a run's scenario builds its path anew).

    The nearest of ``grid`` uniformly spaced s over ``[lo, hi]`` (numpy's ``linspace(0, 1,
    grid)``, the first of equal distances), then ``newton`` Newton steps on
    ``d/ds |p(s) - q|^2 / 2 = 0`` (the plain step where the curvature term is not positive),
    each clipped to ``[lo, hi]`` and kept only when it lowers the distance.
    """
    key = (path, grid, newton)
    if key not in _BUILT:
        _BUILT[key] = _build(path, grid, newton)
    return _BUILT[key]


_BUILT: dict[tuple[Path, int, int], ca.Function] = {}


def _build(path: Path, grid: int, newton: int) -> ca.Function:
    """The graph of :func:`nearest_function` (an SX function, every step unrolled)."""
    x, y, lo, hi = (ca.SX.sym(name) for name in ("x", "y", "lo", "hi"))
    geometry = called(path.geometry)

    def dist2(s: ca.SX) -> ca.SX:
        p = geometry(s)[0]
        return (p[0] - x) ** 2 + (p[1] - y) ** 2

    s, best = lo, dist2(lo)  # the grid's first point, frac = 0
    for frac in np.linspace(0.0, 1.0, grid)[1:]:
        si = lo + (hi - lo) * float(frac)
        d2 = dist2(si)
        better = d2 < best
        s, best = ca.if_else(better, si, s), ca.if_else(better, d2, best)
    for _ in range(newton):
        p, dp, ddp = geometry(s)
        diff = [p[0] - x, p[1] - y]
        grad = diff[0] * dp[0] + diff[1] * dp[1]
        curv = (dp[0] * dp[0] + dp[1] * dp[1]) + (diff[0] * ddp[0] + diff[1] * ddp[1])
        trial = ca.fmin(ca.fmax(ca.if_else(curv > 0, s - grad / curv, s), lo), hi)
        d2 = dist2(trial)
        better = d2 < best
        s, best = ca.if_else(better, trial, s), ca.if_else(better, d2, best)
    return ca.Function("path_nearest", [x, y, lo, hi], [ca.sqrt(best), s],
                       ["x", "y", "lo", "hi"], ["distance", "s"])  # fmt: skip


def distance_function(path: Path, newton: int = NEAREST_NEWTON_STEPS) -> ca.Function | None:
    """``(x, y) -> distance (m)`` from one point to ``path``: its closed form
    (:meth:`Path.nearest_exact_expr`) where it has one, else :func:`nearest_function` over
    the point's search interval (:meth:`Path.search_interval_expr`) with the path's
    ``search_grid``; None where that interval depends on the whole batch of points."""
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    exact = path.nearest_exact_expr(x, y)
    if exact is None:
        interval = path.search_interval_expr(x, y)
        if interval is None:
            return None
        exact = nearest_function(path, path.search_grid, newton)(x, y, *interval)[0]
    return ca.Function("path_distance", [x, y], [exact], ["x", "y"], ["distance"])
