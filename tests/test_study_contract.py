"""The study contract: a study added the way a user adds one, its module (the study and the
names of the files it writes) and its report section, with no other file of the project
edited, is run by ``bench``, listed with its files and rendered in the report."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest

import benchmarks.studies as study_package
import reports.sections as section_package
from benchmarks.harness.suite import run_suite
from benchmarks.harness.suite_config import load_suite_config
from benchmarks.studies.bench import bench_stages
from benchmarks.studies.registry import describe, select_studies, studies
from reports.render import render_report
from reports.sections import sections

STUDY = '''"""Counts the stored runs (a study a user adds)."""

from benchmarks.studies.contract import Study

TALLY_CSV = "tally.csv"
"""One row per scenario: how many runs it holds."""

STUDIES = (
    Study("tally", "tally", "the stored runs per scenario",
          lambda d: (("tally", "--out", d),), (TALLY_CSV,), order=55),
)
'''

SECTION = '''"""The tally study's table, from its file."""

import pandas as pd

from benchmarks.studies.tally import TALLY_CSV
from reports.common import table
from reports.sections import Section


def _build(root, runs):
    path = root / TALLY_CSV
    if not path.is_file():
        return []
    rows = pd.read_csv(path)
    return [table("Runs per scenario", list(rows.columns), rows.values.tolist(), "tally")]


SECTION = Section("tally", "Runs tallied per scenario", "studies", _build)
'''


@pytest.fixture
def tally(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """The tally study's module and section written to ``tmp_path``, in folders that the
    two packages search as their own (as a module added to the repository's folders)."""
    (tmp_path / "studies").mkdir()
    (tmp_path / "studies" / "tally.py").write_text(STUDY, encoding="utf-8")
    (tmp_path / "sections").mkdir()
    (tmp_path / "sections" / "tally.py").write_text(SECTION, encoding="utf-8")
    monkeypatch.setattr(study_package, "__path__", [*study_package.__path__,
                                                    str(tmp_path / "studies")])  # fmt: skip
    monkeypatch.setattr(section_package, "__path__", [*section_package.__path__,
                                                      str(tmp_path / "sections")])  # fmt: skip
    studies.cache_clear()
    sections.cache_clear()
    yield
    for name in ("benchmarks.studies.tally", "reports.sections.tally"):
        sys.modules.pop(name, None)
    studies.cache_clear()
    sections.cache_clear()


def test_the_studies_of_the_repository_alone_have_no_tally() -> None:
    """Without the fixture, the study is unknown (the fixture is what adds it)."""
    assert "tally" not in [s.name for s in studies()]
    assert "tally" not in [s.name for s in sections()]


@pytest.mark.usefixtures("tally")
def test_a_study_added_in_its_own_module_is_listed_with_its_files_and_run() -> None:
    (study,) = select_studies("tally")
    assert study.files == ("tally.csv",)
    assert "writes OUT/tally.csv" in describe([study], "OUT")
    found = studies()
    at = [s.name for s in found].index("tally")
    assert found[at - 1].order <= 55 <= found[at + 1].order  # in its place in the order
    (stage,) = bench_stages(Path("OUT"), only="tally")
    assert stage.commands == (("tally", "--out", "OUT"),)


@pytest.mark.usefixtures("tally")
def test_its_section_is_found_and_left_out_without_its_file(tmp_path: Path) -> None:
    (section,) = [s for s in sections() if s.name == "tally"]
    assert section.place == "studies" and section.title == "Runs tallied per scenario"
    root = tmp_path / "out"
    root.mkdir()
    assert section.build(root, pd.DataFrame()) == []
    pd.DataFrame({"scenario": ["paper"], "runs": [2]}).to_csv(root / "tally.csv", index=False)
    (found,) = section.build(root, pd.DataFrame())
    assert found["rows"] == [["paper", 2]]


@pytest.mark.usefixtures("tally")
def test_the_report_renders_the_added_section(tmp_path: Path) -> None:
    config = tmp_path / "c.toml"
    config.write_text('solvers = ["pmp"]\nscenarios = ["paper"]\nsteps = 5\n'
                      'policies = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip
    out = tmp_path / "out"
    run_suite(list(load_suite_config(config).cases), out, workers=1)
    pd.DataFrame({"scenario": ["paper"], "runs": [1]}).to_csv(out / "tally.csv", index=False)
    render_report(out)
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "### Runs tallied per scenario" in md
    assert "| paper | 1 |" in md
