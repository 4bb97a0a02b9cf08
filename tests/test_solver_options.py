"""``python -m benchmarks solvers``: every registered solver with its options, read from
the solvers' own declarations (dataclass fields, ``option_units``, the docstrings'
``Parameters``), and the QP backends of those that solve QPs."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import pytest

from solvers.describe import solver_options, text_default, undeclared_units
from solvers.registry import REGISTRY, SolverSpec, solver_class
from solvers.sqp.backends import BACKENDS

ROOT = Path(__file__).resolve().parents[1]
AVAILABLE = [spec for spec in REGISTRY.values() if spec.available()]


@pytest.mark.parametrize("spec", AVAILABLE, ids=[s.name for s in AVAILABLE])
def test_every_option_declares_its_unit_and_meaning(spec: SolverSpec) -> None:
    """A new numeric option without a unit, or without a docstring entry, fails here;
    a unit declared for an option that no longer exists does too."""
    assert undeclared_units(spec) == []
    options = solver_options(spec)
    assert all(o.meaning for o in options), [o.name for o in options if not o.meaning]
    cls = solver_class(spec)
    declared = {k for klass in cls.__mro__ for k in vars(klass).get("option_units", {})}
    assert declared <= {o.name for o in options}


def _listing(*names: str) -> str:
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "solvers", *names], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _block(text: str, name: str) -> str:
    """The lines of solver ``name`` in the listing (up to the blank line)."""
    match = re.search(rf"^{re.escape(name)}: .*?(?=\n\n|\Z)", text, re.M | re.S)
    assert match, name
    return match.group(0)


def test_the_listing_shows_every_solver_its_defaults_and_backends() -> None:
    text = _listing()
    for spec in REGISTRY.values():
        assert re.search(rf"^{re.escape(spec.name)}: ", text, re.M), spec.name
    sqp = _block(text, "sqp")
    cls = solver_class(REGISTRY["sqp"])
    for f in dataclasses.fields(cls):
        if f.name.startswith("_") or f.name == "name":
            continue
        default = REGISTRY["sqp"].options.get(f.name, f.default)
        row = re.search(rf"^  {f.name}\s+.*$", sqp, re.M)
        assert row, f.name
        assert f"  {text_default(default)}  " in row.group(0), (f.name, row.group(0))
    for backend in BACKENDS:
        assert re.search(rf"^    {re.escape(backend)}\s", sqp, re.M), backend
    assert re.search(r"^  kkt_tol .* dimensionless", sqp, re.M)
    # a variant shows what it sets against the class's default, and the unit
    rti = _block(text, "sqp-rti")
    assert re.search(r"^  qp_max_iter .* 4000 \(class: none\)\s+ADMM iterations", rti, re.M)
    assert "options and QP backends as sqp, except:" in rti
    casadi = _block(text, "casadi-sqp")
    assert re.search(r"^    qrqp\s+default", casadi, re.M)


def test_a_plugin_is_listed_from_its_own_declarations() -> None:
    text = _listing("examples/single_shooting.py:SingleShootingSolver")
    block = _block(text, "examples/single_shooting.py:SingleShootingSolver")
    assert re.search(r"^  restarts\s+int\s+5\s+L-BFGS-B runs\s+L-BFGS-B runs per solve", block,
                     re.M), block  # fmt: skip
