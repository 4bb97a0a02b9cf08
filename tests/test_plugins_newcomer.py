"""A plugin as a newcomer writes it from docs/adding-a-solver.md: a class that wraps a
registered solver created in its ``setup`` (so its ``settings()`` needs the set-up), with
its own option ``qp`` and its own declared ``name``. The suite asks for its settings only
after its set-up, leaves its options alone, labels it by its name, says where it raised,
and the report counts it apart from the registered solvers."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.harness.cases import CaseConfig
from benchmarks.harness.run_task import run_hash
from benchmarks.harness.suite_config import load_suite_config
from benchmarks.policies.policy_spec import fixed
from formulations.errors import ConfigError
from reports.study_description import solver_kinds
from solvers.provenance import solver_identity
from solvers.reference import SolverRef

ROOT = Path(__file__).resolve().parents[1]

WRAPPER = '''"""The registered pmp, created in setup."""
from typing import Any

from solvers.registry import make_solver


class Wrapped:
    """pmp, wrapped."""

    name = "NAME"

    def __init__(self, qp: str = "none", gamma: float = 1e-3) -> None:
        self.qp = qp
        self.gamma = gamma
        self._inner: Any = None

    def setup(self, problem: Any) -> None:
        self._inner = make_solver("pmp", problem, gamma=self.gamma)

    def solve(self, xi0, alpha, warm_start=None, shift=True):
        return self._inner.solve(xi0, alpha, warm_start, shift)

    def reset(self) -> None:
        self._inner.reset()

    def settings(self) -> dict[str, Any]:
        return {"qp": self.qp, "inner": self._inner.settings()}
'''


def plugin(tmp_path: Path, name: str = "my-pmp", file: str = "wrapped.py") -> str:
    """A wrapper plugin declaring ``name``, written to ``tmp_path / file``: its target."""
    path = tmp_path / file
    path.write_text(WRAPPER.replace("NAME", name), encoding="utf-8")
    return f"{path}:Wrapped"


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)  # fmt: skip


def test_a_plugins_settings_are_asked_after_its_setup(tmp_path: Path) -> None:
    """The run's identity does not construct the plugin nor ask its settings (its file and
    options decide it); the run records them after the set-up."""
    target = plugin(tmp_path)
    identity = solver_identity(target, {"qp": "mine"})
    assert "settings" not in identity and identity["source"].startswith("sha256:")
    assert run_hash(CaseConfig(target, fixed(0.5), solver_options={"qp": "mine"}, steps=3))
    out = tmp_path / "run"
    proc = cli("run", "--solver", f"{target}[qp=mine]", "--policy", "fixed", "--alpha", "0.5",
               "--steps", "3", "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = pd.read_json(out / "summary.json", typ="series")
    assert summary["solver_settings"]["qp"] == "mine"
    assert summary["solver_settings"]["inner"]["gamma"] == 1e-3


def test_a_registered_solvers_identity_keeps_its_settings() -> None:
    """The registered solvers' run hashes hold their resolved settings, as before."""
    identity = solver_identity("pmp", {"gamma": 1e-4})
    assert identity["settings"]["gamma"] == 1e-4 and identity["source"] == "repository"


def test_a_plugin_that_raises_says_in_which_method(tmp_path: Path) -> None:
    """One line naming the plugin's method and the line that raised; ``--traceback`` adds
    the traceback before it."""
    path = tmp_path / "broken.py"
    path.write_text(WRAPPER.replace('"inner": self._inner.settings()',
                                    '"inner": self._missing.settings()'))  # fmt: skip
    line = 1 + WRAPPER.splitlines().index('        return {"qp": self.qp, "inner": '
                                          'self._inner.settings()}')  # fmt: skip
    args = ("run", "--solver", f"{path}:Wrapped", "--policy", "fixed", "--alpha", "0.5",
            "--steps", "3", "--out", str(tmp_path / "run"))  # fmt: skip
    proc = cli(*args)
    assert proc.returncode == 3, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == (
        "error: the run raised AttributeError: 'Wrapped' object has no attribute '_missing' "
        f"(in the plugin's settings(), raised at {path} line {line}); --traceback prints its "
        "traceback"
    )
    proc = cli(*args, "--traceback")
    assert proc.returncode == 3
    assert "Traceback (most recent call last)" in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].endswith(f"{path} line {line})")


def test_bad_input_raised_by_what_a_plugin_calls_names_the_plugins_call(tmp_path: Path) -> None:
    """A ConfigError from the solver a plugin wraps (an option it passed on) stays one line
    of bad input (exit 2) and says which of the plugin's methods and lines made the call."""
    path = tmp_path / "passes_on.py"
    path.write_text(WRAPPER.replace("gamma=self.gamma)", "gamma=self.gamma, colour=self.qp)"))
    line = 1 + WRAPPER.splitlines().index('        self._inner = make_solver("pmp", problem, '
                                          'gamma=self.gamma)')  # fmt: skip
    proc = cli("run", "--solver", f"{path}:Wrapped", "--policy", "fixed", "--alpha", "0.5",
               "--steps", "3", "--out", str(tmp_path / "run"))  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and "colour" in last, last
    assert last.endswith(f"(in the plugin's setup(), from its call at {path} line {line})"), last


def test_the_qp_shorthand_leaves_a_plugins_options_alone(tmp_path: Path) -> None:
    target = plugin(tmp_path)
    ref = SolverRef.parse(f"{target}[qp=mine]")
    assert dict(ref.options) == {"qp": "mine"} and ref.label == "my-pmp[qp=mine]"
    assert dict(SolverRef.parse("sqp[qp=daqp]").options) == {"qp_solver": "daqp"}
    assert SolverRef.parse("sqp[qp=daqp]").label == "sqp[qp=daqp]"
    config = tmp_path / "mine.toml"
    config.write_text(f'solvers = ["{target}[qp=mine]", "sqp[qp=daqp]"]\n'
                      'scenarios = ["paper"]\nsteps = 3\n'
                      'policies = [{kind = "fixed", alpha = 0.5}]\n')  # fmt: skip
    cases = load_suite_config(config).cases
    assert [c.solver_options for c in cases] == [{"qp": "mine"}, {"qp_solver": "daqp"}]


@pytest.mark.parametrize(
    ("declared", "labelled"),
    [("my-pmp", "my-pmp"), ("pmp", None), ("my pmp", None), ("mine/pmp", None)],
)
def test_a_plugin_is_labelled_by_its_declared_name(tmp_path: Path, declared: str,
                                                   labelled: str | None) -> None:  # fmt: skip
    """Its declared name when plain and not a registered one, else ``where:Class``; the
    run's key carries the label, its hash the target alone."""
    target = plugin(tmp_path, declared)
    case = CaseConfig(target, fixed(0.5), steps=3)
    label = labelled or target
    assert case.solver_label() == label and case.label() == f"{label}/fixed(alpha=0.5)/paper"
    assert solver_identity(target, {})["name"] == target


def test_two_plugins_of_one_name_are_refused(tmp_path: Path) -> None:
    first, second = plugin(tmp_path), plugin(tmp_path, file="again.py")
    config = tmp_path / "two.toml"
    config.write_text(f'solvers = ["{first}", "{second}"]\nscenarios = ["paper"]\n'
                      'steps = 3\npolicies = [{kind = "fixed", alpha = 0.5}]\n')  # fmt: skip
    with pytest.raises(ConfigError, match="declare one name"):
        load_suite_config(config)


def test_the_report_counts_plugins_apart() -> None:
    """The study paragraph's "N solvers (...)": a plugin is not a registered solver."""
    t = pd.DataFrame({"solver": ["ipopt", "sqp", "sqp", "mine.py:Wrapped"],
                      "solver_label": ["ipopt", "sqp", "sqp[qp=daqp]", "my-pmp"]})  # fmt: skip
    labels = sorted(t.solver_label)
    assert solver_kinds(t, labels) == "2 registered and their QP-backend variants, and 1 plugin; "
    assert solver_kinds(t.drop(index=2), labels[:-1]) == "2 registered and 1 plugin; "
    assert solver_kinds(t.drop(index=3), labels) == "2 registered and their QP-backend variants; "
    assert solver_kinds(t.drop(index=[2, 3]), ["ipopt", "sqp"]) == ""


def test_a_configs_plugin_file_is_found_next_to_the_config(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``mine/wrapped.py:Wrapped`` in a config resolves next to the config first, as its
    scenario files do, whatever the working directory."""
    (tmp_path / "study" / "mine").mkdir(parents=True)
    plugin(tmp_path / "study" / "mine", name="beside")
    config = tmp_path / "study" / "c.toml"
    config.write_text('solvers = ["mine/wrapped.py:Wrapped[gamma=1e-3]"]\n'
                      'scenarios = ["paper"]\npolicies = [{kind = "fixed", alpha = 0.5}]\n'
                      "steps = 3\n")  # fmt: skip
    monkeypatch.chdir(tmp_path)
    (case,) = load_suite_config(config).cases
    assert case.solver == f"{tmp_path / 'study' / 'mine' / 'wrapped.py'}:Wrapped"
    assert case.solver_options == {"gamma": 1e-3}
    config.write_text(config.read_text().replace("mine/", "elsewhere/"))
    with pytest.raises(ConfigError, match=r"file not found: elsewhere/wrapped\.py"):
        load_suite_config(config)
