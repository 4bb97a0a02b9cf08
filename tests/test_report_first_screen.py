"""The report's first screen says nothing that misleads: one step-time figure per solver
(the timing protocol's) wherever a section shows it, one p99, a tie named as a tie, the
weightings that ran for only some solvers, a title for what is measured, references only
to what the report holds, the weightings' labels glossed, plugins shown as plugins, and
each scenario's own vehicle."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.harness.suite import run_suite
from benchmarks.harness.suite_config import load_suite_config
from benchmarks.policies.kinds import POLICIES
from benchmarks.studies.conformance import CONFORMANCE_VERDICTS_CSV
from benchmarks.studies.timing import summarise
from formulations.scenario import load_scenario, scenario_from_mapping
from reports.analysis import leaderboard_points
from reports.common import prepare
from reports.leaderboard import leaderboard, solver_answer
from reports.realtime import realtime_limitations
from reports.render import TITLE, render_report
from reports.sections.timing import apply_protocol, protocol_table
from reports.speed_tables import peer_findings, peer_table, speed_target_table
from reports.study_description import (
    describe_vehicle,
    problem_brief,
    weighting_glosses,
    what_was_compared,
)
from reports.tables import limitations, policy_tables, untimed_runs
from tests.test_plugins_newcomer import plugin

# (label, solver as given, peer, reference, family): the reference, a peer, two of ours
SOLVERS = [("slow-ip", "slow-ip", True, True, "interior-point"),
           ("fast-ip", "fast-ip", True, False, "interior-point"),
           ("pontryagin", "pontryagin", False, False, "barrier-pmp"),
           ("wrapper", "mine.py:Wrapper", False, False, "barrier-pmp")]  # fmt: skip
CASES = [("fixed", 0.5, math.nan), ("logistic", math.nan, 1.0), ("logistic", math.nan, 10.0)]
# per solver and case, the step times (ms) of the protocol's two passes
PASSES = {"slow-ip": [(3.0, 3.2), (3.1, 3.3), (3.4, 3.0)],
          "fast-ip": [(0.0, 3.0), (1.0, 2.0), (1.2, 2.2)],
          "pontryagin": [(0.40, 0.44), (0.42, 0.40), (0.41, 0.43)],
          "wrapper": [(0.41, 0.45), (0.43, 0.41), (0.42, 0.44)]}  # fmt: skip


def study(root: Path, passes: dict[str, list[tuple[float, float]]] | None = None
          ) -> pd.DataFrame:  # fmt: skip
    """Three paper cases per solver, every closed loop the reference's (path RMS 10 mm),
    the study's own step times 1 ms, and the protocol's two passes in ``root``
    (``passes``, default :data:`PASSES`; each run's p99 twice its median, its max three
    times)."""
    passes = passes or PASSES
    rows, timed = [], []
    for label, solver, peer, ref, family in SOLVERS:
        for k, (policy, alpha, beta) in enumerate(CASES):
            key = f"{label}/{policy}({alpha if policy == 'fixed' else beta})/paper"
            rows.append({"key": key, "hash": f"h{len(rows)}", "solver": solver,
                         "solver_label": label, "scenario": "paper", "policy": policy,
                         "alpha": alpha, "beta": beta, "status": "ok", "path_rms_m": 0.010,
                         "solve_median_ms": 1.0, "iterations_median": 3, "solver_peer": peer,
                         "solver_reference": ref, "solver_family": family,
                         "solver_realtime": False})  # fmt: skip
            for n, ms in enumerate(passes[label][k]):
                timed.append({"solver_label": label, "key": key, "hash": f"h{len(rows) - 1}",
                              "pass": n, "median_ms": ms, "wall_median_ms": ms,
                              "p99_ms": 2 * ms, "max_ms": 3 * ms, "wall_max_ms": 3 * ms,
                              "first_ms": 4 * ms, "core_median_ms": ms / 2,
                              "replay_equal": True})  # fmt: skip
    t = pd.DataFrame(rows)
    t = t.assign(path_max_m=t.path_rms_m, effort=1.0, speed_rms=0.2, speed_mean=0.8,
                 failures=0, solve_p99_ms=2.0, solve_max_ms=3.0, success=True, steps=200,
                 speed_target_ms=10.0)  # fmt: skip
    pd.DataFrame(timed).to_csv(root / "timing.csv", index=False)
    (root / "timing_conditions.json").write_text('{"passes": 2, "cases": 3, "steps": 60}')
    return apply_protocol(prepare(t), root)


def test_every_section_shows_one_step_time_per_solver(tmp_path: Path) -> None:
    """fast-ip's passes give a median over passes of the pass medians of 1.6 ms, where the
    median over its runs of each run's median over passes is 1.5 ms: the leaderboard, the
    answers, the headline's points, the peers' and the speed targets' tables and the
    protocol's table all read 1.6 ms; its worst run's p99, each run's the median over the
    passes as the per-run tables give it, 3.4 ms (the median over passes of each pass's
    worst run would be 4.2 ms: above every run's own p99);
    pontryagin's ratio to it, the median of the per-pass ratios, 0.30 everywhere (the
    ratio of the medians would be 0.26)."""
    t = study(tmp_path)
    board = leaderboard(t, tmp_path)
    assert board is not None
    row = next(r for r in board["rows"] if r[0] == "fast-ip")
    col = board["header"].index("median (ms)")
    assert row[col] == "1.600 (unstable)" and board["header"][col + 1] == "worst run's p99 (ms)"
    assert row[col + 1] == "3.400" and row[col + 2] == "9.00"
    assert (
        "each solver's figure over these runs, combined from the protocol's passes as "
        "in every section"
    ) in board["note"]
    assert {p["label"]: p["median_ms"] for p in leaderboard_points(t)}["fast-ip"] == 1.6
    protocol = protocol_table(tmp_path, "fast-ip")
    assert protocol is not None
    mine = next(r for r in protocol["rows"] if r[0] == "fast-ip")
    assert mine[1].startswith("1.600") and mine[6] == "3.400"
    peers = peer_table(t)
    assert peers is not None and next(r for r in peers["rows"] if r[0] == "fast-ip")[3] == "1.600"
    assert "the timing protocol's, the same figure as the leaderboard's" in peers["title"]
    assert "fast-ip, the fastest peer (1.600 ms" in solver_answer(t, tmp_path)
    # the ratio to the fastest peer: the protocol's median of per-pass ratios everywhere
    assert row[board["header"].index("x fastest peer")] == "1.00"
    targets = speed_target_table(t)
    assert targets is not None
    mine = {"leaderboard": next(r for r in board["rows"] if r[0] == "pontryagin")[col + 3],
            "targets": next(r for r in targets["rows"] if r[0] == "pontryagin")[-1],
            "peers": next(r for r in peers["rows"] if r[0] == "pontryagin")[4]}  # fmt: skip
    assert mine == {"leaderboard": "0.30", "targets": "0.30", "peers": "0.30"}


def test_candidates_within_the_protocols_resolution_are_named_as_tied(tmp_path: Path) -> None:
    """The plugin wrapping pontryagin times within 5 % of it pass by pass: the answer names
    both as tied, the plugin as a plugin; 20 % slower, pontryagin is the pick."""
    t = study(tmp_path)
    text = solver_answer(t, tmp_path)
    assert text.startswith("A tie: pontryagin 0.420 ms, wrapper (a plugin) 0.430 ms a step, "
                           "within 5% of each other")  # fmt: skip
    slower_passes = {**PASSES, "wrapper": [(0.5, 0.53), (0.5, 0.5), (0.51, 0.52)]}
    slower = solver_answer(study(tmp_path, slower_passes), tmp_path)
    assert slower.startswith("pontryagin: its closed loops match") and "tie" not in slower


def test_a_subset_of_the_timed_runs_has_the_protocols_figures_of_that_subset(
    tmp_path: Path,
) -> None:
    """A table of some of a solver's timed runs (a vehicle's, a scenario's) shows the
    protocol's figures combined over those runs' passes, exactly as the protocol combines a
    solver's runs (``summarise`` on their rows), never the study's own rough timing; the
    per-pass ratios to the fastest peer over the same runs."""
    t = study(tmp_path)
    some = t[t.weighting != "fixed 0.5"]
    rows = pd.read_csv(tmp_path / "timing.csv")
    rows = rows[rows.key.isin(set(some.key))]
    expected = summarise(rows, "fast-ip").set_index("solver_label")
    points = {p["label"]: p for p in leaderboard_points(some)}
    for label, p in points.items():
        assert p["protocol"]
        assert p["median_ms"] == pytest.approx(expected.median_ms[label])
        assert (p["lo_ms"], p["hi_ms"]) == pytest.approx(
            (expected.median_lo_ms[label], expected.median_hi_ms[label])
        )
        assert p["p99_ms"] == pytest.approx(expected.p99_ms[label])
        assert p["vs_peer"] == pytest.approx(expected.vs_yardstick[label])
    # fast-ip's passes over these two cases: (1.0, 2.0), (1.2, 2.2) -> medians 1.1, 2.1
    assert points["fast-ip"]["median_ms"] == pytest.approx(1.6)
    assert "rough" not in solver_answer(some, tmp_path)


def test_the_answer_names_each_solver_whose_timing_is_unstable(tmp_path: Path) -> None:
    """fast-ip's passes range over more than 20 % of its median: the caveat names it (the
    pick's own passes agree, so it is not the pick's)."""
    text = solver_answer(study(tmp_path), tmp_path)
    assert "(fast-ip's timing is marked unstable: the protocol's passes ranged over" in text
    assert "its timing is marked unstable" not in text


def test_a_faster_unchecked_solver_within_the_resolution_is_as_fast(tmp_path: Path) -> None:
    """The pick is the one that passed the conformance check (the plugin); pontryagin,
    unchecked, times within 5 % of it: named as fast as the pick, never as faster."""
    t = study(tmp_path)
    (tmp_path / CONFORMANCE_VERDICTS_CSV).write_text(
        "solver,conforms,declared,reason\nwrapper,True,,\n"
    )
    text = solver_answer(t, tmp_path)
    assert text.startswith("wrapper (a plugin): its closed loops match")
    assert ("As fast (within the protocol's resolution), its closed loops matching too: "
            "pontryagin, 0.420 ms a step") in text  # fmt: skip
    assert "Faster, its closed loops" not in text


def test_the_weight_policies_cost_is_a_ratio_on_one_clock(tmp_path: Path) -> None:
    """The protocol replaced pontryagin's logistic-10 median (1 ms inside the study) by its
    CPU figure (0.42 ms); its stabilizing run (3 ms, the study's own) is compared with the
    logistic run's study figure: 3.00x, not 7.14x; the table shows both rows' study figures."""
    t = study(tmp_path)
    stab = t[(t.solver_label == "pontryagin") & (t.weighting == "logistic 10")].assign(
        policy="stabilizing",
        weighting="stabilizing 10",
        solve_median_ms=3.0,
        study_solve_median_ms=3.0,
        timed_by="study",
        key="pontryagin/stabilizing/paper",
        value_increases=0,
        value_increase_max=0.0,
        weight_increases=0,
        solves_per_step=2.0,
    )
    table = policy_tables(pd.concat([t.assign(value_increases=0), stab]))[0]
    rows = {r[1]: r for r in table["rows"] if r[0] == "pontryagin"}
    ratio, median = table["header"].index("x logistic 10"), table["header"].index("median (ms)")
    assert rows["stabilizing 10"][ratio] == "3.00"
    assert rows["logistic 10"][median] == "1.000" and rows["logistic 10"][ratio] == "1.00"


def test_a_plugin_shows_as_a_plugin_never_as_ours(tmp_path: Path) -> None:
    t = study(tmp_path)
    board = leaderboard(t, tmp_path)
    assert board is not None
    roles = {r[0]: r[1] for r in board["rows"]}
    assert roles == {"slow-ip": "reference", "fast-ip": "peer", "pontryagin": "ours",
                     "wrapper": "plugin"}  # fmt: skip
    peers = peer_table(t)
    assert peers is not None and {r[0]: r[1] for r in peers["rows"]}["wrapper"] == "plugin"
    assert "of the suite's own solvers 1 of 1 are faster" in peer_findings(t)[0]


def test_the_description_says_which_weightings_ran_for_which_solvers(tmp_path: Path) -> None:
    t = study(tmp_path)
    lexi = t[(t.solver_label == "slow-ip") & (t.policy == "fixed")].assign(
        policy="lexicographic", alpha=math.nan, eps=0.05, key="slow-ip/lexi/paper"
    )
    runs = prepare(pd.concat([t, lexi], ignore_index=True))
    text = what_was_compared(runs, runs.iloc[0:0], {"paper": load_scenario("paper")})
    assert ("13 nominal runs (the weightings: fixed 0.5, logistic 1, logistic 10 for every "
            "solver: 12 runs; lexicographic 0.05 for slow-ip (interior-point) only, weight "
            "policies that decide each instant by several solves, run for fewer solvers: "
            "1 run)") in text  # fmt: skip
    assert "the weightings:" not in what_was_compared(
        t, t.iloc[0:0], {"paper": load_scenario("paper")}
    )


def test_the_weightings_labels_are_glossed_from_the_policies_declarations() -> None:
    for name, kind in POLICIES.items():
        assert kind.gloss.startswith(f"{name} ")
    t = pd.DataFrame({"policy": ["fixed", "lexicographic"]})
    gloss = weighting_glosses(t)
    assert POLICIES["fixed"].gloss in gloss and POLICIES["lexicographic"].gloss in gloss
    assert "logistic B" not in gloss


def test_each_scenario_is_described_with_its_own_vehicle() -> None:
    """A user's two-thruster matrix craft is not the Falcon; a named vehicle is named."""
    craft = {"base": "otter", "B": [[1, 1], [0, 0], [0.4, -0.4]], "inputs": ["T_1", "T_2"],
             "units": ["N", "N"]}  # fmt: skip
    mine = scenario_from_mapping({"base": "vehicle-otter", "name": "craft", "vehicle": craft})
    assert describe_vehicle(mine.vehicle) == ("a matrix-model vehicle with 2 inputs (T_1, T_2), "
                                              "the scenario's own")  # fmt: skip
    runs = prepare(pd.DataFrame({"scenario": ["craft"], "steps": [10], "policy": ["fixed"],
                                 "alpha": [0.5], "beta": [math.nan], "status": ["ok"],
                                 "path_rms_m": [0.01],
                                 "path_max_m": [0.01], "effort": [1.0]}))  # fmt: skip
    brief = " ".join(problem_brief(runs, {"craft": mine}))
    assert "a matrix-model vehicle with 2 inputs" in brief and "Falcon" not in brief
    assert describe_vehicle(load_scenario("paper").vehicle).startswith(
        "the named vehicle falcon (Saab SeaEye Falcon ROV"
    )


def test_a_failure_reason_is_given_only_for_runs_the_report_holds() -> None:
    """casadi-sqp's measured reason is of vehicle-supply (the vehicles study): a report
    whose failed solves are on paper-ff does not cite it."""
    runs = pd.DataFrame({"solver": ["casadi-sqp"], "solver_label": ["casadi-sqp"],
                         "scenario": ["paper-ff"], "failures": [7]})  # fmt: skip
    assert realtime_limitations(runs, runs.iloc[0:0]) == []
    supply = runs.assign(scenario="vehicle-supply")
    (line,) = realtime_limitations(supply, supply.iloc[0:0])
    assert line.startswith("casadi-sqp: 7 failed solves; measured reason: on vehicle-supply: ")


def test_the_timings_limitation_names_only_runs_the_report_holds(tmp_path: Path) -> None:
    t = study(tmp_path)
    assert untimed_runs(t, t.iloc[0:0], t.iloc[0:0]) == []
    text = limitations(t, untimed=[])[-1]
    assert "Monte-Carlo" not in text and "precision" not in text and "real-time" not in text
    lexi = t.iloc[:1].assign(policy="lexicographic")
    assert untimed_runs(pd.concat([t, lexi]), t.iloc[0:0], t.iloc[0:0]) == ["the solving policies"]


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> str:
    """The report of a real suite: ipopt, pmp and a plugin wrapping pmp on paper, fixed and
    logistic weights, the lexicographic policy for ipopt only (5 steps)."""
    root = tmp_path_factory.mktemp("first-screen")
    target = plugin(root, "my-pmp")
    config = root / "c.toml"
    config.write_text(f'solvers = ["ipopt", "pmp", "{target}"]\nscenarios = ["paper"]\n'
                      'steps = 5\npolicies = [{ kind = "fixed", alpha = 0.5 }, '
                      '{ kind = "logistic", beta = 1.0 }, '
                      '{ kind = "lexicographic", eps = 0.05, solvers = ["ipopt"] }]\n')  # fmt: skip
    out = root / "out"
    run_suite(list(load_suite_config(config).cases), out, workers=1)
    return render_report(out)[0].read_text()


def test_the_rendered_first_screen(report: str) -> None:
    """The title says agreement, not accuracy; the plugin is a plugin; the weightings that
    ran for one solver are said; the first screen glosses the labels it names; nothing
    points to a section or study the report does not hold."""
    assert report.startswith(f"# {TITLE}\n") and "optimum" not in TITLE
    assert "reference solver's closed loop" in TITLE
    assert next(r for r in report.splitlines() if r.startswith("| my-pmp |")).startswith(
        "| my-pmp | plugin |"
    )
    first = report[: report.index("## Leaderboard")]
    assert "lexicographic 0.05 for ipopt (interior-point) only" in first
    assert POLICIES["lexicographic"].gloss in first and POLICIES["fixed"].gloss in first
    assert "Solver checks" not in report and "vehicles study" not in report
    assert "Weight policies and the Pareto front" not in report
    assert "### Weight policies\n" in report
    assert "Monte-Carlo runs" not in report and "the precision sweep" not in report
    assert "### Real time: the study's own steps against the sampling period" in report
