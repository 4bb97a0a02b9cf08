"""The layout's rules that a machine can check: no import cycle between the project's
modules, every study found by the registry from its own module, and the sizes: no module
over 500 lines, no Python function over 60, no C function over 80."""

from __future__ import annotations

import ast
import importlib
import re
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


# Sizes: no module over MAX_MODULE_LINES lines, no Python function over MAX_FUNCTION_LINES,
# no C function over MAX_C_FUNCTION_LINES.
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 60
MAX_C_FUNCTION_LINES = 80
C_FOLDERS = ("solvers/sqp/native", "solvers/pmp", "solvers/peers", "benchmarks/export_templates")

# Exclusions while a module or function is being split on another branch: remove an entry
# when its branch merges (test_every_size_exclusion_still_applies names the stale ones).
LONG_MODULES: set[str] = set()
LONG_FUNCTIONS: set[str] = set()
LONG_C_FUNCTIONS: set[str] = set()


def python_files() -> list[Path]:
    """The product's Python files (the packages and the examples)."""
    return sorted(p for package in (*PACKAGES, "examples") for p in (ROOT / package).rglob("*.py")
                  if "__pycache__" not in p.parts)  # fmt: skip


def long_python_functions(source: str) -> list[tuple[str, int]]:
    """(name, lines) of every function or method of ``source`` longer than
    :data:`MAX_FUNCTION_LINES` (from its ``def`` to its last line)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            lines = (node.end_lineno or node.lineno) - node.lineno + 1
            if lines > MAX_FUNCTION_LINES:
                out.append((node.name, lines))
    return out


C_NOISE = re.compile(r"/\*.*?\*/|//[^\n]*|\"(?:\\.|[^\"\\\n])*\"|'(?:\\.|[^'\\\n])*'"
                     r"|^[ \t]*#(?:[^\n]*\\\n)*[^\n]*", re.DOTALL | re.MULTILINE)  # fmt: skip
"""Comments, string and character literals and preprocessor lines (with continuations)."""
C_HEAD = re.compile(r"\b([A-Za-z_]\w*)\s*\([^;{}]*\)\s*$")


def c_functions(source: str) -> list[tuple[str, int]]:
    """(name, lines) of every function definition of the C ``source``, from the line of its
    name to that of its closing brace: a brace at file level right after ``name(...)`` opens
    one (an initialiser, a struct or an enum at file level is none), the brace that matches
    it closes it. Comments, literals and preprocessor lines are blanked first."""
    code = C_NOISE.sub(lambda m: re.sub(r"[^\n]", " ", m.group(0)), source)
    out: list[tuple[str, int]] = []
    depth, name, first = 0, "", 0
    for i, char in enumerate(code):
        if char == "{":
            if depth == 0:
                begin = max(code.rfind(";", 0, i), code.rfind("}", 0, i)) + 1
                head = C_HEAD.search(code, begin, i)
                name = head.group(1) if head else ""
                first = code.count("\n", 0, head.start(1)) if head else 0
            depth += 1
        elif char == "}":
            depth -= 1
            if depth == 0 and name:
                out.append((name, code.count("\n", 0, i) - first + 1))
                name = ""
    return out


def c_files() -> list[Path]:
    return sorted(p for folder in C_FOLDERS for p in (ROOT / folder).rglob("*")
                  if p.suffix in (".c", ".h"))  # fmt: skip


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def oversized() -> tuple[set[str], set[str], set[str]]:
    """The modules, Python functions and C functions over their limits, as the exclusion
    lists name them."""
    modules, functions, c = set(), set(), set()
    for path in python_files():
        source = path.read_text(encoding="utf-8")
        if len(source.splitlines()) > MAX_MODULE_LINES:
            modules.add(_rel(path))
        functions |= {f"{_rel(path)}::{name}" for name, _ in long_python_functions(source)}
    for path in c_files():
        found = c_functions(path.read_text(encoding="utf-8"))
        c |= {f"{_rel(path)}::{name}" for name, n in found if n > MAX_C_FUNCTION_LINES}
    return modules, functions, c


def test_no_module_or_function_over_its_size() -> None:
    modules, functions, c = oversized()
    assert modules <= LONG_MODULES, (f"modules over {MAX_MODULE_LINES} lines: "
                                     f"{modules - LONG_MODULES}")  # fmt: skip
    assert functions <= LONG_FUNCTIONS, (f"Python functions over {MAX_FUNCTION_LINES} lines: "
                                         f"{functions - LONG_FUNCTIONS}")  # fmt: skip
    assert c <= LONG_C_FUNCTIONS, (f"C functions over {MAX_C_FUNCTION_LINES} lines: "
                                   f"{c - LONG_C_FUNCTIONS}")  # fmt: skip


def test_every_size_exclusion_still_applies() -> None:
    """An excluded module or function that is now within its limit (its branch merged)
    leaves the exclusion lists."""
    modules, functions, c = oversized()
    stale = (LONG_MODULES - modules) | (LONG_FUNCTIONS - functions) | (LONG_C_FUNCTIONS - c)
    assert not stale, f"within their limits now, remove from the exclusions: {sorted(stale)}"


C_SAMPLE = """#include <stdio.h>
#define BLOCK(x) { (x); }
static const double TABLE[2] = {1.0, 2.0};  /* an initialiser, no function */
struct pair { int a; int b; };
static int
twice(int x)
{
    const char *text = "{ not a brace";
    if (x > 0) {  // '}' in a comment
        return 2 * x;
    }
    return 0;
}
int main(void) { return twice('{'); }
"""


def test_the_c_parser_finds_functions_and_their_lengths() -> None:
    assert c_functions(C_SAMPLE) == [("twice", 8), ("main", 1)]


def test_the_python_walk_finds_a_long_function() -> None:
    body = "".join(f"        x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    source = f"def short():\n    pass\n\n\nclass A:\n    def long(self):\n{body}"
    assert long_python_functions(source) == [("long", MAX_FUNCTION_LINES + 1)]
