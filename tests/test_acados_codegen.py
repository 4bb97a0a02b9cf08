"""acados's code generation with the template rendering held back: the recipe's digest
names what the generated code follows from, and a solver built before is found by it
without rendering again."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("acados_template")

from formulations.problem import Problem, build_problem
from formulations.scenario import load_scenario
from solvers.compile_cache import CACHE
from solvers.peers import acados_build, acados_codegen, acados_install
from solvers.peers.acados_build import build_library, build_ocp
from solvers.peers.acados_ocp import AcadosSolver


def _recipe(problem: Problem, solver: AcadosSolver) -> tuple[str, Any, Path]:
    """The recipe of ``solver``'s code for ``problem``, generated in a fresh temporary
    folder (kept until the process ends), with its rendering and export folder."""
    ocp = build_ocp(problem, solver.config(problem.N))
    folder = Path(tempfile.mkdtemp(prefix="mompc-test-acados-"))
    ocp.code_export_directory = str(folder / "c_generated_code")
    with acados_install.quiet():
        digest, render = acados_codegen.generate_unrendered(ocp, folder / "ocp.json")
    return digest, render, folder / "c_generated_code"


def test_the_recipe_follows_the_problem_not_the_folder() -> None:
    paper, paper_ff = (build_problem(load_scenario(n)) for n in ("paper", "paper-ff"))
    solver = AcadosSolver(rti=True)
    first, render, export = _recipe(paper, solver)
    again, _, _ = _recipe(paper, solver)
    other, _, _ = _recipe(paper_ff, solver)
    assert first == again, "the same problem in another folder has another recipe"
    assert other != first, "paper-ff's cost generated the same recipe as paper's"
    assert not list(export.glob("acados_solver_*.c")), "rendered before render() was called"
    with acados_install.quiet():
        render()
    assert list(export.glob("acados_solver_*.c")), "render() wrote no solver source"


def test_a_solver_built_before_is_found_without_rendering(monkeypatch: Any) -> None:
    problem = build_problem(load_scenario("paper"))
    config = AcadosSolver(rti=True).config(problem.N)
    monkeypatch.setattr(acados_build, "_BUILT", {})
    built = build_library(problem, config)
    renders: list[int] = []
    generate = acados_codegen.generate_unrendered

    def counted(ocp: Any, json_file: Path) -> tuple[str, Any]:
        digest, render = generate(ocp, json_file)

        def counting() -> None:
            renders.append(1)
            render()

        return digest, counting

    monkeypatch.setattr(acados_build, "generate_unrendered", counted)
    monkeypatch.setattr(acados_build, "_BUILT", {})
    assert build_library(problem, config) == built
    assert renders == [], "a solver built before rendered its templates again"
    recipes = list(CACHE.glob("acados_rti_N10-*.recipe"))
    assert recipes, "no recipe recorded"
    for recipe in recipes:
        recipe.unlink()
    monkeypatch.setattr(acados_build, "_BUILT", {})
    assert build_library(problem, config) == built, "rendered again, another library"
    assert renders == [1]
    assert list(CACHE.glob("acados_rti_N10-*.recipe")), "the recipe was not recorded again"
