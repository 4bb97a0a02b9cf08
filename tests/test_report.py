"""The report: fixed sections, escaping, numbers from the run, and a real headless browser."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import pytest

from benchmarks.harness.io import write_csv
from benchmarks.harness.suite import run_suite
from benchmarks.harness.suite_config import load_suite_config
from benchmarks.studies.pareto import pareto_study
from formulations.problem import build_problem
from formulations.scenario import load_scenario
from reports.analysis import shifted_geometric_mean
from reports.render import render_report
from solvers.registry import make_solver
from tests.conftest import initial_state

SECTIONS = ["## Leaderboard", "## The paper's claims checked", "## The paper's figures",
            "## Details", "### The problem in brief", "### Rankings and speed",
            "### Every score per run", "### More figures", "## Environment and stage timings",
            "## Known limitations"]  # fmt: skip
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("study")
    config = root / "c.toml"
    config.write_text('solvers = ["pmp", "ipopt"]\nscenarios = ["paper", "paper-ff"]\nsteps = 40\n'
                      'policies = [{kind = "logistic", beta = 0.1}, '
                      '{kind = "logistic", beta = 1.0}, {kind = "logistic", beta = 10.0}, '
                      '{kind = "fixed", alpha = 0.5}, '
                      '{kind = "stabilizing", beta = 10.0, solvers = ["pmp"]}, '
                      '{kind = "lexicographic", solvers = ["pmp"]}]\n')  # fmt: skip
    out = root / "out"
    run_suite(list(load_suite_config(config).cases), out, workers=2)
    problem = build_problem(load_scenario("paper"))
    front, marks = pareto_study(problem, {"pmp": make_solver("pmp", problem)},
                                initial_state(problem), points=5)  # fmt: skip
    write_csv(out / "pareto" / "paper" / "pareto.csv", front)
    write_csv(out / "pareto" / "paper" / "marks.csv", marks)
    render_report(out)
    return out


def test_policy_section_and_figures(report_dir: Path) -> None:
    md = (report_dir / "report.md").read_text()
    assert md.index("### Weight policies and the Pareto front") < md.index("### More figures")
    assert "Scenario paper: weight policies" in md
    assert "| pmp | stabilizing 10 |" in md and "| pmp | lexicographic 0.05 |" in md
    assert "Pareto front at the initial state, paper (relative J1 gap" in md
    assert "figures/pareto_paper.png" in md and "figures/value_paper.png" in md
    # the stability claim needs the reference solver's stabilizing runs, absent here
    assert "With the stabilizing weight of eq. (22)" not in md


def test_sections_in_fixed_order(report_dir: Path) -> None:
    md = (report_dir / "report.md").read_text()
    positions = [md.index(s) for s in SECTIONS]
    assert positions == sorted(positions)
    assert md.index("Scenario paper: every score per run.") < md.index(
        "Scenario paper-ff: every score per run."
    )
    # the surge claim is computed from the runs: paper-ff near 1 m/s, paper below 0.9
    match = re.search(r"half \(ipopt, logistic beta = 1\): (\d\.\d+) m/s with the cost as "
                      r"printed .*?, (\d\.\d+) m/s with the deviation", md)  # fmt: skip
    assert match is not None
    assert float(match.group(1)) < 0.9 < float(match.group(2)) < 1.1
    assert "| The surge settles at the desired speed u_r. | Fig. 2 | holds in part |" in md
    assert re.search(r"\(\d+ cores\), 2 runs at a time in the study", md)  # workers recorded


def test_report_is_reproducible(report_dir: Path) -> None:
    first = (report_dir / "report.md").read_text()
    render_report(report_dir)
    assert (report_dir / "report.md").read_text() == first


def test_html_escapes_user_strings(report_dir: Path, tmp_path: Path) -> None:
    import pandas as pd

    from benchmarks.harness.store import save_results

    table = pd.read_csv(report_dir / "results.csv", dtype={"message": object})
    copy = tmp_path / "copy"
    shutil.copytree(report_dir, copy)
    table.loc[0, "status"] = "error"
    table.loc[0, "message"] = "<script>alert(1)</script>"
    save_results(copy, table.to_dict("records"))
    render_report(copy)
    html = (copy / "report.html").read_text()
    assert "<script>alert(1)</script>" not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html


def test_shifted_geometric_mean() -> None:
    assert shifted_geometric_mean([1.0, 4.0], 0.0) == pytest.approx(2.0)
    assert shifted_geometric_mean([0.0, 0.0], 1.0) == pytest.approx(0.0)


FIRST_SCREEN = {"width": 1280, "height": 800}


def _within(box: dict[str, float], screen: dict[str, int]) -> bool:
    return (box["x"] >= 0 and box["y"] >= 0 and box["x"] + box["width"] <= screen["width"]
            and box["y"] + box["height"] <= screen["height"])  # fmt: skip


def test_report_in_a_real_browser(report_dir: Path) -> None:
    """Every image decodes, every table has rows, no script error; the leaderboard and the
    headline figure are on the first screen (1280 x 800); a click on a column sorts; every
    link of the table of contents has its target."""
    chromium = shutil.which("chromium")
    if chromium is None:
        if os.environ.get("REQUIRE_BROWSER") == "1":
            pytest.fail("chromium is required (REQUIRE_BROWSER=1) but not installed")
        pytest.skip("chromium not installed (CI installs it and sets REQUIRE_BROWSER=1)")
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_FLAGS)
        page = browser.new_page(viewport=FIRST_SCREEN)
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto((report_dir / "report.html").as_uri())
        widths = page.eval_on_selector_all("img", "imgs => imgs.map(i => i.naturalWidth)")
        tables = page.eval_on_selector_all("table", "ts => ts.map(t => t.rows.length)")
        boxes = {sel: page.locator(sel).bounding_box() for sel in ("#leaderboard", "#headline")}
        targets = page.eval_on_selector_all(
            "nav a", "as => as.map(a => !!document.getElementById(a.hash.slice(1)))"
        )
        median = "#leaderboard th:nth-child(5)"
        first_cells = "ts => ts[0].tBodies[0].rows[0].cells[0].textContent"
        page.click(median)  # ascending: the fastest first
        fastest = page.eval_on_selector_all("#leaderboard", first_cells)
        page.click(median)  # descending
        slowest = page.eval_on_selector_all("#leaderboard", first_cells)
        order = page.eval_on_selector(median, "th => th.dataset.order")
        browser.close()
    assert len(widths) >= 12 and all(w > 0 for w in widths), widths
    assert len(tables) >= 4 and all(n > 1 for n in tables), tables
    assert errors == []
    for sel, box in boxes.items():
        assert box is not None and _within(box, FIRST_SCREEN), (sel, box)
    assert targets and all(targets)
    md = (report_dir / "report.md").read_text()
    board = md[md.index("## Leaderboard") : md.index("## The paper's claims checked")]
    rows = [line.split(" | ")[0].strip("| ") for line in board.splitlines()
            if line.startswith("| pmp") or line.startswith("| ipopt")]  # fmt: skip
    assert (fastest, slowest, order) == (rows[0], rows[-1], "desc")


def test_speed_targets_table_says_met_or_missed(report_dir: Path) -> None:
    import pandas as pd

    from reports.render import speed_target_table

    nan = float("nan")
    rows = [  # solver, label, scenario, weights, median ms, target (its spec's), peer
        ("pmp", "pmp", "paper", "logistic", 0.2, 0.5, False),
        ("pmp", "pmp", "paper-ff", "fixed", 0.4, 0.5, False),
        ("sqp", "sqp", "paper", "logistic", 1.9, 1.5, False),
        ("sqp", "sqp", "line", "logistic", 0.1, 1.5, False),
        ("sqp", "sqp[qp=daqp-condensed]", "paper", "logistic", 1.2, 1.5, False),
        ("sqp", "sqp", "paper", "stabilizing", 0.1, 1.5, False),
        ("dompc", "dompc", "paper", "fixed", 6.0, nan, True),
        ("fatrop", "fatrop", "paper", "fixed", 0.6, 0.5, True),
    ]
    t = pd.DataFrame(rows, columns=["solver", "solver_label", "scenario", "policy",
                                    "solve_median_ms", "speed_target_ms",
                                    "solver_peer"]).assign(status="ok")  # fmt: skip
    table = speed_target_table(t)
    assert table is not None
    by = {r[0]: r for r in table["rows"]}
    assert set(by) == {"pmp", "sqp", "sqp[qp=daqp-condensed]", "fatrop"}  # no dompc
    # no core time in these runs: "-" (the solver reports none)
    assert by["pmp"][1:] == ["2", "0.300", "-", "0.5", "met", "0.50"]  # 0.3 ms / fatrop's 0.6
    assert by["sqp"][1:] == ["1", "1.900", "-", "1.5", "missed (1.27x the target)", "3.17"]
    assert by["sqp[qp=daqp-condensed]"][5] == "met"
    assert by["fatrop"][5] == "missed (1.20x the target)"
    assert (
        "fastest peer in these runs (of the peers that solved all of them): fatrop, 0.600 ms"
        in table["title"]
    )
    assert "Speed against the targets" in (report_dir / "report.md").read_text()


def test_speed_targets_come_from_the_one_worker_runs_when_present(tmp_path: Path) -> None:
    import pandas as pd

    from reports.render import SPEED_RUN_CONDITIONS, STUDY_RUN_CONDITIONS, _speed_targets

    config = tmp_path / "speed.toml"
    config.write_text('solvers = ["pmp"]\nscenarios = ["paper"]\nsteps = 10\n'
                      'policies = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    run_suite(list(load_suite_config(config).cases), tmp_path / "speed", workers=1)
    columns = ["solver", "solver_label", "scenario", "policy", "solve_median_ms",
               "speed_target_ms"]  # fmt: skip
    study = pd.DataFrame([("pmp", "pmp", "paper", "logistic", 9.0, 0.5)], columns=columns)
    study = study.assign(status="ok")
    table = _speed_targets(tmp_path, study)
    assert table is not None and SPEED_RUN_CONDITIONS in table["title"]
    assert table["rows"][0][0] == "pmp" and float(table["rows"][0][2]) < 9.0  # the real run
    fallback = _speed_targets(tmp_path / "nowhere", study)
    assert fallback is not None and STUDY_RUN_CONDITIONS in fallback["title"]
    assert fallback["rows"][0][2] == "9.000"


def test_titles_name_the_scenarios_and_the_runs_at_a_time_the_store_holds() -> None:
    """A suite of the paper scenario alone, one run at a time, is described as such (not as
    the paper's two scenarios on two workers)."""
    import pandas as pd

    from reports.common import paper_scenarios_text, side_by_side

    one = pd.DataFrame({"scenario": ["paper", "paper"], "runs_side_by_side": [1.0, 1.0]})
    both = pd.DataFrame({"scenario": ["paper", "paper-ff"], "runs_side_by_side": [2.0, 1.0]})
    assert paper_scenarios_text(one) == "the paper's scenario paper"
    assert paper_scenarios_text(both) == "the paper's two scenarios"
    assert side_by_side(one) == "1 run at a time"
    assert side_by_side(both) == "1 to 2 runs at a time"
    assert side_by_side(one.drop(columns="runs_side_by_side")).startswith("an unrecorded")
