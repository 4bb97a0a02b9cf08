"""The problem's runtime parameters: scenarios that differ in the path's coefficients, the
vehicle's, the desired surge or the feed-forward switch share one set of parametric
functions, and each problem's functions are those with its ``theta`` bound."""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np
import pytest

from formulations.parameters import parameter_names, parameter_values
from formulations.paths import Circle, Sinusoid
from formulations.problem import FUNCTIONS, build_problem
from formulations.scenario import NAMED_SCENARIOS, Scenario
from formulations.vehicle import VehicleParams


def _own(base: str, **changes: Any) -> Scenario:
    return dataclasses.replace(NAMED_SCENARIOS[base](), **changes)


def test_theta_names_and_values_of_the_paper() -> None:
    paper = NAMED_SCENARIOS["paper"]()
    names = parameter_names(paper)
    assert names[:3] == ("path.amplitude", "path.wavenumber", "vehicle.m")
    assert names[-1] == "surge_ref" and "feedforward" not in names
    values = parameter_values(paper)
    assert values.shape == (len(names),)
    assert values[names.index("vehicle.m")] == 116.0 and values[-1] == 1.0


@pytest.mark.parametrize("other", [
    _own("paper", name="x", path=Sinusoid(amplitude=2.0, wavenumber=0.5)),
    _own("paper", vehicle=VehicleParams(m=150.0, D_u=300.0)),
    _own("paper", surge_ref=0.8),
])  # fmt: skip
def test_scenarios_that_differ_in_theta_share_the_parametric_functions(other: Scenario) -> None:
    paper = build_problem(NAMED_SCENARIOS["paper"]())
    mine = build_problem(other)
    assert mine.parametric is paper.parametric
    assert not np.array_equal(mine.theta, paper.theta)


def test_a_different_structure_has_its_own_functions() -> None:
    paper = build_problem(NAMED_SCENARIOS["paper"]())
    assert build_problem(_own("paper", horizon=12)).parametric is not paper.parametric
    # the input penalty is structural: the absolute one folds the feed-forward terms away
    assert build_problem(NAMED_SCENARIOS["paper-ff"]()).parametric is not paper.parametric
    circle = build_problem(_own("paper-ff", path=Circle(radius=5.0)))
    assert circle.parametric is build_problem(NAMED_SCENARIOS["circle-centre"]()).parametric
    assert circle.parametric is not paper.parametric


@pytest.mark.parametrize("name", ["paper", "paper-ff", "line", "circle-centre", "figure-eight",
                                  "spline", "current-ofs"])  # fmt: skip
def test_each_function_is_the_parametric_one_with_theta_bound(name: str) -> None:
    problem = build_problem(NAMED_SCENARIOS[name]())
    rng = np.random.default_rng(3)
    for fn in FUNCTIONS:
        fixed, param = getattr(problem, fn), getattr(problem.parametric, fn)
        assert param.n_in() == fixed.n_in() + 1 and param.name_in(param.n_in() - 1) == "theta"
        args = [ca.DM(rng.uniform(0.1, 1.0, fixed.sparsity_in(i).shape))
                for i in range(fixed.n_in())]  # fmt: skip
        for a, b in zip(fixed.call(args), param.call([*args, ca.DM(problem.theta)]), strict=True):
            # the same operations; where constants were folded, rounding in the last bit
            np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-14, atol=1e-14, err_msg=fn)
