"""The closed loop with IPOPT on the paper's scenarios (the paper's behaviour, pinned down)."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.policies.spec import logistic
from tests.tolerances import (
    ABSOLUTE_SURGE_MAX,
    ALPHA_FINAL_MAX,
    CONVERGENCE_DEADLINE_S,
    FF_SURGE_TOL,
)


@pytest.fixture(scope="module")
def paper_run() -> tuple[dict, object, object]:
    return run_case(CaseConfig(solver="ipopt", policy=logistic(1.0), scenario="paper"))


@pytest.fixture(scope="module")
def ff_run() -> tuple[dict, object, object]:
    return run_case(CaseConfig(solver="ipopt", policy=logistic(1.0), scenario="paper-ff"))


def test_paper_converges_and_stays(paper_run: tuple) -> None:
    summary, steps, _ = paper_run
    assert summary["steps"] == 200
    assert summary["convergence_time_s"] is not None
    assert summary["convergence_time_s"] <= CONVERGENCE_DEADLINE_S
    late = steps[steps.t >= CONVERGENCE_DEADLINE_S - 1e-9]
    assert np.all(late.path_error < 0.05)
    assert summary["violations"] == 0
    assert summary["failures"] == 0
    assert summary["status"] == "ok"
    assert summary["alpha_final"] < ALPHA_FINAL_MAX


def test_paper_reproduces_the_surge_bias(paper_run: tuple) -> None:
    """The printed cost (w_ref = 0) outbids 1 m/s: the surge settles well below it."""
    assert paper_run[0]["speed_mean"] < ABSOLUTE_SURGE_MAX


def test_paper_ff_tracks_the_desired_surge(ff_run: tuple) -> None:
    summary = ff_run[0]
    assert abs(summary["speed_mean"] - 1.0) < FF_SURGE_TOL
    assert summary["convergence_time_s"] <= CONVERGENCE_DEADLINE_S
    assert summary["failures"] == 0


def test_scores_come_from_the_plant(paper_run: tuple) -> None:
    """The logged path error is recomputed from plant (x, y), independent of the controller's s."""
    _, steps, log = paper_run
    from benchmarks.harness.scores import path_distance
    from formulations.paths import Sinusoid

    dist, s_near = path_distance(Sinusoid(), log.states[:, :2])
    assert np.allclose(steps.path_error, dist)
    # the controller's virtual target s is not the nearest point (it lags or leads it)
    assert np.max(np.abs(s_near - log.states[:, 6])) > 1e-3


def test_inputs_applied_are_solver_first_inputs(paper_run: tuple) -> None:
    _, steps, log = paper_run
    assert not np.any(log.fallback)
    assert steps.Fu.iloc[:-1].notna().all() and np.isnan(steps.Fu.iloc[-1])
