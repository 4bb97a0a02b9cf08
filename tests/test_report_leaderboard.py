"""The report's first screen and claims: the leaderboard's numbers, the agreement with the
reference, the conformance verdicts, the verdicts of the claims from the numbers, the description
of the study generated from the runs, and that the report never goes by a solver's name."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from benchmarks.harness.suite import run_suite
from benchmarks.harness.suite_config import load_suite_config
from benchmarks.studies.conformance import CONFORMANCE_VERDICTS_CSV
from reports.analysis import agreement, leaderboard_points
from reports.claims import FAILS, HOLDS, PARTLY, speed_claim, verdict_counts
from reports.common import prepare
from reports.leaderboard import conformance, leaderboard, solver_answer
from reports.render import render_report
from reports.speed_tables import peer_findings
from solvers.registry import REGISTRY

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = ["solver", "solver_label", "scenario", "policy", "alpha", "beta", "status",
           "path_rms_m", "solve_median_ms", "iterations_median", "solver_peer",
           "solver_reference", "solver_family", "solver_realtime"]  # fmt: skip
# (label, median ms, iterations, peer, reference, family, realtime), one per solver
SOLVERS = [("slow-ip", 3.4, 5, True, True, "interior-point", False),
           ("fast-ip", 0.8, 6, True, False, "interior-point", False),
           ("pontryagin", 0.4, 3, False, False, "barrier-pmp", False),
           ("one-step", 0.7, 1, False, False, "sqp", True)]  # fmt: skip


def study(solvers: list[tuple[object, ...]] = SOLVERS) -> pd.DataFrame:
    """Two cases (paper, fixed 0.5 and logistic 1) per solver; path RMS 10 mm for the
    converged solvers, 10.5 mm on the paper case for the real-time one."""
    rows = []
    for label, ms, iters, peer, ref, family, rt in solvers:
        for weights, alpha, beta in (("fixed", 0.5, math.nan), ("logistic", math.nan, 1.0)):
            rms = 0.0105 if rt and weights == "fixed" else 0.010
            rows.append([label, label, "paper", weights, alpha, beta, "ok", rms, ms, iters,
                         peer, ref, family, rt])  # fmt: skip
    t = pd.DataFrame(rows, columns=COLUMNS)
    t = t.assign(path_max_m=t.path_rms_m, effort=1.0, speed_rms=0.2, failures=0,
                 solve_p99_ms=t.solve_median_ms * 2, solve_max_ms=t.solve_median_ms * 3,
                 success=True, steps=200)  # fmt: skip
    return prepare(t)


def test_leaderboard_rows_ratios_and_agreement(tmp_path: Path) -> None:
    t = study()
    points = {p["label"]: p for p in leaderboard_points(t)}
    assert [p["label"] for p in leaderboard_points(t)] == ["pontryagin", "one-step",
                                                         "fast-ip", "slow-ip"]  # fmt: skip
    assert points["pontryagin"]["vs_peer"] == pytest.approx(0.5)  # over fast-ip's 0.8 ms
    assert points["slow-ip"]["role"] == "reference" and points["fast-ip"]["role"] == "peer"
    assert points["one-step"]["gap"] == pytest.approx(0.025)  # median of 0.05 and 0
    assert agreement(t)["slow-ip"] == 0.0
    board = leaderboard(t, tmp_path)
    assert board is not None
    by = {r[0]: r for r in board["rows"]}
    assert by["slow-ip"][2] == "reference" and by["pontryagin"][2] == "< 1e-09"
    assert by["one-step"][5] == "1.400" and by["one-step"][6] == "2.10"  # p99, max
    assert "conformance" not in board["header"]


def test_the_solver_answer_names_the_fastest_that_matches_the_reference(tmp_path: Path) -> None:
    """One pick: the fastest solver whose closed loops are the reference's and that passed
    the conformance check (without conformance results, the fastest that matches), its
    ratio to the fastest peer; then a faster matching one with why it was not picked, and
    the fastest of all (the real-time one here: slower than the PMP, so not named) only when
    it does not match."""
    t = study()
    text = solver_answer(t, tmp_path)
    assert text.startswith("pontryagin: its closed loops match the reference's")
    assert "A step takes 0.400 ms from Python: 2.0x faster than fast-ip, the fastest peer" in text
    assert "one-step" not in text and "conformance" not in text
    (tmp_path / CONFORMANCE_VERDICTS_CSV).write_text(
        "solver,conforms,declared,reason\npontryagin,False,,\nfast-ip,True,,\n"
    )
    checked = solver_answer(t, tmp_path)
    assert checked.startswith("fast-ip: its closed loops match")
    # timed inside the study only: the pick's figure is called rough, with how to do better
    assert (
        "A step takes 0.800 ms from Python (the study's own timing, rough: `python -m "
        "benchmarks timing` times it under the protocol)"
    ) in checked
    assert "and it passed the conformance check." in checked
    assert ("Faster, its closed loops matching too: pontryagin, 0.400 ms a step, 2.0x "
            "faster than fast-ip, the fastest peer; it did not pass the conformance check "
            "(no).") in checked  # fmt: skip
    (tmp_path / CONFORMANCE_VERDICTS_CSV).write_text(
        "solver,conforms,declared,reason\nfast-ip,True,,\n"
    )
    unchecked = solver_answer(t, tmp_path)
    assert "the fastest peer; it was not conformance-checked (`make bench-full` checks" in unchecked
    faster_rt = t.assign(solve_median_ms=t.solve_median_ms.where(t.solver_label != "one-step",
                                                                 0.1))  # fmt: skip
    last = solver_answer(faster_rt, tmp_path)
    assert "The fastest of all, one-step (0.100 ms), has a relative path-RMS gap of 2.5e-02" in last
    assert solver_answer(t.iloc[0:0], tmp_path) == ""


def test_the_solver_answer_takes_a_solver_at_a_lower_minimum_than_the_reference(
    tmp_path: Path,
) -> None:
    """The fastest converged solver's loops differ from the reference's by 1e-3: ranked out,
    unless it found a lower minimum than the reference, which the answer then says."""
    t = study()
    t.loc[t.solver_label == "pontryagin", "path_rms_m"] = 0.01001
    t = prepare(t)
    assert not solver_answer(t, tmp_path).startswith("pontryagin:")
    text = solver_answer(t, tmp_path, frozenset({"pontryagin"}))
    assert text.startswith("pontryagin: its closed loops differ from the reference's "
                           "(relative path-RMS gap 1.0e-03) because at the first state it "
                           "found a lower minimum than the reference")  # fmt: skip


def test_the_solver_answer_gives_both_clocks_for_the_pick_and_each_peer(tmp_path: Path) -> None:
    """The pick's step from Python and in its own core, each compared peer with its own two
    figures: a pick faster from Python may be slower on the cores."""
    core = {"fast-ip": 0.25, "pontryagin": 0.3}
    t = study().assign(core_time_median_ms=lambda d: d.solver_label.map(core))
    text = solver_answer(t, tmp_path)
    assert ("A step takes 0.400 ms from Python, 0.300 ms in the solver's own core: 2.0x "
            "faster than fast-ip, the fastest peer (0.800 ms; core 0.250 ms, 1.2x "
            "slower) (the study's own timing, rough") in text  # fmt: skip


def test_conformance_verdicts_add_their_column(tmp_path: Path) -> None:
    (tmp_path / CONFORMANCE_VERDICTS_CSV).write_text("solver,conforms,declared,reason\n"
                                     "pontryagin,True,,\none-step,False,too slow,\n")  # fmt: skip
    assert conformance(tmp_path) == {"pontryagin": "conforms",
                                     "one-step": "no (declared)"}  # fmt: skip
    board = leaderboard(study(), tmp_path)
    assert board is not None and board["header"][2] == "conformance"
    by = {r[0]: r for r in board["rows"]}
    assert by["pontryagin"][2] == "conforms" and by["slow-ip"][2] == "-"


def test_speed_claim_verdicts_follow_the_numbers(tmp_path: Path) -> None:
    claim = speed_claim(study(), tmp_path)
    assert claim is not None and claim["verdict"] == PARTLY
    assert "(8.5x)" in claim["evidence"] and "median 3 Newton steps" in claim["evidence"]
    assert (
        "one-step, one linearisation and one QP per step, takes 0.700 ms (1.7x"
        in (claim["evidence"])
    )
    fast_ref = [(*s[:1], 0.1, *s[2:]) if s[0] == "slow-ip" else s for s in SOLVERS]
    assert speed_claim(study(fast_ref), tmp_path)["verdict"] == FAILS  # type: ignore[index]
    lone = [s for s in SOLVERS if s[0] != "one-step"]
    single = [(*s[:2], 1, *s[3:]) if s[0] == "pontryagin" else s for s in lone]
    assert speed_claim(study(single), tmp_path)["verdict"] == HOLDS  # type: ignore[index]
    horizon = pd.DataFrame({"solver": ["pontryagin", "slow-ip"] * 2, "N": [10, 10, 80, 80],
                            "median_ms": [0.4, 3.4, 4.0, 6.4]})  # fmt: skip
    horizon.to_csv(tmp_path / "horizon.csv", index=False)
    text = speed_claim(study(), tmp_path)["evidence"]  # type: ignore[index]
    assert "lead over slow-ip: 8.5x at N = 10, 1.6x at N = 80" in text


def test_the_report_never_goes_by_a_solver_name() -> None:
    """No registered name appears quoted in reports/ (a family may share a name's text)."""
    families = {spec.family for spec in REGISTRY.values()}
    names = {n for n in REGISTRY if n not in families}
    for path in sorted((ROOT / "reports").glob("*.py")):
        text = path.read_text()
        quoted = {n for n in names if re.search(rf"[\"']{re.escape(n)}[\"']", text)}
        assert quoted == set(), (path.name, quoted)


def _ring_study_report(tmp_path: Path, extra: str, scenarios: list[str], steps: int,
                       beta: float) -> str:  # fmt: skip
    """The report (Markdown) of pmp and ipopt on ``scenarios`` and a 3 m circle ("ring",
    paper-ff otherwise, plus the TOML ``extra``), logistic ``beta``, ``steps`` steps."""
    scenario = tmp_path / "ring.toml"
    scenario.write_text(f'base = "paper-ff"\n[path]\nkind = "circle"\nradius = 3.0\n{extra}')
    names = ", ".join(f'"{n}"' for n in [*scenarios, str(scenario)])
    config = tmp_path / "c.toml"
    config.write_text(f'solvers = ["pmp", "ipopt"]\nscenarios = [{names}]\nsteps = {steps}\n'
                      f'policies = [{{kind = "logistic", beta = {beta}}}]\n')  # fmt: skip
    out = tmp_path / "out"
    run_suite(list(load_suite_config(config).cases), out, workers=1)
    return render_report(out)[0].read_text()


def test_the_description_follows_the_study_that_ran(tmp_path: Path) -> None:
    """A 30-step suite on a circle reads as such, not as the paper's 20 s sinusoid."""
    md = _ring_study_report(tmp_path, "[vehicle]\nm = 139.2\n", [], steps=30, beta=2.0)
    brief = md[md.index("### The problem in brief") : md.index("### Rankings and speed")]
    assert "circle of radius 3 m" in brief and "3 s (30 steps of 0.1 s)" in brief
    own = "a vehicle of the scenario's own coefficients (m 139.2; the Falcon's otherwise)"
    assert "logistic 2" in brief and own in brief
    assert "sinusoid" not in brief and "20 s" not in brief and "beta = 0.1" not in brief
    lead = next(line for line in md.splitlines() if line.startswith("2 solvers"))
    assert "2 solvers" in lead and "runs of 3 s (30 steps of 0.1 s), horizon N = 10" in lead
    assert "Scenario ring;" in lead
    # no paper scenario ran: the leaderboard ranks on the study's own scenario, the
    # rankings (over the paper's scenarios) say why they are empty
    board = md[md.index("## Leaderboard") : md.index("## The paper's claims")]
    assert "Every solver on the same 1 closed-loop case (scenario ring; logistic weight)" in board
    assert "| pmp |" in board and "| ipopt |" in board
    assert "No rankings: they are over the fixed and logistic runs" in md


def test_the_leaderboard_says_which_scenarios_it_does_not_rank(tmp_path: Path) -> None:
    """With the paper's scenario in the study, the leaderboard ranks it alone and names
    the study's other scenarios, whose runs are in the details."""
    md = _ring_study_report(tmp_path, "", ["paper"], steps=10, beta=1.0)
    board = md[md.index("## Leaderboard") : md.index("## The paper's claims")]
    assert "Every solver on the same 1 closed-loop case (scenario paper; logistic weight)" in board
    assert "the runs of ring are in the per-scenario tables, not ranked here" in board
    assert "The paper's scenario paper and 1 beyond the paper (ring)" in md


def test_the_claims_summary_counts_in_words() -> None:
    claims: list[Any] = [{"verdict": HOLDS}, {"verdict": PARTLY}, {"verdict": PARTLY}]
    assert verdict_counts(claims)["text"] == "1 holds, 2 hold in part, 0 do not"


def test_a_faster_peer_that_failed_runs_is_not_called_slower() -> None:
    """The yardstick is the fastest peer that succeeded in every run; a peer faster than
    it that did not is named as such, not as "0.9x faster"."""
    rows = []
    for label, ms, ok in (("alpha", 1.0, True), ("beta", 0.8, False), ("ours", 0.1, True)):
        for scenario in ("paper", "paper-ff"):
            rows.append({"solver_label": label, "scenario": scenario, "policy": "logistic",
                         "beta": 1.0, "weighting": "logistic 1", "status": "ok",
                         "success": ok or scenario == "paper", "solve_median_ms": ms,
                         "path_rms_m": 0.01, "speed_mean": 0.9, "failures": 0,
                         "solver_peer": label != "ours"})  # fmt: skip
    (text,) = peer_findings(pd.DataFrame(rows))
    assert text.startswith("Peers. The fastest peer is alpha at 1.000 ms a step of the peers "
                           "that succeeded in every run (beta, at 0.800 ms, is faster but did "
                           "not)")  # fmt: skip
    assert "1 of 1 are faster than it (ours)" in text


def test_the_headline_marks_a_solver_whose_runs_did_not_all_succeed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A solver with failed runs is hollow and its label gives its success rate."""
    from reports import headline

    saved: list[Any] = []
    monkeypatch.setattr(headline, "save", lambda fig, path: saved.append(fig) or path)
    points = [{"label": "ref", "role": "reference", "family": "ipopt", "median_ms": 2.0,
               "gap": 0.0, "success": 1.0},
              {"label": "shaky", "role": "ours", "family": "sqp", "median_ms": 0.5,
               "gap": 0.01, "success": 0.2}]  # fmt: skip
    headline.headline(points, 1e-6, tmp_path)
    (ax,) = saved[0].axes
    labels = [t.get_text() for t in ax.texts]
    assert "shaky (20% success)" in labels and "ref" in labels
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "hollow: not every run a success" in legend
    faces = [c.get_facecolors() for c in ax.collections if len(c.get_offsets())]
    assert sum(len(f) == 0 or f[0][3] == 0.0 for f in faces) == 1  # one hollow marker


def test_the_problem_brief_names_what_only_the_plant_has() -> None:
    """A scenario beyond the paper that differs in its plant says how (it used to read
    word for word like paper-ff)."""
    from formulations.scenario import load_scenario
    from reports.study_description import _plant_text

    assert _plant_text(load_scenario("paper")) == ""
    assert "ocean current of (0, 0.2) m/s in the plant only" in _plant_text(
        load_scenario("current")
    )
    assert "turning at 0.1 rad/s" in _plant_text(load_scenario("turning-current"))
    assert "estimating the current" in _plant_text(load_scenario("current-ofs"))
    assert "measurement noise" in _plant_text(load_scenario("noise"))
    assert "saturating at 500 N" in _plant_text(load_scenario("thrust-500N"))


def test_horizon_table_separates_the_work_an_iteration_from_the_iterations(
    tmp_path: Path,
) -> None:
    """Time linear in N an iteration, iterations doubling from N = 10 to 80: the slope is
    above 1, the slope of the time per iteration 1."""
    from benchmarks.studies.horizon import loglog_slope
    from reports.sections.horizon import horizon_table

    N = [10, 20, 40, 80]
    iterations = [3, 3, 3, 6]
    median_ms = [0.01 * n * i for n, i in zip(N, iterations, strict=True)]
    slope = loglog_slope(np.array(N, float), np.array(median_ms))
    pd.DataFrame({"solver": "linear", "N": N, "steps": 60, "median_ms": median_ms,
                  "failures": 0, "iterations_median": iterations,
                  "loglog_slope": slope}).to_csv(
        tmp_path / "horizon.csv", index=False)  # fmt: skip
    board = horizon_table(tmp_path)
    assert board is not None and board["header"][-2:] == [
        "iterations at each N",
        "slope of time / iteration",
    ]
    assert "from its start, 60 closed-loop steps, logistic" in board["title"]
    assert "docs/scores.md (Horizon study)" in board["title"]
    row = board["rows"][0]
    assert row[-2] == "3, 3, 3, 6" and row[-1] == "1.00" and float(row[-3]) > 1.2


def test_horizon_levels_table_times_each_class_against_its_fastest_peer(
    tmp_path: Path,
) -> None:
    """Wall and core at each N, each divided by the fastest peer of the solver's class
    there; a peer with a failed solve is no yardstick; no core reads '-'."""
    from reports.sections.horizon import horizon_levels_table

    rows = [  # solver, N, wall, core, peer, real-time, failures
        ("fast-peer", 10, 0.10, 0.05, True, True, 0),
        ("fast-peer", 20, 0.20, 0.10, True, True, 0),
        ("failing-peer", 20, 0.01, 0.01, True, True, 3),
        ("slow-peer", 10, 1.00, 0.80, True, False, 0),
        ("ours-rt", 10, 0.025, 0.0125, False, True, 0),
        ("ours-rt", 20, 0.05, None, False, True, 0),
        ("ours", 10, 0.20, 0.40, False, False, 0),
    ]
    pd.DataFrame(rows, columns=["solver", "N", "wall_median_ms", "core_median_ms",
                                "solver_peer", "solver_realtime", "failures"]).to_csv(
        tmp_path / "horizon.csv", index=False)  # fmt: skip
    board = horizon_levels_table(tmp_path)
    assert board is not None and board["header"] == ["solver", "role", "class", "N = 10",
                                                     "N = 20"]  # fmt: skip
    cells = {r[0]: r[3:] for r in board["rows"]}
    assert cells["ours-rt"] == ["0.025 / 0.013 (0.25 / 0.25)", "0.050 / - (0.25 / -)"]
    assert cells["ours"] == ["0.200 / 0.400 (0.20 / 0.50)", "-"]
    assert cells["fast-peer"][1] == "0.200 / 0.100 (1.00 / 1.00)"
    assert {r[0]: r[1:3] for r in board["rows"]}["ours"] == ["ours", "converged"]
