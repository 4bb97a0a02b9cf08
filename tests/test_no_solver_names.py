"""The harness, the studies, the command line, the gate and the report never name a
registered solver in their code: which solvers they run comes from configs and data, and
how they treat one from its declarations (:class:`solvers.registry.SolverSpec`).

A string constant in their code (docstrings and comments aside) that is a registered name,
or a reference to one (``sqp[qp=daqp]``), fails the test. Two kinds of strings are not
solver names even where they spell like one: a declared ``family`` (``"sqp"`` is both a
solver and the family of SQP methods), and the plugin name of CasADi's own ``nlpsol``
(a problem the suite solves for itself, not a benchmarked solver).
"""

from __future__ import annotations

import ast
from pathlib import Path

from solvers.reference import SolverRef, name_of
from solvers.registry import REGISTRY

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("benchmarks", "reports")
FAMILIES = {spec.family for spec in REGISTRY.values()}


def _docstrings(tree: ast.AST) -> set[int]:
    """ids of the string constants that are docstrings or bare expression statements."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            out.add(id(node.value))
    return out


def _nlpsol_plugins(tree: ast.AST) -> set[int]:
    """ids of the plugin argument of ``ca.nlpsol(name, plugin, ...)`` calls."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and len(node.args) > 1:
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if name == "nlpsol":
                out.add(id(node.args[1]))
    return out


def _names_a_solver(text: str) -> bool:
    name = name_of(text)
    return name in REGISTRY and (name not in FAMILIES or "[" in text)


def solver_names_in_code(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every string constant in ``path``'s code that names a solver."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip = _docstrings(tree) | _nlpsol_plugins(tree)
    found = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Constant) and isinstance(node.value, str)
                and id(node) not in skip and _names_a_solver(node.value)):  # fmt: skip
            found.append((node.lineno, node.value))
    return found


def test_no_registered_solver_is_named_in_the_code() -> None:
    found = [f"{path.relative_to(ROOT)}:{line}: {text!r}"
             for package in PACKAGES for path in sorted((ROOT / package).rglob("*.py"))
             for line, text in solver_names_in_code(path)]  # fmt: skip
    assert found == []


def test_the_check_finds_a_name(tmp_path: Path) -> None:
    sample = tmp_path / "sample.py"
    sample.write_text('"""Runs ipopt."""\nimport casadi as ca\nREF = "ipopt"\n'
                      'VARIANT = "sqp[qp=daqp]"\nFAMILY = "sqp"\n'
                      'S = ca.nlpsol("x", "ipopt", {})\n')  # fmt: skip
    assert solver_names_in_code(sample) == [(3, "ipopt"), (4, "sqp[qp=daqp]")]
    assert SolverRef.parse("sqp[qp=osqp]").name in REGISTRY
