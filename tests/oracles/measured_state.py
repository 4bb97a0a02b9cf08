"""The measured-state computations in numpy: the oracles that the CasADi definitions
(formulations/measured.py, formulations/nearest.py), which the closed loop evaluates and
the export generates as C, are tested against (tests/test_measured.py)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from formulations.paths import Path
from formulations.problem import Problem

FloatArray = NDArray[np.float64]


def wrap_heading(problem: Problem, xi: FloatArray) -> FloatArray:
    """``xi`` with ``psi`` shifted by 2 pi k so that ``psi - p_psi(s)`` is in (-pi, pi]."""
    out = np.array(xi, dtype=float)
    delta = float(problem.pose_error(out)[2])
    wrapped = delta - 2.0 * math.pi * math.ceil((delta - math.pi) / (2.0 * math.pi))
    out[2] += wrapped - delta
    return out


def logistic_alpha(problem: Problem, xi: FloatArray, beta: float,
                   A: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> float:  # fmt: skip
    """``1 / (1 + exp(-beta Er))``, ``Er = sqrt(sum A e^2)``, the heading error by remainder."""
    e = problem.pose_error(xi)
    e[2] = math.remainder(e[2], 2.0 * math.pi)
    er = float(np.sqrt(np.sum(np.asarray(A) * e**2)))
    return 1.0 / (1.0 + math.exp(-beta * er))


def nearest(path: Path, xy: FloatArray, grid: int, newton: int) -> tuple[FloatArray, FloatArray]:
    """(distance (m), s) per point of ``xy`` (M, 2): the grid bracket over the path's search
    interval, then ``newton`` Newton steps each kept only when it lowers the distance."""
    lo, hi = path.search_interval(xy)
    frac = np.linspace(0.0, 1.0, grid)
    s_grid = lo[:, None] + (hi - lo)[:, None] * frac[None, :]
    p = np.asarray(path.geometry(s_grid.reshape(1, -1))[0]).reshape(2, *s_grid.shape)
    d2 = (p[0] - xy[:, 0:1]) ** 2 + (p[1] - xy[:, 1:2]) ** 2
    best = np.argmin(d2, axis=1)
    s = s_grid[np.arange(len(xy)), best]
    dist2 = d2[np.arange(len(xy)), best]
    for _ in range(newton):
        pos, dp, ddp = (np.asarray(a).reshape(2, -1) for a in path.geometry(s.reshape(1, -1)))
        diff = pos - xy.T
        grad = np.sum(diff * dp, axis=0)
        curv = np.sum(dp * dp, axis=0) + np.sum(diff * ddp, axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            trial = np.clip(np.where(curv > 0, s - grad / curv, s), lo, hi)
        tp = np.asarray(path.geometry(trial.reshape(1, -1))[0]).reshape(2, -1)
        trial_d2 = np.sum((tp - xy.T) ** 2, axis=0)
        better = trial_d2 < dist2
        s = np.where(better, trial, s)
        dist2 = np.where(better, trial_d2, dist2)
    return np.sqrt(dist2), s
