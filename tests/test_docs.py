"""The documentation in docs/ stays true where a machine can check it: every name, key and
default it lists against the code, its examples against the parsers, its links against
its headings; and nothing in the repository points to a document outside it."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.cli.main import COMMANDS, build_parser
from benchmarks.harness.cases import CaseConfig
from benchmarks.harness.environment import code_stamp
from benchmarks.harness.run_task import Task, execute_case, run_hash
from benchmarks.harness.suite_config import _KEYS, CONFIG_DIR, load_suite_config
from benchmarks.harness.trace import STEP_COLUMNS
from benchmarks.policies.policy_spec import logistic
from formulations.paths import PATH_KINDS
from formulations.scenario import (
    _TOP_KEYS,
    NAMED_SCENARIOS,
    CostWeights,
    InputBounds,
    PlantDisturbance,
    Scenario,
    load_scenario,
)
from formulations.vehicle import VehicleParams
from solvers.registry import REGISTRY

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = ("README.md", "problem.md", "solvers.md", "scores.md", "scenarios.md", "outputs.md",
         "cli.md", "timing.md", "bench.md", "perf-gate.md", "adding-a-solver.md")  # fmt: skip
README = ROOT / "README.md"
README_LINES = 150
"""The README's length at most (the details are in docs/)."""
FIGURE_BYTES = 300_000
"""The README's pictures at most (each)."""


def page(name: str) -> str:
    return (DOCS / name).read_text(encoding="utf-8")


def section(text: str, heading: str) -> str:
    """The text under the Markdown heading ``heading`` (any level) up to the next heading of
    the same or a higher level."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        m = re.match(r"^(#+) (.*)$", line)
        if m and m.group(2).strip() == heading:
            level = len(m.group(1))
            body = []
            for rest in lines[i + 1 :]:
                n = re.match(r"^(#+) ", rest)
                if n and len(n.group(1)) <= level:
                    break
                body.append(rest)
            return "\n".join(body)
    raise AssertionError(f"no heading {heading!r}")


def table_rows(text: str) -> dict[str, list[str]]:
    """Rows of the Markdown tables in ``text`` whose first cell is one code span, by its
    content: ``| `key` | a | b |`` -> {"key": ["a", "b"]}."""
    rows = {}
    for line in text.splitlines():
        m = re.match(r"^\| `([^`]+)` \|(.*)\|\s*$", line)
        if m:
            rows[m.group(1)] = [c.strip() for c in re.split(r"(?<!\\)\|", m.group(2))]
    return rows


def number(cell: str) -> float:
    return float(cell.strip("` "))


def vector(cell: str) -> list[float]:
    value = json.loads(cell.strip("` "))
    return [float(v) for v in value]


def code_spans(text: str) -> set[str]:
    return set(re.findall(r"`([^`\n]+)`", text))


def test_every_page_exists_and_the_readme_links_them() -> None:
    index = page("README.md")
    readme = README.read_text(encoding="utf-8")
    for name in PAGES[1:]:
        assert (DOCS / name).is_file()
        assert f"]({name}" in index
        assert f"](docs/{name}" in readme


def test_the_readme_is_short_and_opens_with_the_two_commands() -> None:
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= README_LINES
    first = re.search(r"```sh\n(.*?)```", text, re.S)
    assert first is not None
    commands = [line.split()[:2] for line in first.group(1).splitlines()]
    assert commands == [["make", "bench"], ["make", "test"]]
    # the timing protocol in one line, with its link
    assert "timing protocol" in text and "](docs/timing.md)" in text


def test_the_readme_shows_the_report_figures_it_can_regenerate() -> None:
    """The headline figure and Fig. 1 are committed under docs/figures/, small, shown in the
    README, and the ones `report --figures-to` copies (make figures)."""
    from reports.figures import README_FIGURES

    text = README.read_text(encoding="utf-8")
    shown = re.findall(r"!\[[^\]]*\]\((docs/figures/[^)]+)\)", text)
    assert sorted(shown) == sorted(f"docs/figures/{name}" for name in README_FIGURES)
    for rel in shown:
        path = ROOT / rel
        assert path.is_file(), rel
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", rel
        assert path.stat().st_size < FIGURE_BYTES, rel
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert "--figures-to docs/figures" in makefile and "make figures" in text


def test_every_readme_command_parses() -> None:
    """Each ``python -m benchmarks`` line of the README's shell blocks is a command line the
    parser takes as written (its options and their values)."""
    parser = build_parser()
    lines = [line for block in re.findall(r"```sh\n(.*?)```", README.read_text(), re.S)
             for line in block.splitlines() if "-m benchmarks " in line]  # fmt: skip
    assert len(lines) >= 6
    for line in lines:
        words = shlex.split(line, comments=True)
        args = words[words.index("benchmarks") + 1 :]
        try:
            parser.parse_args(args)
        except SystemExit as exc:  # argparse's exit on a bad command line
            raise AssertionError(f"README: {line}") from exc


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = heading.strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


@pytest.mark.parametrize("name", [*PAGES, "../README.md"])
def test_relative_links_resolve(name: str) -> None:
    """Every relative link points to a file of the repository and, with #anchor, to one of
    its headings."""
    source = (DOCS / name).resolve()
    text = source.read_text(encoding="utf-8")
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"^[a-z]+://", target):
            continue
        file, _, anchor = target.partition("#")
        dest = (source.parent / file).resolve() if file else source
        assert dest.exists(), f"{name}: broken link {target}"
        if anchor:
            headings = re.findall(r"^#+ (.*)$", dest.read_text(encoding="utf-8"), re.M)
            assert anchor in {_slug(h) for h in headings}, f"{name}: no anchor {target}"


def test_every_named_scenario_is_documented_as_the_code_defines_it() -> None:
    rows = table_rows(section(page("scenarios.md"), "Named scenarios"))
    assert set(rows) == set(NAMED_SCENARIOS)
    for name, make in NAMED_SCENARIOS.items():
        scenario = make()
        penalty, _, state, _ = rows[name]
        assert penalty == f"`{scenario.input_penalty}`", name
        assert vector(state) == list(scenario.initial_state), name
        # "All but vehicle-supply and vehicle-otter have the paper's vehicle, weights,
        # bounds, dt, N, T, u_r and plant substeps."
        if name in ("vehicle-supply", "vehicle-otter"):
            continue
        paper = NAMED_SCENARIOS["paper"]()
        for key in ("vehicle", "cost_weights", "bounds", "dt", "horizon", "duration_s", "surge_ref",
                    "plant_substeps"):  # fmt: skip
            assert getattr(scenario, key) == getattr(paper, key), (name, key)


def test_scenario_file_keys_and_defaults() -> None:
    text = page("scenarios.md")
    top = table_rows(section(text, "Top-level keys"))
    tables = {"path", "vehicle", "plant_vehicle", "cost_weights", "bounds", "plant"}
    assert set(top) | tables == set(_TOP_KEYS)
    default = Scenario()
    for key in ("dt", "horizon", "duration_s", "surge_ref", "plant_substeps"):
        assert number(top[key][2]) == getattr(default, key), key
    assert top["input_penalty"][2] == f"`{default.input_penalty}`"
    assert vector(top["initial_state"][2]) == list(default.initial_state)
    assert top["base"][2] == "`paper`"
    for heading in ("`[path]`", "`[vehicle]` and `[plant_vehicle]`", "`[cost_weights]`",
                    "`[bounds]`", "`[plant]`"):  # fmt: skip
        section(text, heading)
    spans = code_spans(section(text, "`[vehicle]` and `[plant_vehicle]`"))
    assert {f.name for f in dataclasses.fields(VehicleParams)} <= spans
    weights = table_rows(section(text, "`[cost_weights]`"))
    for f in dataclasses.fields(CostWeights):
        assert vector(weights[f.name][1]) == list(getattr(CostWeights(), f.name)), f.name
    bounds = table_rows(section(text, "`[bounds]`"))
    for f in dataclasses.fields(InputBounds):
        assert vector(bounds[f.name][1]) == list(getattr(InputBounds(), f.name)), f.name
    plant = table_rows(section(text, "`[plant]`"))
    assert set(plant) == {f.name for f in dataclasses.fields(PlantDisturbance)}


@pytest.mark.parametrize("kind", sorted(PATH_KINDS))
def test_every_path_kind_and_its_fields(kind: str) -> None:
    """Each path kind has a section listing its constructor fields with their defaults."""
    text = page("scenarios.md")
    assert f"| `{kind}` |" in section(text, "`[path]`")
    rows = table_rows(section(text, f"`{kind}`"))
    cls = PATH_KINDS[kind]
    fields = {f.name: f.default for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    assert set(rows) == set(fields)
    for name, value in fields.items():
        cell = rows[name][2]
        if isinstance(value, tuple):  # the spline's waypoints
            listed = [[float(c) for c in p] for p in json.loads(cell.strip("`"))]
            assert listed == [list(p) for p in value]
        else:
            assert number(cell) == value, (kind, name)


def test_vehicle_coefficients_in_the_problem_page() -> None:
    rows = table_rows(section(page("problem.md"), "Vehicle model"))
    params = VehicleParams()
    for f in dataclasses.fields(VehicleParams):
        assert number(rows[f.name][2]) == getattr(params, f.name), f.name
    text = page("problem.md")
    for name in ("M_x", "M_y", "M_psi"):
        value = getattr(params, name)
        assert f"`{name} = {value:.1f} kg" in text, name


def test_every_registered_solver_is_documented() -> None:
    text = page("solvers.md")
    section(text, "Peers")
    spans = code_spans(text)
    for name, spec in REGISTRY.items():
        if spec.module.startswith("solvers."):  # not a test double
            assert name in spans, name
    peers = table_rows(section(text, "Peers"))
    assert {"ipopt", "dompc"} <= set(peers)


def test_every_command_and_option_is_documented() -> None:
    text = page("cli.md")
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == set(COMMANDS)
    for name, command in sub.choices.items():
        body = section(text, name)
        assert f"python -m benchmarks {name}" in body, name
        for action in command._actions:
            for option in action.option_strings:
                if option not in ("-h", "--help"):
                    assert f"`{option}" in body, (name, option)
    config = section(text, "Suite configuration files")
    assert set(_KEYS) <= set(table_rows(config))
    named = {p.stem for p in CONFIG_DIR.glob("*.toml")}
    assert named == set(table_rows(config)) & named


def _toml_blocks(text: str) -> list[str]:
    return re.findall(r"```toml\n(.*?)```", text, re.S)


def test_scenario_examples_load(tmp_path: Path) -> None:
    blocks = _toml_blocks(page("scenarios.md"))
    assert blocks
    for i, block in enumerate(blocks):
        path = tmp_path / f"example{i}.toml"
        path.write_text(block)
        assert load_scenario(str(path)).name == path.stem


def test_suite_config_examples_load(tmp_path: Path) -> None:
    blocks = _toml_blocks(page("cli.md"))
    assert blocks
    for i, block in enumerate(blocks):
        path = tmp_path / f"example{i}.toml"
        path.write_text(block)
        assert load_suite_config(path).cases


def test_every_summary_key_and_step_column_is_documented(tmp_path: Path) -> None:
    """The keys that ``run`` writes (a 3-step run) and the columns of steps.csv."""
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "run", "--solver", "ipopt",
                           "--policy", "logistic", "--beta", "1", "--steps", "3",
                           "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    spans = code_spans(page("outputs.md"))
    assert set(summary) - spans == set()
    assert set(summary["case"]) - spans == set()
    assert {f.name for f in dataclasses.fields(CaseConfig)} <= spans
    assert set(STEP_COLUMNS) - spans == set()


def test_every_results_column_is_documented() -> None:
    """The row and the trace that a suite stores for one run (3 steps)."""
    case = CaseConfig(solver="ipopt", policy=logistic(1.0), steps=3)
    outcome = execute_case(Task(case, run_hash(case), code_stamp()))
    spans = code_spans(page("outputs.md"))
    assert set(outcome.row) - spans == set()
    assert outcome.trace is not None
    assert set(outcome.trace.columns) - spans == set()


SKIP_DIRS = {".git", ".venv", "build", "__pycache__", ".pytest_cache", ".mypy_cache",
             ".ruff_cache", ".benchmarks", ".hypothesis", ".cache", "out"}  # fmt: skip
OUTSIDE = ("DESIGN" + " section", "DESIGN" + ".md", ".." + "/shared")


def test_nothing_points_to_a_document_outside_the_repository() -> None:
    """The definition is in docs/; no code, docstring, help text or page refers elsewhere."""
    hits = []
    for folder, dirs, files in os.walk(ROOT):
        here = Path(folder)
        dirs[:] = [d for d in dirs if d not in SKIP_DIRS and not d.endswith(".egg-info")
                   and here / d != ROOT / "reports" / "out"]  # fmt: skip
        for name in files:
            data = (here / name).read_bytes()
            rel = (here / name).relative_to(ROOT)
            hits += [f"{rel}: {s}" for s in OUTSIDE if s.encode() in data]
    assert hits == []


def test_numbers_quoted_in_the_problem_page() -> None:
    """The figures the problem page derives from the coefficients."""
    p = VehicleParams()
    assert math.isclose(p.X_u + p.D_u, 268.2)
    assert "268.2 N" in page("problem.md")
    q = CostWeights().Q1
    eps_abs = Scenario().horizon * (q[0] + q[1]) / 2 * 0.01**2
    assert math.isclose(eps_abs, 100.0)
    assert "(100 with the default weights" in page("problem.md")


def test_every_score_of_the_catalogue_is_documented_with_its_unit() -> None:
    """Each score of benchmarks/harness/score_catalogue.py has a row in docs/scores.md (or
    the outcome's in docs/outputs.md); where scores.md gives a unit, it is the catalogue's."""
    from benchmarks.harness.score_catalogue import SCORES

    scores = table_rows(page("scores.md"))
    outputs = table_rows(page("outputs.md"))
    for s in SCORES:
        assert s.name in scores or s.name in outputs, s.name
        if s.name in scores and s.unit:
            assert scores[s.name][-1] == s.unit, (s.name, scores[s.name][-1], s.unit)
