"""The layout's rules that a machine can check: no import cycle between the project's
modules, and every study found by the registry from its own module."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

from benchmarks.cli.main import COMMANDS, build_parser
from benchmarks.studies.registry import select_studies, studies

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("benchmarks", "formulations", "solvers", "reports")


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports anywhere in its file (a function's
    deferred import included: it is a dependency all the same)."""
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            graph[name] |= {t for t in targets if t in modules and t != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycle() -> None:
    assert cycles(import_graph()) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]


def test_every_study_module_is_found_and_its_command_is_the_clis() -> None:
    """Each module of benchmarks/studies that declares STUDIES contributes them, in
    their declared order, the report last; a study's own sub-command is the CLI's."""
    declared = []
    for path in sorted((ROOT / "benchmarks" / "studies").glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        names = [getattr(t, "id", "") for n in tree.body if isinstance(n, ast.Assign)
                 for t in n.targets]  # fmt: skip
        if "STUDIES" in names:
            declared.append(path.stem)
    found = studies()
    modules = [importlib.import_module(f"benchmarks.studies.{m}") for m in declared]
    assert len(declared) >= 8 and found[-1].name == "report"
    assert sum(len(m.STUDIES) for m in modules) + 1 == len(found)
    assert [s.order for s in found] == sorted(s.order for s in found)
    assert len({s.name for s in found}) == len(found)
    assert all(s.files for s in found)
    sub = next(a for a in build_parser()._actions if hasattr(a, "choices") and a.choices)
    for study in found:
        if study.command is not None:
            assert study.name in sub.choices and COMMANDS[study.name] is study.command.main
    assert select_studies("timing,horizon") == [s for s in found if s.name in
                                                ("horizon", "timing")]  # fmt: skip
