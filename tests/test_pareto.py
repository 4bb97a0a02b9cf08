"""Pareto fronts by the weighted sum: non-dominated, monotone in alpha, the same for every
solver; and the same-instant warm start (``shift=False``) that the sweep relies on."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.studies.pareto import alpha_grid, monotonicity_breaks, non_dominated, pareto_front
from formulations.errors import ConfigError
from formulations.problem import Problem
from solvers.registry import make_solver
from tests.conftest import initial_state, seeded_states
from tests.tolerances import PARETO_SAME_FRONT_REL, SAME_MINIMUM_COST_REL


def test_non_dominated_by_definition() -> None:
    j1 = np.array([1.0, 2.0, 3.0, 2.5, 2.0, np.nan])
    j2 = np.array([5.0, 3.0, 1.0, 3.5, 3.0, 0.0])
    # (2.5, 3.5) is dominated by (2, 3); the two equal points do not dominate each other;
    # NaN never counts
    assert non_dominated(j1, j2).tolist() == [True, True, True, False, True, False]


def test_alpha_grid_is_logit_spaced_and_checked() -> None:
    grid = alpha_grid(5, 0.01, 0.99)
    assert grid[0] == pytest.approx(0.01) and grid[-1] == pytest.approx(0.99)
    assert grid[2] == pytest.approx(0.5)
    logit = np.log(grid / (1 - grid))
    assert np.allclose(np.diff(logit), np.diff(logit)[0])
    with pytest.raises(ConfigError, match="points"):
        alpha_grid(1)
    with pytest.raises(ConfigError, match="alpha range"):
        alpha_grid(5, 0.5, 0.2)


@pytest.fixture(scope="module")
def fronts(paper: Problem) -> dict[str, object]:
    xi0 = initial_state(paper)
    grid = alpha_grid(9)
    return {name: pareto_front(paper, make_solver(name, paper), xi0, grid)
            for name in ("ipopt", "pmp", "sqp")}  # fmt: skip


@pytest.mark.parametrize("name", ["ipopt", "pmp", "sqp"])
def test_front_is_non_dominated_and_monotone(fronts: dict[str, object], name: str) -> None:
    front = fronts[name]
    assert (front.status == "success").all()  # type: ignore[attr-defined]
    assert front.non_dominated.all()  # type: ignore[attr-defined]
    assert monotonicity_breaks(front) == 0  # type: ignore[arg-type]
    # J1 falls and J2 rises along the sweep by a wide margin, not by round-off
    assert front.J1.iloc[0] > 2 * front.J1.iloc[-1]  # type: ignore[attr-defined]
    assert front.J2.iloc[-1] > 2 * front.J2.iloc[0]  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", ["pmp", "sqp"])
def test_solvers_trace_the_same_front(fronts: dict[str, object], name: str) -> None:
    ref, ours = fronts["ipopt"], fronts[name]
    for col in ("J1", "J2"):
        rel = np.abs(ours[col].to_numpy() - ref[col].to_numpy()) / ref[col].to_numpy()  # type: ignore[index]
        assert rel.max() <= PARETO_SAME_FRONT_REL, (col, rel.max())


def test_monotonicity_breaks_counts_a_local_minimum(fronts: dict[str, object]) -> None:
    front = fronts["ipopt"].copy()  # type: ignore[attr-defined]
    front.loc[4, "J1"] = front.J1.iloc[2] * 1.1  # J1 rising with alpha: a local minimum
    assert monotonicity_breaks(front) >= 1


@pytest.mark.parametrize("name", ["ipopt", "pmp", "sqp"])
def test_same_instant_warm_start_is_not_shifted(paper: Problem, name: str) -> None:
    """Re-solving at the same state and alpha from the solution itself (shift=False) lands
    on the same minimum at once; a shifted start from it would need several iterations."""
    solver = make_solver(name, paper)
    for xi in seeded_states(3, seed=7):
        xi = paper.wrap_heading(xi)
        first = solver.solve(xi, 0.5)
        again = solver.solve(xi, 0.5, first, shift=False)
        shifted = solver.solve(xi, 0.5, first)
        assert again.status.ok
        c1, c2 = paper.evaluate(xi, first.x, 0.5)[0], paper.evaluate(xi, again.x, 0.5)[0]
        assert abs(c2 - c1) <= SAME_MINIMUM_COST_REL * c1
        assert again.nit < shifted.nit, (again.nit, shifted.nit)
