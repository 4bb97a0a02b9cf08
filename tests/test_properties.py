"""Property-based tests (hypothesis): costs, the manifold, the scorer, the TOML loader."""

from __future__ import annotations

import casadi as ca
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from benchmarks.harness.scores import path_distance
from formulations.errors import ConfigError
from formulations.manifold import desired_path_speed, feedforward_thrust, manifold_state
from formulations.problem import Problem
from formulations.scenario import Scenario, scenario_from_mapping

finite = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False)
PROFILE = settings(max_examples=60, deadline=None,
                   suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip


@PROFILE
@given(xi=st.lists(finite, min_size=7, max_size=7), w=st.lists(finite, min_size=4, max_size=4),
       sr=st.floats(0, 30), vsr=st.floats(0, 2))  # fmt: skip
def test_costs_are_non_negative(paper_ff: Problem, xi: list[float], w: list[float], sr: float,
                                vsr: float) -> None:  # fmt: skip
    for f in (paper_ff.stage_costs, paper_ff.terminal_costs):
        for value in f(np.array(xi), np.array(w), sr, vsr):
            assert float(value) >= 0.0


@PROFILE
@given(s=st.floats(0, 25), sdot=st.floats(0.05, 2.0))
def test_objectives_vanish_on_the_manifold(paper_ff: Problem, s: float, sdot: float) -> None:
    """On the manifold at path speed sdot with the feed-forward input: the state errors of
    L1 and E1 are zero, so L1 is just R1[v_s] (sdot - v_sr(s))^2; at sdot = v_sr(s) both
    objectives vanish (L2 with its reference point at s)."""
    sc = paper_ff.spec

    def on_manifold(speed: float) -> tuple[np.ndarray, np.ndarray]:
        xi = np.asarray(ca.evalf(manifold_state(sc.path, ca.DM(s), ca.DM(speed)))).ravel()
        tau = ca.evalf(feedforward_thrust(sc.vehicle, sc.path, ca.DM(s), ca.DM(speed)))
        return xi, np.concatenate([np.asarray(tau).ravel(), [speed]])

    vsr = float(ca.evalf(desired_path_speed(sc.path, ca.DM(s), sc.surge_ref)))
    xi, w = on_manifold(sdot)
    l1, _ = paper_ff.stage_costs(xi, w, s, vsr)
    e1, _ = paper_ff.terminal_costs(xi, w, s, vsr)
    assert abs(float(l1) - sc.cost_weights.R1[3] * (sdot - vsr) ** 2) <= 1e-9
    assert float(e1) <= 1e-18
    xi, w = on_manifold(vsr)
    l1, l2 = paper_ff.stage_costs(xi, w, s, vsr)
    e1, e2 = paper_ff.terminal_costs(xi, w, s, vsr)
    assert max(float(l1), float(l2), float(e1), float(e2)) <= 1e-12


@PROFILE
@given(x=st.floats(-2, 20), y=st.floats(-4, 4),
       samples=st.lists(st.floats(0, 25), min_size=1, max_size=30))  # fmt: skip
def test_scorer_distance_is_never_above_any_sampled_path_point(
    x: float, y: float, samples: list[float]
) -> None:
    path = Scenario().path
    dist, _ = path_distance(path, np.array([[x, y]]))
    pts = np.asarray(path.geometry(ca.DM(samples).T)[0])
    assert dist[0] <= float(np.min(np.hypot(pts[0] - x, pts[1] - y))) + 1e-12


toml_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True)
    | st.text(max_size=8),
    lambda children: st.lists(children, max_size=8) | st.dictionaries(st.text(max_size=8),
                                                                       children, max_size=5),
    max_leaves=20,
)  # fmt: skip
keys = st.sampled_from(["name", "base", "input_penalty", "dt", "horizon", "duration_s",
                        "surge_ref", "initial_state", "plant_substeps", "path", "vehicle",
                        "plant_vehicle", "cost_weights", "weights", "bounds",
                        "other"])  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(doc=st.dictionaries(keys, toml_values, max_size=6))
def test_any_document_is_a_scenario_or_a_config_error(doc: dict[str, object]) -> None:
    try:
        scenario = scenario_from_mapping(doc)
    except ConfigError as exc:
        assert "\n" not in str(exc)
    else:
        assert isinstance(scenario, Scenario)


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(text=st.text(alphabet=st.characters(codec="utf-8"), max_size=200) | st.sampled_from([
    "[path]\nkind = 3\n", "initial_state = 'x'\n", "horizon = 1e400\n",
    "[vehicle]\nm = -1e308\n", "dt = inf\n", "[cost_weights]\nQ1 = [[1]]\n",
]))  # fmt: skip
def test_any_toml_text_loads_or_fails_in_one_line(tmp_path_factory: object, text: str) -> None:
    from formulations.scenario import load_scenario

    folder = tmp_path_factory.mktemp("fuzz")  # type: ignore[attr-defined]
    file = folder / "doc.toml"
    file.write_text(text, encoding="utf-8")
    try:
        load_scenario(str(file))
    except ConfigError as exc:
        assert "\n" not in str(exc)
