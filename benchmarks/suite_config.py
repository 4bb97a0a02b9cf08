"""Suite configuration files: solvers (with variants) x weight policies x scenarios x seeds.

A config is TOML::

    solvers = ["ipopt", "pmp", "sqp[qp=daqp]"]     # name[option=value,...]
    scenarios = ["paper", "paper-ff"]                # names or scenario files
    seeds = [0]                                      # or a count: seeds = 20
    steps = 200                                      # optional, default: the scenario's
    initial_offset_m = 3.0                           # optional Monte Carlo: the seed draws
    initial_heading = "any"                          # the start (see CaseConfig)
    weights = [{kind = "fixed", alpha = 0.5}, {kind = "logistic", beta = 1.0},
               {kind = "stabilizing", beta = 10.0, slack = 0.0, solvers = ["ipopt"]},
               {kind = "lexicographic", eps = 0.05}]

``qp`` is short for the SQP's ``qp_solver`` option. Seeds are part of every run's identity;
they draw the measurement noise of scenarios that have some and, with
``initial_offset_m`` or ``initial_heading``, the initial state.
"""

from __future__ import annotations

import dataclasses
import importlib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.cases import OPTION_ALIASES, WEIGHT_KINDS, CaseConfig
from formulations.errors import ConfigError
from formulations.scenario import load_scenario
from formulations.toml_files import read_toml
from solvers.registry import check_solver_name

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
_SPEC = re.compile(r"^([A-Za-z0-9_-]+)(?:\[(.*)\])?$")
_KEYS = {"solvers", "scenarios", "seeds", "steps", "weights", "initial_offset_m", "initial_heading"}


def _value(text: str) -> Any:
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            continue
    return text


def parse_solver(spec: str) -> tuple[str, dict[str, Any]]:
    """``"sqp[qp=daqp]"`` -> ``("sqp", {"qp_solver": "daqp"})``, validated against the
    solver's constructor fields."""
    match = _SPEC.match(spec.strip()) if isinstance(spec, str) else None
    if match is None:
        raise ConfigError(f"solvers: malformed solver entry {spec!r} (expected name[key=value])")
    name, body = match.group(1), match.group(2)
    registered = check_solver_name(name)
    options: dict[str, Any] = {}
    if body:
        cls = getattr(importlib.import_module(registered.module), registered.cls)
        fields = {f.name for f in dataclasses.fields(cls) if not f.name.startswith("_")}
        for item in body.split(","):
            key, sep, raw = item.partition("=")
            key = OPTION_ALIASES.get(key.strip(), key.strip())
            if not sep or key not in fields - {"name"}:
                known = ", ".join(sorted(fields - {"name"}))
                raise ConfigError(
                    f"solvers: {spec!r}: unknown option {item.strip()!r} (known: {known})"
                )
            options[key] = _value(raw.strip())
    return name, options


@dataclass(frozen=True)
class SuiteConfig:
    """The validated plan of a suite."""

    cases: tuple[CaseConfig, ...]
    source: str


def load_suite_config(spec: str | Path) -> SuiteConfig:
    """A named config (``default``, ``quick``) or a TOML file, expanded into cases."""
    path = Path(spec)
    if not path.suffix and (CONFIG_DIR / f"{spec}.toml").is_file():
        path = CONFIG_DIR / f"{spec}.toml"
    doc = read_toml(path, "config", str(spec))
    for key in doc:
        if key not in _KEYS:
            raise ConfigError(f"config: unknown key {key!r} (known: {', '.join(sorted(_KEYS))})")
    for key in ("solvers", "scenarios", "weights"):
        if not isinstance(doc.get(key), list) or not doc[key]:
            raise ConfigError(f"config: {key} must be a non-empty list")
    seeds = doc.get("seeds", [0])
    if isinstance(seeds, int) and not isinstance(seeds, bool) and seeds >= 1:
        seeds = list(range(seeds))  # seeds = 20: the seeds 0..19
    if not isinstance(seeds, list) or not all(isinstance(s, int) for s in seeds):
        raise ConfigError(f"config: seeds must be a list of integers or a count, got {seeds!r}")
    offset = doc.get("initial_offset_m", 0.0)
    if not isinstance(offset, (int, float)) or isinstance(offset, bool):
        raise ConfigError(f"config: initial_offset_m must be a number, got {offset!r}")
    heading = doc.get("initial_heading", "scenario")
    steps = doc.get("steps")
    solvers = [parse_solver(s) for s in doc["solvers"]]
    for scenario in doc["scenarios"]:
        if not isinstance(scenario, str):
            raise ConfigError(f"config: scenarios entries must be strings, got {scenario!r}")
        load_scenario(scenario)
    weights = []
    for i, entry in enumerate(doc["weights"]):
        if not isinstance(entry, dict) or entry.get("kind") not in WEIGHT_KINDS:
            raise ConfigError(f"config: weights[{i}] needs kind = one of {', '.join(WEIGHT_KINDS)}")
        extra = set(entry) - {"kind", "alpha", "beta", "eps", "slack", "solvers"}
        if extra:
            raise ConfigError(f"config: weights[{i}]: unknown key {sorted(extra)[0]!r}")
        only = entry.get("solvers")
        if only is not None and (not isinstance(only, list) or not only
                                 or not all(isinstance(x, str) for x in only)):  # fmt: skip
            raise ConfigError(f"config: weights[{i}].solvers must be a non-empty list of names")
        known = {s for s in doc["solvers"] if isinstance(s, str)}
        for name in only or []:
            if name not in known:
                raise ConfigError(f"config: weights[{i}].solvers: {name!r} is not in solvers")
        weights.append(entry)
    cases = []
    for scenario in doc["scenarios"]:
        for spec, (name, options) in zip(doc["solvers"], solvers, strict=True):
            for entry in weights:
                if entry.get("solvers") is not None and spec not in entry["solvers"]:
                    continue
                for seed in seeds:
                    cases.append(CaseConfig(
                        solver=name, weights=entry["kind"], alpha=float(entry.get("alpha", 0.5)),
                        beta=float(entry.get("beta", 1.0)), scenario=scenario, steps=steps,
                        solver_options=options, seed=seed, eps=float(entry.get("eps", 0.05)),
                        slack=float(entry.get("slack", 0.0)), initial_offset_m=float(offset),
                        initial_heading=heading,
                    ))  # fmt: skip
    return SuiteConfig(cases=tuple(cases), source=str(path))
