"""Docstrings and comments of the product's code say what the code does and why, never
what was measured: the figures behind a decision live in docs/ (docs/solvers.md,
docs/problem.md, docs/scores.md, docs/timing.md, docs/adding-a-solver.md).

The rule, applied to every docstring (a string statement: module, class, function and
attribute docstrings) and every comment of the Python files, and to every comment of the
C files, outside ``tests/`` (and test and conftest modules elsewhere). Code spans
(``...`` in docstrings, `...` in C comments) count as one word: they quote code or output
formats. A passage holds a measured figure when it has any of:

- the word *measured* reporting an experiment: followed by a colon, a parenthesis, a
  figure, a comma and a figure or a pronoun (``measured, it ...``), or where or how it was
  measured (``measured on``, ``at``, ``in closed loop``, ``with``, ``from``, ``over``,
  ``interleaved``, ``here``, ``against X's``, ``no faster``); *the measured state* is none;
- a time in milliseconds or microseconds (``0.5 ms``, ``12 us``, ``3-5 µs``), except a
  deadline, budget or sampling period (``the 100 ms budget``) and a units clause (``ms``
  alone, ``(ms)``);
- an approximate time (``~0.1 s``, ``about 1 s``, ``up to 0.5 s``) or a code size
  (``180 kB``, ``1.6 MB``);
- ``took`` followed by a figure (``took 279 s``, ``took 7-34``), or seconds of gcc
  (``31 s of gcc``, ``gcc 12 s``);
- a speed ratio or change: ``2x faster``, ``1.6-2.5x as long``, ``twice as fast``,
  ``several times slower``, ``15-20 % shorter``, ``-O3 gained 3 %``;
- a before-and-after figure: ``fell from 2.55 to 2.28``, ``7 -> 175``;
- a count from an experiment: ``in 34 of 100 runs``, ``N iterations a step``.

Units in parameter docs, constants' meanings, tolerances and the problem's own numbers
(``dt = 0.1 s``, ``the 1e5 position weights``) are none of these.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("benchmarks", "formulations", "solvers", "reports", "examples")

FIGURE = r"\d+(?:\.\d+)?(?:e-?\d+)?"
SPAN = rf"{FIGURE}(?: ?- ?{FIGURE})?"
RULES: dict[str, re.Pattern[str]] = {
    "measured, reporting an experiment": re.compile(
        r"\bmeasured\b(?::| \(|, (?:~|about )?\d|, (?:it|they|the|its)\b| (?:~|about )?\d"
        r"| (?:on|at|in closed loop|with|from|over|interleaved|here|no faster)\b| against \w+'s)",
        re.IGNORECASE,
    ),
    "a time in ms or us": re.compile(
        rf"(?<![\w.=/-]){SPAN} ?(?:ms|us|µs)\b(?! (?:budget|deadline|period|sampling))"
    ),
    "an approximate time or a code size": re.compile(
        rf"(?:~|\babout |\bup to ){SPAN} ?(?:s|ms|us|µs)\b|\b{SPAN} ?(?:kB|MB)\b"
    ),
    "took a figure, or seconds of gcc": re.compile(
        rf"\btook (?:about |~)?\d|\b{SPAN} s of gcc\b|\bgcc (?:time )?{SPAN}(?:,| s\b)"
    ),
    "a speed ratio or change": re.compile(
        rf"\b{SPAN} ?x (?:faster|slower|longer|shorter|as long|as fast)\b"
        r"|\b(?:twice|half|(?:several|two|three|four|ten) times) as (?:fast|long|slow)\b"
        r"|\b(?:several|two|three|four|ten) times (?:faster|slower|longer|shorter)\b"
        rf"|\b{SPAN} ?% (?:shorter|longer|faster|slower|less|more)\b"
        rf"|\b(?:gained|saved|cut|lost) (?:about |~)?{SPAN} ?%"
    ),
    "a before-and-after figure": re.compile(
        rf"\b(?:fell|rose|went|dropped|grew|cut|raised)\b[^.;]{{0,40}}\bfrom {FIGURE}\b"
        rf"[^.;]{{0,12}}\bto {FIGURE}\b|{FIGURE}(?: ?[a-z/]+)? ?-> ?{FIGURE}"
    ),
    "a count from an experiment": re.compile(
        r"\b\d+ of \d+ (?:solves|steps|runs|instances|seeds|QPs|warm-started|such|failed)\b"
        rf"|\b{SPAN} (?:Newton |SQP |ADMM |QP )?iterations (?:a|per) (?:step|solve|QP)\b"
    ),
}
CODE_SPAN = re.compile(r"``.*?``|`[^`\n]*`", re.DOTALL)


def product_files() -> list[Path]:
    """The Python and C files of the product: everything under the packages except tests."""
    out = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*")):
            if path.suffix not in (".py", ".c", ".h") or "__pycache__" in path.parts:
                continue
            if path.name.startswith("test_") or path.name == "conftest.py":
                continue
            out.append(path)
    return out


def passages(path: Path) -> Iterator[tuple[int, str]]:
    """(line, text) of every docstring and comment of ``path``."""
    source = path.read_text(encoding="utf-8")
    if path.suffix == ".py":
        for node in ast.walk(ast.parse(source)):
            if (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                    and isinstance(node.value.value, str)):  # fmt: skip
                yield node.lineno, node.value.value
        for token in tokenize.generate_tokens(io.StringIO(source).readline):
            if token.type == tokenize.COMMENT:
                yield token.start[0], token.string
    else:
        for m in re.finditer(r"/\*.*?\*/|//[^\n]*", source, re.DOTALL):
            yield source.count("\n", 0, m.start()) + 1, m.group(0)


def measured_figures(text: str) -> list[tuple[str, str]]:
    """(rule, matched text) of every measured figure in ``text`` (a docstring or comment)."""
    flat = " ".join(CODE_SPAN.sub(" CODE ", text).replace("*", " ").split())
    return [(name, m.group(0)) for name, rule in RULES.items() for m in rule.finditer(flat)]


# Passages moved out of the code into docs/ (the rule must flag each), and sentences of
# the kind the code keeps (the rule must flag none).
MEASUREMENTS = [
    "Measured here: with a single penalty the line search cut warm-started steps to 1/64",
    "measured in closed loop: 3 iterations a step either way",
    "(measured, failing RTI QPs ran 100000 iterations (340-750 ms))",
    "a median step of 0.144 ms in C against 0.484 ms in the Python loop",
    "at N = 20 a flat PMP iteration took 66 s of gcc",
    "the PMP's Newton iteration 9.1 us at -O1, 9.0 at -O2 (gcc 12, 16, 9.5 and 1.9 s)",
    "its looped graph took 1.6-2.5x as long a linearisation",
    "(steps 15-20 % shorter than at -Og for about 1 s more of gcc)",
    "the Gauss-Newton one at every N at -Og (-O3 gained 3 %)",
    "the median step fell from 2.55 to 2.28 ms",
    "the yaw-rate defects grew 7 -> 175 -> 8000 rad/s in four steps",
    "with a cap of 100 the first solve failed in 34 of 100 such runs",
    "A plain call from Python costs ~16 us of conversions per call",
    "the MX graph's virtual machine took 37 s over the 14 scenarios",
    "DAQP on the convexified QP (measured on paper-ff, alpha = 0.99)",
    "``robust`` 0 / 0 / 1, ``speed`` 1 / 0 / 0 (steps 5-20 % shorter at N >= 40)",
    "SciPy's L-BFGS-B ran 2-7x slower with one thread per core",
    "IPOPT stopped by it at 80 ms took 103-105 ms",
    "Measured (sqp-rti, circle-centre, a Monte-Carlo start): OSQP's unpolished retry",
    "Hessian: measured, it converges at N = 10 and fails from N = 20",
    "without generating the plugin's functions and their C again (about 0.1 s)",
    "expanded to SX: about twice as fast as the MX graph's virtual machine",
    "the interpreted graph runs several times slower than the compiled one",
    "the calls' argument set-up: 180 kB at N = 10, 310 kB at N = 80",
]
KEPT = [
    "Filter time constant of the estimate, s.",
    "Solve from the measured state ``xi0`` (7,) with weight ``alpha``.",
    "The speed-assignment reference, restarted from the measured ``s0``.",
    "Warm-started solve time per step, with the 100 ms budget.",
    "The sampling period of every named scenario (dt = 0.1 s), ms: the real-time bound.",
    "deadline mode: every decision within the 100 ms sampling period",
    "``/deadline=100ms`` with a deadline",
    "its error measured against the certified minimum nearest to the answer",
    "A stored-ratio timing outside its gate is measured again up to this many times",
    "the residual measured before the last step",
    "Units: m, s, m/s, N^2 s (effort), ms (solve times).",
    "the multipliers carry the 1e5 position weights",
    "a plain line ``suite: 120 of 218 runs done (55 s)`` at most every few seconds",
    "No tolerance above this, so that a 20 % slowdown is outside every gate.",
    "The Wilson score interval of a binomial proportion (95 % for z = 1.96).",
    "Newton iterations per solve.",
    "``slow=F``: every solve runs F times as long",
    "Compiles expected to take longer than this (s) are announced on stderr.",
    "the last good solution shifted by one stage from the measured ``xi`` (before any)",
    "One controller step from the measured, heading-wrapped state xi",
]


@pytest.mark.parametrize("text", MEASUREMENTS)
def test_the_rule_flags_a_measurement(text: str) -> None:
    assert measured_figures(text), text


@pytest.mark.parametrize("text", KEPT)
def test_the_rule_leaves_units_and_meanings(text: str) -> None:
    assert measured_figures(text) == [], text


def test_no_measured_figures_in_docstrings_or_comments() -> None:
    found = [f"{path.relative_to(ROOT)}:{line}: {name}: {figure!r}"
             for path in product_files() for line, text in passages(path)
             for name, figure in measured_figures(text)]  # fmt: skip
    assert not found, ("measured figures belong in docs/ (the decision stays in the code):\n"
                       + "\n".join(found))  # fmt: skip


def test_every_docs_section_the_code_points_to_exists() -> None:
    """A pointer ``docs/PAGE.md, "Heading"`` in a docstring or comment (where the figures
    behind a decision went) names a heading of that page."""
    pointer = re.compile(r'docs/([\w-]+\.md),\s+"([^"]+)"')
    missing = []
    for path in product_files():
        for line, text in passages(path):
            for page, heading in pointer.findall(" ".join(text.split())):
                doc = ROOT / "docs" / page
                headings = (re.findall(r"^#+ (.+?)\s*$", doc.read_text(encoding="utf-8"), re.M)
                            if doc.exists() else [])  # fmt: skip
                if heading not in headings:
                    missing.append(f"{path.relative_to(ROOT)}:{line}: docs/{page}, {heading!r}")
    assert not missing, "\n".join(missing)
