"""Initial guesses shared by every solver (the cold start and the one-stage shift), and the
box clean-up of returned inputs."""

from __future__ import annotations

import math

import numpy as np

from formulations.problem import Problem
from solvers.base import FloatArray, SolveResult


def cold_start(problem: Problem, xi0: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Euler rollout of ``w = [0, 0, 0, v_sr(s0)]``: (states (N+1, 7), inputs (N, 4))."""
    _, vsr = problem.speed_reference(float(xi0[6]))
    w = np.zeros((problem.N, problem.nu))
    w[:, -1] = np.clip(float(vsr[0]), problem.lb[-1], problem.ub[-1])
    return problem.rollout(np.asarray(xi0, float), w), w


def shift(
    problem: Problem, previous: SolveResult, xi0: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The previous solution advanced by one stage, last input repeated.

    The new last state is the Euler step of the old last state under the repeated input;
    the first state is replaced by the measurement ``xi0``. Headings are shifted by the
    multiple of 2 pi that the measurement's re-wrapping introduced.
    """
    inputs = shifted_inputs(previous)
    last = problem.euler_step(previous.states[-1], previous.x[-1])
    states = np.vstack([previous.states[1:], last[None, :]])
    turn = 2.0 * math.pi * round((float(xi0[2]) - states[0, 2]) / (2.0 * math.pi))
    states[:, 2] += turn
    states[0] = xi0
    return states, inputs


def shifted_inputs(previous: SolveResult) -> FloatArray:
    """The previous input sequence advanced by one stage, last input repeated (N, 4)."""
    return np.concatenate((previous.x[1:], previous.x[-1:]))


def initial_inputs(warm_start: SolveResult, shift_stage: bool = True) -> FloatArray:
    """The inputs of :func:`initial_trajectory` alone (no state rollout: single-shooting
    solvers need no more)."""
    return shifted_inputs(warm_start) if shift_stage else np.array(warm_start.x, dtype=float)


def initial_trajectory(
    problem: Problem, xi0: FloatArray, warm_start: SolveResult | None, shift_stage: bool = True
) -> tuple[FloatArray, FloatArray]:
    """The starting (states (N+1, 7), inputs (N, 4)) of a solve.

    No warm start: :func:`cold_start`. ``shift_stage`` True (the closed loop): the previous
    sampling instant's solution advanced by one stage (:func:`shift`). False (continuation
    at the same instant, e.g. a sweep over alpha): the warm start as it is, first state
    replaced by ``xi0``.
    """
    if warm_start is None:
        return cold_start(problem, xi0)
    if shift_stage:
        return shift(problem, warm_start, xi0)
    states = np.array(warm_start.states, dtype=float)
    states[0] = xi0
    return states, np.array(warm_start.x, dtype=float)


def strictly_inside(problem: Problem, inputs: FloatArray, fraction: float = 1e-3) -> FloatArray:
    """Inputs moved into the bounds by at least ``fraction`` of each input's range."""
    margin = fraction * (problem.ub - problem.lb)
    # np.clip's result, without its Python-level dispatch (a real-time solver calls this
    # every step)
    return np.minimum(np.maximum(inputs, problem.lb + margin), problem.ub - margin)


BOX_TOL = 1e-6
"""Box excess (fraction of each input's range) that counts as a solver's round-off and is
clipped, so that the scorer does not count it as a violation (inexact QP solutions and
FATROP's bound relaxation: docs/solvers.md, "The SQP's settings")."""


def within_bounds(problem: Problem, inputs: FloatArray) -> FloatArray:
    """``inputs`` (N, 4) clipped to the bounds when no input lies outside them by more than
    :data:`BOX_TOL` of its range (round-off); otherwise unchanged, so that a real
    violation stays visible to the scorer."""
    below, above = problem.lb - inputs, inputs - problem.ub
    if not (below.max() > 0.0 or above.max() > 0.0):  # inside: the common case, no copy
        return inputs
    outside = np.maximum(below, above) / (problem.ub - problem.lb)
    if np.max(outside) <= BOX_TOL:
        return np.clip(inputs, problem.lb, problem.ub)
    return inputs
