"""Render a suite's results folder into report.md and a self-contained report.html.

Reads only what the suite stored (results.csv, runs/*.parquet, environment.json and the
optional files of the other commands); never runs a solver. The report leads with the
answer: what was compared, the leaderboard and the headline figure, then the paper's claims
checked, the paper's figures, the details (the paper's scenarios first), the environment
with the stage timings, and the limitations. Sections come in a fixed order and numbers in
fixed formats, so that two reports of the same results diff cleanly; dates appear only in
the environment section.
"""

from __future__ import annotations

import base64
import concurrent.futures as cf
import math
import multiprocessing
import re
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import pandas as pd
from jinja2 import Environment, FileSystemLoader, select_autoescape

from benchmarks.harness.io import atomic_write_text
from benchmarks.harness.outcome import STOPPED
from benchmarks.harness.store import StoreError, load_environment, load_results, load_trace
from benchmarks.policies.kinds import SOLVING_POLICIES
from benchmarks.studies.horizon import HORIZON_CSV
from benchmarks.studies.pareto import PARETO_CSV, PARETO_DIR, PARETO_MARKS_CSV
from benchmarks.studies.precision import PRECISION_CSV
from formulations.scenario import Scenario
from reports import figures, headline, solver_checks
from reports.analysis import leaderboard_points
from reports.answer_scope import scoped_solver_answer
from reports.claims import paper_claims, verdict_counts
from reports.common import (
    PAPER_SCENARIOS,
    prepare,
    scenario_order,
    scenarios_of,
    with_durations,
)
from reports.first_state import below_reference, disagreement_answer
from reports.leaderboard import AGREEMENT, GAP_FLOOR, leaderboard
from reports.realtime import (
    nominal_runs,
    realtime_findings,
    realtime_limitations,
    realtime_tables,
    split_deadline_runs,
)
from reports.sections import adjusted, placed
from reports.sections.horizon import horizon_table
from reports.speed_tables import (
    SPEED_DIR,
    SPEED_RUN_CONDITIONS,
    STUDY_RUN_CONDITIONS,
    _speed_targets,
    export_timing_table,
    peer_findings,
    peer_table,
    speed_target_table,
)
from reports.stopped import mark_tables, solver_marks, stopped_limitations, stopped_table
from reports.study_description import (
    problem_brief,
    weighting_answer,
    weighting_glosses,
    what_was_compared,
)
from reports.tables import (
    environment_table,
    limit_table,
    limitations,
    pareto_tables,
    policy_tables,
    rankings,
    robustness_tables,
    stage_table,
    study_limitations,
    summary_tables,
    untimed_runs,
)
from reports.vehicles import vehicle_leaderboards, with_vehicles

__all__ = ["SPEED_RUN_CONDITIONS", "STUDY_RUN_CONDITIONS", "_speed_targets",
           "export_timing_table", "peer_table", "render_report", "speed_target_table"]  # fmt: skip

TEMPLATES = Path(__file__).resolve().parent / "templates"
Traces = Callable[[str], pd.DataFrame | None]

CAPTIONS = {
    "headline": "Each marker is one solver on the leaderboard's runs: further left is faster "
    "(median step time), lower agrees more with the reference solver's closed loop (the "
    "relative gap of the path RMS: agreement, not accuracy). The label gives the solver's "
    "path RMS after convergence (median over the runs, mm): how closely it follows the "
    "path, which a solver that agrees less may do better than the reference. Markers on "
    "the dotted floor agree to better than {floor:.0e}; a "
    "real-time variant, one iteration per sampling instant, trades that agreement for "
    "speed, and a converged solver sits higher where it stopped at another local minimum "
    "than the reference{where}. The "
    "gap has no sign: a path RMS below the reference's counts as far as one above it. A "
    "hollow marker is a solver some of whose runs were not a success; its label gives its "
    "success rate.",
    "fig1": "Look at how soon each beta's track meets the dashed path: a larger beta should "
    "meet it sooner (section IV-C); one panel per solver.",
    "fig1_one_beta": "Look at how soon the track (logistic beta = {beta:g}) meets the dashed "
    "path, one panel per solver; a study of several betas shows whether a larger one meets "
    "it sooner (section IV-C).",
    "fig2": "The surge against the dashed desired speed u_r: whether it settles on it (with "
    "the cost as printed it stays below; paper-ff removes that bias).",
    "fig3": "The inputs against their dotted bounds over the first 5 s: a line along a bound "
    "is an active constraint; none should cross.",
    "fig4": "The logistic weight alpha: near 1 while the path error is large (path first), "
    "falling towards 0.5 as the vehicle reaches the path; a larger beta holds it up longer.",
    "error": "The path error on a log scale against the 5 cm radius: where a line drops "
    "below it for good is that run's convergence time.",
    "gallery": "Each scenario's path (dashed) and every solver's track from its start (dot), "
    "logistic beta = 1: look for tracks that leave the path or never reach it.",
    "solve_times": "Per solver, the warm-started step times of all its runs (box: quartiles, "
    "whiskers 5-95 %); the red line is the sampling period, beyond which a step misses real "
    "time.",
    "horizon": "Median step time against the horizon N, log-log: a slope of 1 is linear "
    "growth; compare each solver's slope with the O(N) Riccati PMP's.",
    "objectives": "Each run's mean predicted J1 against J2: lower left is better on both; the "
    "weightings spread along the trade-off.",
    "pareto": "The front of J1 against J2 at the initial state, one line per solver; the "
    "marks show where the fixed and logistic weights land on it; a red circle is a point "
    "another point dominates (a solve short of its optimum).",
    "value": "The value V(t) per weight policy: the stabilizing weight should keep it from "
    "rising; compare with logistic beta = 10.",
    "monte_carlo": "Convergence times over the seeded initial conditions per scenario and "
    "solver; red crosses at the run's duration ({duration}) never converged.",
    "precision": "Per solver, one line through its accuracy settings: further left is more "
    "accurate, lower is faster; a line that turns up without moving left buys time for no "
    "accuracy, and the dashed worst case shows whether the median hides outliers.",
}
"""What to look at in each figure (the figure's caption)."""
HEADLINE_TITLE = "Speed against agreement with the reference's closed loop"
TITLE = ("MO-MPC path-following benchmark: which solver, how fast, how close to the "
         "reference solver's closed loop")  # fmt: skip
"""The report's title: what it measures (agreement with the reference's closed loop, not
accuracy; the path RMS is in the leaderboard)."""


@cache
def _image_data(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _figure(root: Path, title: str, caption: str, path: Path, ident: str = "") -> dict[str, str]:
    return {"title": title, "caption": caption, "file": str(path.relative_to(root)),
            "data": _image_data(path), "id": ident}  # fmt: skip


def headline_figure(t: pd.DataFrame, root: Path, first_state: bool = False
                    ) -> dict[str, str] | None:  # fmt: skip
    """Median step time against the agreement with the reference, one marker per solver
    (``first_state``: the report answers whether the solvers agree at the first state,
    which the caption then points to)."""
    points = leaderboard_points(t)
    if not any(math.isfinite(p["gap"]) for p in points):  # no reference solver among the runs
        return None
    path = headline.headline(points, GAP_FLOOR, root / "figures", AGREEMENT)
    where = " (the first state's answer above says where)" if first_state else ""
    caption = CAPTIONS["headline"].format(floor=GAP_FLOOR, where=where)
    return _figure(root, HEADLINE_TITLE, caption, path, "headline")


def paper_figures(t: pd.DataFrame, root: Path, traces: Traces, scenarios: dict[str, Scenario]
                  ) -> list[dict[str, str]]:  # fmt: skip
    """The paper's Fig. 1-4 and the path error, per paper scenario in the study."""
    out_dir, made = root / "figures", []
    for name in [s for s in scenario_order(t.scenario) if s in PAPER_SCENARIOS]:
        sub, sc = t[t.scenario == name], scenarios[name]
        made += [
            _figure(root, f"Fig. 1, {name}: trajectories", _fig1_caption(sub, name),
                    figures.trajectories(sub, traces, sc, out_dir)),
            _figure(root, f"Fig. 2, {name}: surge velocity", CAPTIONS["fig2"],
                    figures.surge(sub, traces, sc, out_dir)),
            _figure(root, f"Fig. 3, {name}: inputs and bounds", CAPTIONS["fig3"],
                    figures.inputs(sub, traces, sc, out_dir)),
            _figure(root, f"Fig. 4, {name}: weight alpha", CAPTIONS["fig4"],
                    figures.weights(sub, traces, name, out_dir)),
            _figure(root, f"Path error, {name}", CAPTIONS["error"],
                    figures.path_error(sub, traces, name, out_dir)),
        ]  # fmt: skip
    return made


def _paper_figures_from_store(t: pd.DataFrame, root: Path, scenarios: dict[str, Scenario]
                              ) -> list[dict[str, str]]:  # fmt: skip
    """:func:`paper_figures` with the traces read from ``root`` (what the report's second
    process runs)."""
    return paper_figures(t, root, _traces(root), scenarios)


def _more_figures_from_store(t: pd.DataFrame, mc: pd.DataFrame, root: Path,
                             scenarios: dict[str, Scenario]) -> list[dict[str, str]]:  # fmt: skip
    """:func:`more_figures` with the traces read from ``root`` (what the report's third
    process runs)."""
    return more_figures(t, mc, root, _traces(root), scenarios)


def _traces(root: Path) -> Traces:
    """The runs' traces of ``root`` by hash, each read once."""
    return cache(lambda h: load_trace(root, h))


def _fig1_caption(runs: pd.DataFrame, scenario: str) -> str:
    betas = figures.logistic_betas(runs, scenario)
    return CAPTIONS["fig1_one_beta"].format(beta=betas[0]) if len(betas) == 1 else CAPTIONS["fig1"]


def _durations(runs: pd.DataFrame) -> str:
    """The runs' durations for a caption: ``20 s``, ``6 s or 20 s``."""
    if "duration_s" not in runs:
        return "its end"
    values = sorted({float(v) for v in runs.duration_s.dropna()})
    return " or ".join(f"{v:g} s" for v in values) or "its end"


def more_figures(t: pd.DataFrame, mc: pd.DataFrame, root: Path, traces: Traces,
                 scenarios: dict[str, Scenario]) -> list[dict[str, str]]:  # fmt: skip
    """The study's other figures: scenarios beyond the paper, step times, work-precision,
    horizon, J1 and J2, the Pareto fronts, the value per policy and the Monte-Carlo
    convergence times."""
    out_dir, made = root / "figures", []
    beyond = t[~t.scenario.isin(PAPER_SCENARIOS)]
    if not beyond.empty:
        made.append(
            _figure(
                root,
                "Scenarios beyond the paper: trajectories (logistic beta = 1)",
                CAPTIONS["gallery"],
                figures.scenario_gallery(beyond, traces, out_dir, scenarios),
            )
        )
    made.append(_figure(root, "Solve time per step", CAPTIONS["solve_times"],
                        figures.solve_times(t, traces, out_dir)))  # fmt: skip
    precision = root / PRECISION_CSV
    if precision.is_file():
        made.append(_figure(root, "Work-precision over the certified set (median solve time "
                            "against the median and maximum error per accuracy setting)",
                            CAPTIONS["precision"],
                            figures.work_precision(pd.read_csv(precision), out_dir)))  # fmt: skip
    horizon = root / HORIZON_CSV
    if horizon.is_file():
        made.append(_figure(root, "Solve time against the horizon N", CAPTIONS["horizon"],
                            figures.horizon(pd.read_csv(horizon), out_dir)))  # fmt: skip
    made.append(_figure(root, "J1 against J2", CAPTIONS["objectives"],
                        figures.objectives(t, traces, out_dir)))  # fmt: skip
    for scenario in scenario_order(t.scenario):
        front = root / PARETO_DIR / scenario / PARETO_CSV
        if front.is_file():
            marks = pd.read_csv(front.with_name(PARETO_MARKS_CSV))
            path = figures.pareto_figure(pd.read_csv(front), marks, scenario,
                                         out_dir / f"pareto_{scenario}.png")  # fmt: skip
            made.append(_figure(root, f"Pareto front at the initial state, {scenario}",
                                CAPTIONS["pareto"], path))  # fmt: skip
        if t[(t.scenario == scenario) & t.policy.isin(SOLVING_POLICIES)].size:
            made.append(_figure(root, f"Value function per weight policy, {scenario}",
                                CAPTIONS["value"], figures.value_traces(t, traces, scenario,
                                                                        out_dir)))  # fmt: skip
    if not mc.empty:
        made.append(_figure(root, "Monte-Carlo convergence times per scenario and solver",
                            CAPTIONS["monte_carlo"].format(duration=_durations(mc)),
                            figures.convergence_distribution(mc, out_dir)))  # fmt: skip
    return made


def contents(context: dict[str, Any]) -> list[tuple[str, str]]:
    """(anchor, title) of the sections the report holds, in order (its table of contents)."""
    entries = [("leaderboard", "Leaderboard"), ("claims", "The paper's claims checked"),
               ("paper-figures", "The paper's figures"),
               ("stopped-runs", "Runs that did not finish"), ("details", "Details")]  # fmt: skip
    present = {"claims": context["claims"], "paper-figures": context["paper_figures"],
               "stopped-runs": context.get("stopped")}  # fmt: skip
    out = [(a, t) for a, t in entries if present.get(a, True)]
    return [*out, ("environment", "Environment and stage timings"),
            ("limitations", "Known limitations")]  # fmt: skip


def markdown_anchor(heading: str) -> str:
    """The anchor a Markdown viewer gives a heading: lower case, punctuation dropped,
    spaces as hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def report_context(root: Path) -> dict[str, Any]:
    """Everything the templates render, computed from ``root``'s stored results."""
    table = load_results(root)
    if table.empty:
        raise StoreError(f"{root}: no results to report (run the suite first)")
    if table.status.isin(STOPPED).all():
        stopped = ", ".join(f"{k}: {s}" for k, s in zip(table.key, table.status, strict=True))
        raise StoreError(f"{root}: every run stopped before its end ({stopped}): nothing to "
                         "report; results.csv holds each one's reason, --rerun-failed runs "
                         "them again")  # fmt: skip
    prepared = prepare(table)
    scenarios = scenarios_of(prepared, root)
    prepared = with_vehicles(with_durations(prepared, scenarios), scenarios)
    t, mc = prepared[~prepared.monte_carlo], prepared[prepared.monte_carlo]
    if t.empty:
        raise StoreError(f"{root}: only Monte-Carlo runs; the report needs the nominal study")
    # runs in deadline mode go to the real-time section; where a case has no free run, its
    # deadline run stands in for it in the free-running study if the deadline never acted
    free, held = split_deadline_runs(t)
    mc_free, mc_held = split_deadline_runs(mc)
    t, acted = nominal_runs(free, held)
    t = adjusted(t, root)
    timing = (pd.concat([free, mc_free]), pd.concat([held, mc_held]))
    traces = _traces(root)
    # the figures (most of the report's time, all of it matplotlib) are drawn in two more
    # processes meanwhile, each paper scenario's as one task and the others as another;
    # with two paper scenarios or more, this process draws the last one's after its
    # tables; an error there is raised here
    names = [s for s in scenario_order(t.scenario) if s in PAPER_SCENARIOS]
    mine = names[-1:] if len(names) > 1 else []
    with cf.ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        papers = [pool.submit(_paper_figures_from_store, t[t.scenario == name], root, scenarios)
                  for name in names if name not in mine]  # fmt: skip
        more = pool.submit(_more_figures_from_store, t, mc, root, scenarios)
        context = _context(root, t, mc, timing, acted, held, traces, scenarios)
        drawn = [paper_figures(t[t.scenario == name], root, traces, scenarios) for name in mine]
        context["paper_figures"] = [f for p in papers for f in p.result()] + [
            f for figs in drawn for f in figs
        ]
        context["more_figures"] = more.result()
    context["limitations"] = (
        limitations(
            t, speed_runs=(root / SPEED_DIR).is_dir(), untimed=untimed_runs(t, mc, timing[1])
        )
        + realtime_limitations(*timing)
        + study_limitations(horizon_table(root), context["stages"])
        + stopped_limitations(prepared)
    )
    mark_tables(context, solver_marks(prepared))
    context["stopped"] = stopped_table(prepared)
    context["toc"] = contents(context)
    return context


def _context(root: Path, t: pd.DataFrame, mc: pd.DataFrame,
             timing: tuple[pd.DataFrame, pd.DataFrame], acted: Any, held: pd.DataFrame,
             traces: Traces, scenarios: dict[str, Scenario]) -> dict[str, Any]:  # fmt: skip
    """The report's context but the figures and the limitations."""
    claims = paper_claims(t, root, scenarios)
    compared = what_was_compared(t, mc, scenarios, len(held), acted)
    weightings, gloss = weighting_answer(t, scenarios), weighting_glosses(t)
    if weightings:  # the labels glossed where the first screen first names them
        weightings += f" {gloss}"
    else:
        compared += f" {gloss}"
    context: dict[str, Any] = {
        "title": TITLE, "n_runs": len(t), "compared": compared,
        "solver_answer": scoped_solver_answer(
            t, root, frozenset(below_reference(t, traces, scenarios))),
        "weighting_answer": weightings,
        "first_state": (first := disagreement_answer(t, traces, scenarios, root)),
        "headline": headline_figure(t, root, bool(first)),
        "claims": claims, "verdicts": verdict_counts(claims),
        "problem": problem_brief(t, scenarios),
        "ranking": rankings(t), "speed_targets": _speed_targets(root, t),
        "export_timing": export_timing_table(root, t),
        "peer_findings": peer_findings(t),
        "sections": placed(root, t),
        "realtime": realtime_tables(*timing), "realtime_findings": realtime_findings(*timing),
        "realtime_study": not timing[1].empty,
        "conformance": solver_checks.conformance_table(root),
        "conformance_loops": solver_checks.conformance_loops_table(root),
        "precision": solver_checks.precision_table(root),
        "policies": policy_tables(t), "pareto": pareto_tables(root),
        "robustness": robustness_tables(mc), "limit": limit_table(root, t),
        "summaries": summary_tables(t),
        "environment": environment_table(load_environment(root)), "stages": stage_table(root),
    }  # fmt: skip
    boards = vehicle_leaderboards(t, root)
    context["leaderboard"] = boards[0] if boards else leaderboard(t, root)
    context["more_leaderboards"] = boards[1:] if boards else []
    return context


@cache
def environments() -> tuple[Environment, Environment]:
    """The reports' one Jinja set-up over reports/templates: (Markdown, HTML); Markdown
    as written, with the ``slug`` filter (:func:`markdown_anchor`), HTML autoescaped."""
    md_env = Environment(loader=FileSystemLoader(TEMPLATES), autoescape=False,
                         keep_trailing_newline=True)  # fmt: skip
    md_env.filters["slug"] = markdown_anchor
    # autoescape every HTML template (".html.j2" would escape select_autoescape's check)
    html_env = Environment(loader=FileSystemLoader(TEMPLATES),
                           autoescape=select_autoescape(default=True))  # fmt: skip
    return md_env, html_env


def write_documents(root: Path, stem: str, context: dict[str, Any]) -> tuple[Path, Path]:
    """Render templates ``stem``.md.j2 and ``stem``.html.j2 with ``context`` into
    ``root``/report.md and ``root``/report.html; returns their paths."""
    md_env, html_env = environments()
    md_path, html_path = root / "report.md", root / "report.html"
    atomic_write_text(md_path, md_env.get_template(f"{stem}.md.j2").render(**context))
    atomic_write_text(html_path, html_env.get_template(f"{stem}.html.j2").render(**context))
    return md_path, html_path


def render_report(root: Path) -> tuple[Path, Path]:
    """Write ``root``/report.md and ``root``/report.html for the suite's results in
    ``root``; returns their paths."""
    return write_documents(root, "report", report_context(root))
