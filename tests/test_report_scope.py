"""The report's first screen on a study of the paper's scenario and a user's own vehicle:
each calibration figure named for when it was taken, the rankings' step-time ratio the
leaderboard's figure's, a user's vehicle labelled by its scenario, every opening answer
covering every vehicle (or saying what it leaves out), the reference never worded as a
peer, a tie only from the timing protocol, and each path RMS saying which runs it is
over."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from formulations.scenario import load_scenario, scenario_from_mapping
from reports.answer_scope import scoped_solver_answer
from reports.leaderboard import leaderboard, solver_answer
from reports.render import environments
from reports.sections.timing import conditions_text
from reports.study_description import weighting_answer
from reports.tables import rankings, stage_table
from reports.vehicles import vehicle_leaderboards, with_vehicles
from tests.test_report_first_screen import study

LIGHT = scenario_from_mapping({"base": "paper-ff", "name": "light-auv",
                               "vehicle": {"m": 80.0, "I_z": 20.0}})  # fmt: skip
"""A user's scenario with its own vehicle (no named vehicle's coefficients)."""


def _beyond(t: pd.DataFrame, scenario: str, vehicle: str) -> pd.DataFrame:
    """``t``'s runs again on ``scenario`` (vehicle ``vehicle``), timed by the study only
    (the timing protocol times the leaderboard's runs)."""
    return t.assign(scenario=scenario, vehicle=vehicle, timed_by="study",
                    key=t.key.str.replace("/paper", f"/{scenario}"),
                    hash=t.hash + scenario)  # fmt: skip


def two_vehicles(root: Path, circle: bool = False) -> pd.DataFrame:
    """The first screen's study on paper (the Falcon) and on light-auv (the user's own
    vehicle), and with ``circle`` on a third scenario of the Falcon."""
    t = study(root).assign(vehicle="falcon")
    parts = [t, _beyond(t, "light-auv", "light-auv")]
    if circle:
        parts.append(_beyond(t, "circle", "falcon"))
    return pd.concat(parts, ignore_index=True)


def test_each_calibration_figure_is_named_for_when_it_was_taken(tmp_path: Path) -> None:
    """The bench's start value (stages.json) in the first paragraph, as the one to compare
    between reports; the protocol's before and after in the timing section; the stage
    table's at the bench's start."""
    (tmp_path / "stages.json").write_text(json.dumps({
        "started": "2026-12-25 11:57 UTC", "calibration_ms": 77.2,
        "stages": [{"name": "study", "what": "w", "seconds": 100.0}]}))  # fmt: skip
    stages = stage_table(tmp_path)
    assert stages is not None
    assert "calibration workload in 77.2 ms at the bench's start" in stages["title"]
    assert "compare" not in stages["title"]
    md_env = environments()[0]
    source = md_env.loader.get_source(md_env, "report.md.j2")[0]  # type: ignore[union-attr]
    (first,) = [line for line in source.splitlines() if "make bench had run" in line]
    md = md_env.from_string(first.removeprefix("{% endif %}")).render(compared="Runs.",
                                                                        stages=stages)  # fmt: skip
    assert ("the calibration workload took 77.2 ms at the bench's start, the figure to "
            "compare between reports") in md  # fmt: skip
    text = conditions_text({"start": {"calibration_s": 0.086}, "end": {"calibration_s": 0.079}})
    assert "took 86 ms before the timing protocol and 79 ms after it" in text
    assert "compare" not in text


def test_the_rankings_step_time_is_the_leaderboards_figure(tmp_path: Path) -> None:
    """fast-ip's protocol figure 1.600 ms over pontryagin's 0.420 ms: 3.81 (the shifted
    geometric mean of its runs' figures over the best's would read otherwise)."""
    t = study(tmp_path).assign(convergence_time_s=1.0)
    board = leaderboard(t, tmp_path)
    ranked = rankings(t)
    assert board is not None and ranked is not None
    col = board["header"].index("median (ms)")
    medians = {r[0]: float(r[col].split()[0]) for r in board["rows"]}  # "1.600 (unstable)"
    step = ranked["header"].index("median step time (x fastest)")
    ratios = {r[0]: r[step] for r in ranked["rows"]}
    fastest = min(medians.values())
    assert ratios == {k: f"{v / fastest:.2f}" for k, v in medians.items()}
    assert ratios["fast-ip"] == "3.81"
    assert "the leaderboard's figure" in ranked["title"]


def test_a_users_own_vehicle_is_labelled_by_its_scenario(tmp_path: Path) -> None:
    rows = pd.DataFrame({"scenario": ["paper", "light-auv", "falcon"],
                         "vehicle": ["falcon", "custom", "custom"]})  # fmt: skip
    assert list(with_vehicles(rows, {}).vehicle) == ["falcon", "light-auv",
                                                    "falcon (own vehicle)"]  # fmt: skip
    before = rows[["scenario"]]  # a store from before the column: from the scenario
    scenarios = {"paper": load_scenario("paper"), "light-auv": LIGHT}
    assert list(with_vehicles(before.iloc[:2], scenarios).vehicle) == ["falcon", "light-auv"]
    boards = vehicle_leaderboards(two_vehicles(tmp_path), tmp_path)
    assert boards is not None
    assert [b["title"].split(" (")[0] for b in boards] == ["Vehicle falcon", "Vehicle light-auv"]
    assert "custom" not in boards[1]["change"] and boards[1]["id"] == "leaderboard-light-auv"
    t = two_vehicles(tmp_path)
    t = t.assign(vehicle=t.vehicle.replace("light-auv", "falcon (own vehicle)"))
    boards = vehicle_leaderboards(t, tmp_path)
    assert boards is not None and boards[1]["id"] == "leaderboard-falcon-own-vehicle"


def test_the_solver_answer_covers_every_vehicle(tmp_path: Path) -> None:
    """It says which runs its pick is on, answers on light-auv from its own runs (the
    study's own timings), and names the Falcon's scenario beyond the paper it leaves out."""
    t = two_vehicles(tmp_path, circle=True)
    text = scoped_solver_answer(t, tmp_path)
    assert text.startswith("On the leaderboard's runs (scenario paper, vehicle falcon; "
                           "vehicle light-auv after): ")  # fmt: skip
    assert ("On light-auv (scenario light-auv, vehicle light-auv; its own leaderboard table): "
            "pontryagin, 0.420 ms a step (the study's own timing, rough") in text  # fmt: skip
    assert "than wrapper (a plugin) (0.430 ms) by the study's own timing" in text
    assert text.count("A tie") == 1  # the leaderboard's, from the protocol's passes
    assert "The runs of scenario circle are not in this answer" in text
    alone = study(tmp_path)  # one vehicle, the paper's scenario only: the answer as it was
    assert scoped_solver_answer(alone, tmp_path) == solver_answer(alone, tmp_path)


def test_the_reference_is_never_worded_as_a_peer(tmp_path: Path) -> None:
    """With the only other peer a real-time one, the converged pick's yardstick of its kind
    is the reference: named as the reference, not as the fastest converged peer."""
    t = study(tmp_path)
    t = t.assign(solver_realtime=t.solver_label == "fast-ip")
    text = solver_answer(t, tmp_path)
    assert "slow-ip, the reference (" in text
    assert "fastest converged peer" not in text


def test_the_weighting_answer_covers_every_vehicle(tmp_path: Path) -> None:
    t = two_vehicles(tmp_path, circle=True)
    scenarios = {"paper": load_scenario("paper"), "light-auv": LIGHT,
                 "circle": load_scenario("paper")}  # fmt: skip
    text = weighting_answer(t, scenarios)
    assert "On paper, " in text and "On light-auv, " in text and "On circle" not in text
    assert "Not in this answer: scenario circle, beyond the paper's scenarios" in text
    assert "each figure one weighting's median" in text
    no_ref = t[~((t.scenario == "light-auv") & (t.solver_label == "slow-ip"))]
    assert "On light-auv: no reference runs there" in weighting_answer(no_ref, scenarios)


def test_a_tie_is_called_only_from_the_protocols_timings(tmp_path: Path) -> None:
    """Without the protocol, 0.420 against 0.430 ms is no tie: the faster is named, the
    timings called the study's own (rough)."""
    t = study(tmp_path)
    (tmp_path / "timing.csv").unlink()
    medians = {"slow-ip": 3.2, "fast-ip": 1.6, "pontryagin": 0.42, "wrapper": 0.43}
    t = t.assign(timed_by="study", solve_median_ms=t.solver_label.map(medians))
    text = solver_answer(t, tmp_path)
    assert "tie" not in text and "resolution" not in text
    assert text.startswith("pontryagin: its closed loops match")
    assert ("the faster, at 0.420 ms a step, than wrapper (a plugin) (0.430 ms) by the "
            "study's own timing, rough") in text  # fmt: skip


def test_the_leaderboards_path_rms_says_which_runs_it_is_over(tmp_path: Path) -> None:
    board = leaderboard(study(tmp_path), tmp_path)
    assert board is not None
    assert ("path RMS after convergence and speed RMS over the second half, medians over the "
            "leaderboard's 3 cases (every weighting of its title") in board["note"]  # fmt: skip
