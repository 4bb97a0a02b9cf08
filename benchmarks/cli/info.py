"""Commands that describe or prepare rather than measure: ``solvers`` (every solver, its
options with defaults and units, its QP backends), ``vehicles`` (the named vehicles) and
``tls-certs`` (a private CA and the
certificates of a TLS Dask cluster)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from formulations.errors import ConfigError
from solvers.describe import OptionInfo, solver_options, text_default
from solvers.registry import REGISTRY, SolverSpec, check_solver_name

EXAMPLES = {
    "solvers": """
examples:
  # every registered solver: its options (type, default, unit, meaning) and QP backends
  python -m benchmarks solvers
  # two of them, or a plugin by its file
  python -m benchmarks solvers sqp pmp-rt
  python -m benchmarks solvers examples/single_shooting.py:SingleShootingSolver
""",
    "vehicles": """
examples:
  # the named vehicles (the Falcon first): model kind, mass, inputs, source
  python -m benchmarks vehicles
  # one of them on its scenario (the sinusoid at the vehicle's scale, paper-ff's cost)
  python -m benchmarks run --solver pmp --scenario vehicle-supply --out runs/supply
""",
    "tls-certs": """
examples:
  # a private CA and the scheduler's, workers' and client's certificates -> tls/
  python -m benchmarks tls-certs --out tls
  # valid 30 days
  python -m benchmarks tls-certs --out tls-month --days 30
""",
}
"""The examples of these commands' ``--help``."""


def add_info_parsers(command: Callable[[str, str], Any], count: Callable[[str], int]) -> None:
    """Add the two commands through ``command(name, help) -> parser`` (``count`` parses an
    integer >= 1)."""
    solvers = command("solvers", "list the solvers, their options (defaults, units) and "
                      "QP backends")  # fmt: skip
    solvers.add_argument("names", nargs="*", metavar="SOLVER",
                         help="registered names or plugins (default: every registered "
                         "solver)")  # fmt: skip
    command(
        "vehicles",
        "list the named vehicles (model kind, mass, inputs, source); "
        "each NAME has the scenario vehicle-NAME",
    )
    certs = command("tls-certs", "a private CA and TLS certificates for a Dask cluster -> DIR")
    certs.add_argument("--out", required=True, type=Path, help="the folder (must not hold a CA)")
    certs.add_argument("--days", type=count, default=365,
                       help="validity of the certificates in days (default 365)")  # fmt: skip


def _table(rows: Sequence[tuple[str, ...]]) -> list[str]:
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]) - 1)]
    return ["  " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=False))
            + "  " + row[-1] for row in rows]  # fmt: skip


def _default(option: OptionInfo) -> str:
    if option.registered is None or option.registered == option.default:
        return text_default(option.default)
    return f"{text_default(option.registered)} (class: {text_default(option.default)})"


def _traits(spec: SolverSpec) -> str:
    traits = [spec.family or "family not declared", f"contract {spec.contract}"]
    traits += [t for t, on in (("real-time", spec.realtime), ("peer", spec.peer),
                               ("the reference", spec.reference),
                               ("exportable to C", spec.exportable)) if on]  # fmt: skip
    return ", ".join(traits)


def describe_solver(spec: SolverSpec, like: SolverSpec | None = None) -> list[str]:
    """The lines of ``spec``: name and description, its traits, the options table and its
    QP backends. ``like``: a variant of the same class listed before, whose table this one
    shares; then only the options whose value differs are shown."""
    lines = [f"{spec.name}: {spec.description}", f"  {_traits(spec)}"]
    options = solver_options(spec)
    if like is not None:
        theirs = {o.name: o.value for o in solver_options(like)}
        options = [o for o in options if o.value != theirs.get(o.name)]
        lines.append(f"  options and QP backends as {like.name}"
                     + (", except:" if options else ""))  # fmt: skip
    rows = [("option", "type", "default", "unit", "meaning")]
    rows += [(o.name, o.kind, _default(o), o.unit, o.meaning or "-") for o in options]
    if options:
        lines += _table(rows)
    elif like is None:
        lines.append("  no options")
    backends = spec.qp_backend_choices() if like is None else []
    if backends:
        lines.append(f"  QP backends ({spec.name}[qp=NAME], or --qp-solver NAME):")
        lines += ["  " + line for line in _table([(n, note or "-") for n, note in backends])]
    return lines


def _cmd_solvers(args: argparse.Namespace) -> int:
    specs = [check_solver_name(n) for n in args.names]  # every name checked first
    listed = specs or list(REGISTRY.values())
    out: list[str] = ["options: --solver NAME[key=value,...] or a config's solvers entry "
                      "(docs/solvers.md); units '-': not a quantity", ""]  # fmt: skip
    first_of_class: dict[tuple[str, str], SolverSpec] = {}
    for spec in listed:
        if not spec.available():
            out += [f"{spec.name}: {spec.description}",
                    f"  not installed here: needs {', '.join(spec.requires)}", ""]  # fmt: skip
            continue
        like = first_of_class.setdefault((spec.module, spec.cls), spec)
        out += [*describe_solver(spec, None if like is spec else like), ""]
    sys.stdout.write("\n".join(out))
    return 0


def vehicle_lines() -> list[str]:
    """One line per named vehicle, the Falcon first: name, model kind, mass, length, the
    scores' convergence radius, inputs (units) and source."""
    from formulations.named_vehicles import NAMED_VEHICLES
    from formulations.vehicle import VehicleParams
    from formulations.vehicle_identity import CONVERGENCE_FRACTION

    rows = [("name", "model", "mass (kg)", "length (m)", "conv. radius (m)", "inputs", "source")]
    for v in NAMED_VEHICLES.values():
        if isinstance(v.vehicle, VehicleParams):
            inputs = "F_u (N), F_v (N), F_r (N m)"
        else:
            inputs = ", ".join(f"{n} ({u})" for n, u in zip(v.vehicle.inputs, v.vehicle.units,
                                                            strict=True))  # fmt: skip
        rows.append((v.name, v.model, f"{v.mass:g}", f"{v.length_m:g}",
                     f"{CONVERGENCE_FRACTION * v.length_m:g}", inputs, v.source))  # fmt: skip
    return _table(rows)


def _cmd_vehicles(args: argparse.Namespace) -> int:
    print("\n".join([*vehicle_lines(), "",
                     "each NAME has the scenario vehicle-NAME (docs/problem.md, Named "
                     "vehicles; docs/scenarios.md)"]))  # fmt: skip
    return 0


def _cmd_tls_certs(args: argparse.Namespace) -> int:
    from benchmarks.harness.io import check_output_dir
    from benchmarks.harness.tls import check_certificate_dir, make_certificates

    check_output_dir(args.out)
    check_certificate_dir(args.out)
    try:
        files = make_certificates(args.out, days=args.days)
    except RuntimeError as exc:
        raise ConfigError(str(exc)) from None
    d = args.out
    print(f"wrote {len(files)} files to {d} (valid {args.days} days): ca.pem, and a certificate "
          f"and key for the scheduler, the workers and the client; keep {d}/ca-key.pem on "
          "this machine only (it signs new certificates); give each machine ca.pem and its "
          "own pair. Start them as docs/cli.md (A Dask cluster with TLS) says:\n"
          f"  dask scheduler --protocol tls --tls-ca-file {d}/ca.pem --tls-cert "
          f"{d}/scheduler.pem --tls-key {d}/scheduler-key.pem ...\n"
          f"  dask worker tls://HOST:PORT --tls-ca-file {d}/ca.pem --tls-cert {d}/worker.pem "
          f"--tls-key {d}/worker-key.pem ...\n"
          f"  python -m benchmarks suite --scheduler tls://HOST:PORT --tls-dir {d} ...",
          file=sys.stderr)  # fmt: skip
    return 0


INFO_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "solvers": _cmd_solvers, "vehicles": _cmd_vehicles, "tls-certs": _cmd_tls_certs,
}  # fmt: skip
