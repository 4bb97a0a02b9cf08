"""The report's answers hold where the data is thin: "Which weighting?" only among the
weightings whose runs are a success, the headline figure's axis named for what it
measures, the conformance verdict with its contract, the converged solvers' disagreement
at the first state (on real runs that disagree), and the single-run report's resolved
scenario."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from benchmarks.harness.suite import run_suite
from benchmarks.harness.suite_config import load_suite_config
from benchmarks.studies.conformance import CONFORMANCE_VERDICTS_CSV
from benchmarks.studies.first_minima import FIRST_MINIMA_CSV
from formulations.scenario import load_scenario
from reports import headline
from reports.common import prepare, scenarios_of
from reports.first_state import below_reference, disagreement_answer, disagreements
from reports.leaderboard import GAP_HEADER, conformance, leaderboard, solver_answer
from reports.render import _traces, render_report
from reports.study_description import weighting_answer
from tests.test_report_leaderboard import study

ROOT = Path(__file__).resolve().parents[1]
# a 5 m circle, a heavier vehicle with every damping coefficient x1.5: at t = 0 IPOPT and
# the SQP both return success at costs 3e-3 (relative) apart (two local minima)
RING = """base = "paper-ff"
name = "ring5"
[path]
kind = "circle"
radius = 5.0
[vehicle]
m = 150.0
X_u = 40.35
Y_v = 53.7
N_r = 5.25
D_u = 361.95
D_v = 755.7
D_r = 115.35
"""


def _weighting_study(rows: list[tuple[str, float, float, bool]]) -> pd.DataFrame:
    return pd.DataFrame([{"solver_label": "ref", "scenario": sc, "status": "ok",
                          "weighting": w, "path_rms_mm": rms, "speed_mean": surge,
                          "success": ok, "solver_reference": True}
                         for sc in ("paper", "paper-ff")
                         for w, rms, surge, ok in rows])  # fmt: skip


def test_which_weighting_chooses_among_the_successful_ones_and_names_the_trade_off() -> None:
    """A weighting whose runs are not a success (here: barely moving) is left out, however
    low its path RMS; the pick comes with the weighting closest to u_r and its price."""
    rows = [("stabilizing 10", 3.35, 0.12, False), ("fixed 0.99", 9.0, 0.80, True),
            ("logistic 1", 11.0, 0.97, True)]  # fmt: skip
    text = weighting_answer(_weighting_study(rows), {"paper": load_scenario("paper")})
    assert "stabilizing 10 follows" not in text and "3.35" not in text
    assert ("On paper, of the 2 weightings whose runs are a success (converged, moving along "
            "the path), fixed 0.99 follows the path closest: 9.00 mm path RMS at a mean surge "
            "of 0.80 m/s (80% of u_r = 1 m/s); the trade-off: logistic 1 holds the surge "
            "closest to u_r, 0.97 m/s, at 11.00 mm. Left out, their runs not all a success: "
            "stabilizing 10.") in text  # fmt: skip
    # one clause per paper scenario
    both = weighting_answer(_weighting_study(rows),
                            {s: load_scenario(s) for s in ("paper", "paper-ff")})  # fmt: skip
    assert "On paper-ff, of the 2 weightings" in both
    # the best is also the closest to u_r: no trade-off
    rows[2] = ("logistic 1", 11.0, 0.70, True)
    text = weighting_answer(_weighting_study(rows), {"paper": load_scenario("paper")})
    assert "fixed 0.99 follows the path closest" in text and "no trade-off" in text
    # nothing a success: nothing recommended
    none = [(w, rms, surge, False) for w, rms, surge, _ in rows]
    text = weighting_answer(_weighting_study(none), {"paper": load_scenario("paper")})
    assert "no weighting's runs are all a success" in text and "follows" not in text
    assert weighting_answer(_weighting_study(rows).iloc[0:0], {}) == ""
    # a study of the user's own scenarios, none of the paper's: one clause per scenario
    own = _weighting_study(rows).replace({"scenario": {"paper": "mine", "paper-ff": "theirs"}})
    text = weighting_answer(own, {"mine": load_scenario("paper"), "theirs": load_scenario("paper")})
    assert "On mine, of the 2 weightings" in text and "On theirs, of the 2" in text


def test_the_trade_off_of_surges_equal_to_the_resolution_is_the_closer_path() -> None:
    """Two weightings whose surges differ by 0.003 m/s (0.3 % of u_r) hold u_r equally:
    the trade-off names the one of them closer to the path, not the one 0.003 m/s closer."""
    rows = [("fixed 0.99", 9.0, 0.60, True), ("fixed 0.5", 11.71, 0.800, True),
            ("logistic 0.1", 11.67, 0.797, True), ("logistic 10", 10.5, 0.70, True)]  # fmt: skip
    text = weighting_answer(_weighting_study(rows), {"paper": load_scenario("paper")})
    assert ("the trade-off: logistic 0.1 holds the surge closest to u_r (to 1% of u_r), "
            "0.80 m/s, at 11.67 mm.") in text  # fmt: skip
    rows[2] = ("logistic 0.1", 11.67, 0.70, True)  # now 10 % of u_r away: fixed 0.5 again
    text = weighting_answer(_weighting_study(rows), {"paper": load_scenario("paper")})
    assert "the trade-off: fixed 0.5 holds the surge closest to u_r, 0.80 m/s, at 11.71 mm." in text


def test_a_solving_policy_recommended_comes_with_its_cost() -> None:
    """lexicographic 0.05 follows the path closest; it decides each instant by two solves
    and its steps took 3 ms inside the study against logistic 10's 1 ms (the protocol's
    0.4 ms beside it is on another clock): the answer gives 2.0 solves and 3.0x."""
    rows = [("lexicographic 0.05", 7.7, 0.67, True), ("logistic 10", 11.0, 0.97, True)]
    t = _weighting_study(rows).assign(
        policy=lambda d: d.weighting.str.split().str[0],
        beta=10.0,
        solves_per_step=lambda d: d.policy.map({"lexicographic": 2.0, "logistic": 1.0}),
        solve_median_ms=lambda d: d.policy.map({"lexicographic": 3.0, "logistic": 0.4}),
        study_solve_median_ms=lambda d: d.policy.map({"lexicographic": 3.0, "logistic": 1.0}),
    )
    text = weighting_answer(t, {"paper": load_scenario("paper")})
    assert ("lexicographic 0.05 follows the path closest: 7.70 mm path RMS at a mean surge "
            "of 0.67 m/s (67% of u_r = 1 m/s), a policy of several solves an instant (2.0 "
            "solves a step, 3.0x the logistic 10 step)") in text  # fmt: skip


def test_which_weighting_does_not_recommend_a_crawl() -> None:
    """A weighting that is a success but holds less than half of u_r (the speed
    assignment lost) is named and not recommended while a brisker one is a success; when
    every successful one crawls, the lowest path RMS among them is still the answer."""
    rows = [("stabilizing 10", 3.35, 0.12, True), ("fixed 0.99", 5.0, 0.24, True),
            ("logistic 1", 11.0, 0.97, True)]  # fmt: skip
    text = weighting_answer(_weighting_study(rows), {"paper": load_scenario("paper")})
    assert "logistic 1 follows the path closest: 11.00 mm" in text
    assert (
        " Left out, slower than 50% of u_r (they follow the path by barely moving "
        "along it): fixed 0.99 (0.24 m/s), stabilizing 10 (0.12 m/s)."
    ) in text  # nothing left out before it: "Left", not "Also left"
    assert (
        "of the 1 weighting whose runs are a success (converged, moving along the "
        "path) and hold at least 50% of u_r, logistic 1" in text
    )
    crawl = rows[:2]
    text = weighting_answer(_weighting_study(crawl), {"paper": load_scenario("paper")})
    assert "stabilizing 10 follows the path closest: 3.35 mm" in text


def test_the_conformance_column_gives_the_contract_with_the_verdict(tmp_path: Path) -> None:
    (tmp_path / CONFORMANCE_VERDICTS_CSV).write_text(
        "solver,contract,conforms,declared,reason\npontryagin,barrier,True,,\n"
        "one-step,real-time,True,,\nfast-ip,converged,False,,\nslow-ip,converged,False,slow,\n"
    )  # fmt: skip
    assert conformance(tmp_path) == {"pontryagin": "conforms (barrier)",
                                     "one-step": "conforms (real-time)",
                                     "fast-ip": "no (converged)",
                                     "slow-ip": "no (converged, declared)"}  # fmt: skip
    board = leaderboard(study(), tmp_path)
    assert board is not None and board["header"][2] == "conformance"
    assert board["header"][3] == GAP_HEADER
    by = {r[0]: r for r in board["rows"]}
    assert by["one-step"][2] == "conforms (real-time)"
    assert "real-time, only finite inputs within their bounds" in board["note"]
    # a verdict with its contract still counts as a pass for the answer
    assert "and it passed the conformance check" in solver_answer(study(), tmp_path)


def test_the_headline_axis_says_agreement_and_the_labels_the_path_rms(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    saved: list[Any] = []
    monkeypatch.setattr(headline, "save", lambda fig, path: saved.append(fig) or path)
    points = [{"label": "ref", "role": "reference", "family": "interior-point",
               "median_ms": 2.0, "gap": 0.0, "success": 1.0, "path_rms_mm": 11.33},
              {"label": "quick", "role": "ours", "family": "sqp", "median_ms": 0.5,
               "gap": 0.003, "success": 1.0, "path_rms_mm": 11.30}]  # fmt: skip
    headline.headline(points, 1e-9, tmp_path)
    (ax,) = saved[0].axes
    assert "agreement with the reference's closed loop" in ax.get_ylabel()
    assert "accura" not in ax.get_ylabel() + ax.get_title()
    labels = [t.get_text() for t in ax.texts]
    assert "quick, 11.30 mm" in labels and "ref, 11.33 mm" in labels


@pytest.fixture(scope="module")
def two_minima(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """ipopt, sqp and sqp-rti, fixed 0.5, 2 steps, on paper (they agree at t = 0) and the
    ring (IPOPT and the SQP stop at different local minima)."""
    root = tmp_path_factory.mktemp("minima")
    (root / "ring5.toml").write_text(RING)
    (root / "c.toml").write_text('solvers = ["ipopt", "sqp", "sqp-rti"]\n'
                                 'scenarios = ["paper", "ring5.toml"]\nsteps = 2\n'
                                 'policies = [{kind = "fixed", alpha = 0.5}]\n')  # fmt: skip
    out = root / "out"
    run_suite(list(load_suite_config(root / "c.toml").cases), out, workers=1)
    return out


def test_converged_solvers_that_stop_at_different_minima_are_named(two_minima: Path) -> None:
    table = prepare(pd.read_csv(two_minima / "results.csv"))
    scenarios = scenarios_of(table, two_minima)
    found = disagreements(table, _traces(two_minima), scenarios)
    assert [d["scenario"] for d in found] == ["ring5"]  # paper: the same cost
    (ring,) = found
    labels = set(ring["lowest"]) | {label for label, _ in ring["above"]}
    assert labels == {"ipopt", "sqp"}  # the real-time solver promises no optimum
    assert all(gap > 1e-4 for _, gap in ring["above"])
    text = disagreement_answer(table, _traces(two_minima), scenarios)
    assert text.startswith("At the first state (t = 0), converged solvers disagree in 1 of 2 "
                           "cases: on ring5 (fixed 0.5)")  # fmt: skip
    assert "they stopped at different local minima" in text
    assert "Not certified here: `python -m benchmarks minima --out DIR`" in text
    md = render_report(two_minima)[0].read_text()
    assert "**Do the converged solvers agree?** At the first state (t = 0), converged" in md
    # without the ring, they agree
    paper = table[table.scenario == "paper"]
    assert "they reached the same cost" in disagreement_answer(paper, _traces(two_minima),
                                                               scenarios)  # fmt: skip


def test_the_solvers_at_a_lower_minimum_than_the_reference_are_found(two_minima: Path) -> None:
    """On the ring the SQP's first solve reaches a lower cost than IPOPT's (the reference):
    it is below the reference (the leaderboard's answer then does not rank it out)."""
    table = prepare(pd.read_csv(two_minima / "results.csv"))
    scenarios = scenarios_of(table, two_minima)
    (ring,) = disagreements(table, _traces(two_minima), scenarios)
    assert ring["lowest"] == ["sqp"] and [a for a, _ in ring["above"]] == ["ipopt"]
    assert below_reference(table, _traces(two_minima), scenarios) == {"sqp"}
    paper = table[table.scenario == "paper"]
    assert below_reference(paper, _traces(two_minima), scenarios) == set()


def test_the_run_report_shows_the_resolved_scenario(tmp_path: Path) -> None:
    scenario = tmp_path / "heavy.toml"
    scenario.write_text('base = "paper-ff"\n[vehicle]\nm = 150.0\n')
    out = tmp_path / "run"
    for args in (["run", "--solver", "ipopt", "--policy", "fixed", "--alpha", "0.5",
                  "--scenario", str(scenario), "--steps", "3", "--out", str(out)],
                 ["report", str(out)]):  # fmt: skip
        proc = subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=ROOT,
                              capture_output=True, text=True, timeout=300)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    md = (out / "report.md").read_text()
    section = md[md.index("## Scenario, resolved") : md.index("## Solver settings")]
    assert "| vehicle.m | 150 | 116 |" in section  # changed: the paper's value beside it
    assert "| plant_vehicle.m | 150 | 116 |" in section
    assert "| input_penalty | deviation | absolute |" in section
    assert "| horizon | 10 |  |" in section and "| path.kind | sinusoid |  |" in section
    assert 'id="scenario"' in (out / "report.html").read_text()


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


def test_figures_to_copies_the_readme_figures(two_minima: Path, tmp_path: Path) -> None:
    """``report DIR --figures-to FOLDER`` (make figures) copies the headline figure and
    Fig. 1 as the report drew them; on one run's folder it is refused, writing nothing."""
    from reports.figures import README_FIGURES

    dest = tmp_path / "figures"
    proc = _cli("report", str(two_minima), "--figures-to", str(dest))
    assert proc.returncode == 0, proc.stderr
    for name in README_FIGURES:
        assert (dest / name).read_bytes() == (two_minima / "figures" / name).read_bytes()
    run = tmp_path / "run"
    run.mkdir()
    (run / "summary.json").write_text('{"scenario": "paper", "status": "ok"}')
    (run / "steps.csv").write_text("t\n0\n")
    proc = _cli("report", str(run), "--figures-to", str(tmp_path / "nowhere"))
    assert proc.returncode == 2 and proc.stderr.startswith("error: --figures-to: ")
    assert not (tmp_path / "nowhere").exists() and not (run / "report.md").exists()


def test_the_multi_start_at_the_first_states_names_each_solvers_minimum(
    two_minima: Path, tmp_path: Path
) -> None:
    """``minima --out DIR`` certifies the local minima at every case's first state; the
    report then says which of them each disagreeing solver reached. Cheaper minima first;
    one of them is the cheapest; every cost is a certified one (KKT, second order)."""
    study = tmp_path / "study"
    shutil.copytree(two_minima, study)  # the other tests read the folder without minima
    proc = _cli("minima", "--out", str(study), "--starts", "8")
    assert proc.returncode == 0, proc.stderr
    found = pd.read_csv(study / FIRST_MINIMA_CSV)
    assert set(found.scenario) == {"paper", "ring5"} and set(found.weighting) == {"fixed 0.5"}
    ring = found[found.scenario == "ring5"].sort_values("minimum")
    assert len(ring) >= 2 and ring.cost.is_monotonic_increasing
    assert ring.is_global.tolist() == [True] + [False] * (len(ring) - 1)
    assert (ring.starts == 10).all() and (ring.reached.sum() <= ring.converged.iloc[0])
    table = prepare(pd.read_csv(study / "results.csv"))
    scenarios = scenarios_of(table, study)
    text = disagreement_answer(table, _traces(study), scenarios, study)
    assert f"the multi-start found {len(ring)} certified minima, " in text
    assert "The minima are the certified multi-start's at these states" in text
    (case,) = disagreements(table, _traces(study), scenarios)
    placed = [label for label, _ in case["above"]] + case["lowest"]
    assert all(f"{label} at the" in text or f"{label} below" in text or
               f"and {label}" in text for label in placed)  # fmt: skip
    # a folder without a suite's results is refused in one line
    proc = _cli("minima", "--out", str(tmp_path / "nothing"))
    assert proc.returncode == 2 and proc.stderr.startswith("error: --out: ")
