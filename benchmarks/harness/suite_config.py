"""Suite configuration files: solvers (with variants) x weight policies x scenarios x seeds.

A config is TOML::

    solvers = ["ipopt", "pmp", "sqp[qp=daqp]"]     # name[option=value,...], or a plugin:
                                                     # "pkg.module:Class[...]", "file.py:Class"
    scenarios = ["paper", "paper-ff"]                # names or scenario files
    vehicles = ["supply"]                            # named vehicles (or "all",
                                                     # "all-but-falcon"): vehicle-NAME each
    seeds = [0]                                      # or a count: seeds = 20
    steps = 200                                      # optional, default: the scenario's
    initial_offset_m = 3.0                           # optional Monte Carlo: the seed draws
    initial_heading = "any"                          # the start (see CaseConfig)
    deadline_ms = 100                                # optional: the deadline mode
    run_timeout_s = 600                              # optional: per-run wall-time and
    memory_limit_mb = 4096                           # memory limits (default: generous)
    policies = [{kind = "fixed", alpha = 0.5}, {kind = "logistic", beta = 1.0},
               {kind = "stabilizing", beta = 10.0, slack = 0.0, solvers = ["ipopt"]},
               {kind = "lexicographic", eps = 0.05}]

``vehicles`` adds, for every solver and policy, each named vehicle's own ``vehicle-NAME``
scenario (the paper's sinusoid scaled to the vehicle, paper-ff's cost) to the
``scenarios``, which run as they are (each on its own vehicle); a config needs
``scenarios`` or ``vehicles``. A solver entry is a :class:`solvers.reference.SolverRef`
(``qp`` is short for the SQP's ``qp_solver`` option). Seeds are part of every run's
identity; they draw the measurement noise of scenarios that have some and, with
``initial_offset_m`` or ``initial_heading``, the initial state.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.harness.cases import CaseConfig
from benchmarks.policies.kinds import (
    POLICY_KINDS,
    POLICY_PARAMETERS,
    resolve_policy_options,
)
from benchmarks.policies.policy_spec import PolicySpec
from formulations.errors import ConfigError, did_you_mean, unknown_key
from formulations.named_vehicles import NAMED_VEHICLES
from formulations.scenario import check_deadline_ms, load_scenario
from formulations.toml_files import read_toml
from solvers.plugins import is_plugin
from solvers.reference import SolverRef

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
_KEYS = {"solvers", "scenarios", "vehicles", "seeds", "steps", "policies",
         "initial_offset_m", "initial_heading", "deadline_ms", "run_timeout_s",
         "memory_limit_mb"}  # fmt: skip
"""A config's keys."""
RENAMED = {"weights": "policies"}
"""Keys of an older config and their names now: unknown, named in the error's hint."""
_WEIGHT_KEYS = {"kind", "solvers", *POLICY_PARAMETERS}


@dataclass(frozen=True)
class SuiteConfig:
    """The validated plan of a suite."""

    cases: tuple[CaseConfig, ...]
    source: str
    run_timeout_s: float | None = None
    memory_limit_mb: float | None = None


def check_limit(value: Any, name: str) -> float | None:
    """A per-run limit (``run_timeout_s``, s, or ``memory_limit_mb``, MB): None or a
    finite number > 0."""
    if value is None:
        return None
    if (not isinstance(value, (int, float)) or isinstance(value, bool)
            or not math.isfinite(value) or value <= 0):  # fmt: skip
        raise ConfigError(f"{name} must be a number > 0, got {value!r}")
    return float(value)


def _seeds(doc: dict[str, Any]) -> list[int]:
    seeds = doc.get("seeds", [0])
    if isinstance(seeds, int) and not isinstance(seeds, bool) and seeds >= 1:
        seeds = list(range(seeds))  # seeds = 20: the seeds 0..19
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
    ):
        raise ConfigError(f"config: seeds must be a list of integers or a count, got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"config: seeds: repeated seed in {seeds!r} (a run would be done twice)")
    return seeds


VEHICLE_SETS = {"all": "every named vehicle, the Falcon first",
                "all-but-falcon": "every named vehicle but the Falcon"}  # fmt: skip
"""The words ``vehicles`` takes besides a list of names."""


def vehicle_scenarios(value: Any) -> list[str]:
    """The ``vehicle-NAME`` scenarios of a config's ``vehicles``: a list of named vehicles
    (:data:`~formulations.named_vehicles.NAMED_VEHICLES`) or a word of
    :data:`VEHICLE_SETS`; an unknown name is an error with the known ones."""
    known = list(NAMED_VEHICLES)
    if isinstance(value, str) and value in VEHICLE_SETS:
        names = known if value == "all" else [n for n in known if n != "falcon"]
    elif isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        names = value
    else:
        raise ConfigError(f"config: vehicles must be a non-empty list of vehicle names or one "
                          f"of {', '.join(repr(w) for w in VEHICLE_SETS)}, got "
                          f"{value!r}")  # fmt: skip
    for name in names:
        if name not in NAMED_VEHICLES:
            raise ConfigError(f"config: vehicles: unknown vehicle {name!r} (known: "
                              f"{', '.join(known)}){did_you_mean(name, known)}")  # fmt: skip
    if len(set(names)) != len(names):
        raise ConfigError(f"config: vehicles: repeated vehicle in {names!r}")
    return [f"vehicle-{name}" for name in names]


def _policies(doc: dict[str, Any], problems: _Problems) -> list[_PolicyEntry]:
    """The weight policies, each with its options resolved (required given, defaults
    filled, options of other policies refused); an entry's problem goes to ``problems``
    and the next entry is checked."""
    key_name = "policies"
    out = []
    for i, entry in enumerate(doc[key_name]):
        with problems.check():
            out.append(_policy(doc, key_name, i, entry))
    return out


_PolicyEntry = tuple[PolicySpec, list[str] | None]
"""A config's policy and the solver entries it is limited to (None: every one)."""


def _policy(doc: dict[str, Any], key_name: str, i: int, entry: Any) -> _PolicyEntry:
    """Entry ``i`` of the config's policies, checked and resolved."""
    known = {s for s in doc["solvers"] if isinstance(s, str)}
    if not isinstance(entry, dict) or entry.get("kind") not in POLICY_KINDS:
        kind = entry.get("kind") if isinstance(entry, dict) else None
        hint = did_you_mean(kind, POLICY_KINDS) if isinstance(kind, str) else ""
        raise ConfigError(
            f"config: {key_name}[{i}] needs kind = one of {', '.join(POLICY_KINDS)}"
            + (f", got {kind!r}{hint}" if kind is not None else "")
        )
    for key in entry:
        if key not in _WEIGHT_KEYS:
            raise unknown_key(f"config: {key_name}[{i}]", key, _WEIGHT_KEYS)
    for key in POLICY_PARAMETERS:
        value = entry.get(key)
        if value is not None and (not isinstance(value, (int, float))
                                  or isinstance(value, bool)):  # fmt: skip
            raise ConfigError(f"config: {key_name}[{i}].{key}: expected a number, got {value!r}")
    kind = entry["kind"]
    prefix = f"config: {key_name}[{i}]."
    options = resolve_policy_options(kind, {k: entry.get(k) for k in POLICY_PARAMETERS},
                                     name=prefix.__add__, policy=f"kind {kind}",
                                     spell=str)  # fmt: skip
    try:  # the values' ranges, as the run will build the policy
        policy = PolicySpec(kind, options)
    except ConfigError as exc:
        raise ConfigError(f"config: {key_name}[{i}].{exc}") from None
    only = entry.get("solvers")
    if only is not None and (not isinstance(only, list) or not only
                             or not all(isinstance(x, str) for x in only)):  # fmt: skip
        raise ConfigError(f"config: {key_name}[{i}].solvers must be a non-empty list of names")
    for name in only or []:
        if name not in known:
            raise ConfigError(f"config: {key_name}[{i}].solvers: {name!r} is not in solvers")
    return policy, only


def _check_unique(cases: list[CaseConfig]) -> None:
    """Two cases with one label would overwrite each other's row: refuse the config."""
    seen: dict[str, CaseConfig] = {}
    for case in cases:
        other = seen.setdefault(case.label(), case)
        if other is not case:
            same = (f"scenarios {other.scenario!r} and {case.scenario!r} are both named "
                    f"{case.scenario_name!r}" if other.scenario != case.scenario
                    else f"the plugins {other.solver!r} and {case.solver!r} declare one name "
                    "(give one of them another name)" if other.solver != case.solver
                    else "an entry is repeated")  # fmt: skip
            raise ConfigError(f"config: two runs would be {case.label()!r}: {same}")


def _next_to(config: Path, file: Path, suffix: str) -> Path | None:
    """The file ``file`` next to the config ``config`` when ``file`` is a relative path
    ending in ``suffix`` and the config's folder holds it; else None."""
    if file.suffix != suffix or file.is_absolute() or not (config.parent / file).is_file():
        return None
    return config.parent / file


def beside_config(config: Path, scenario: str) -> str:
    """A relative scenario file of the config ``config`` as the path of the file next to the
    config, where there is one (a config and its scenarios travel together); else as given
    (relative to the working directory). Names and other paths pass unchanged."""
    file = Path(scenario)
    if file.suffix != ".toml" or file.is_absolute():
        return scenario
    beside = _next_to(config, file, ".toml")
    if beside is not None:
        return str(beside)
    if not file.is_file():
        raise ConfigError(f"config: scenario file {scenario} not found next to the config "
                          f"({config.parent.resolve()}) or in the working directory "
                          f"({Path.cwd()})")  # fmt: skip
    return scenario


def plugin_beside_config(config: Path, entry: Any) -> Any:
    """A solver entry naming a plugin file by a relative path (``mine/solver.py:Class[...]``)
    as the path of the file next to the config, where there is one, as scenario files are
    (:func:`beside_config`); every other entry unchanged."""
    if not isinstance(entry, str) or not is_plugin(entry):
        return entry
    head, bracket, options = entry.strip().partition("[")
    where, _, cls = head.rpartition(":")
    beside = _next_to(config, Path(where), ".py")
    return entry if beside is None else f"{beside}:{cls}{bracket}{options}"


@contextmanager
def _config_entry(key: str) -> Iterator[None]:
    """Errors about an entry of the config's list ``key`` read ``config: KEY: ...``, whatever
    prefix the checker used (``solver:`` or ``solvers:``)."""
    try:
        yield
    except ConfigError as exc:
        text = str(exc)
        for prefix in (f"{key}: ", f"{key.removesuffix('s')}: "):
            text = text.removeprefix(prefix)
        raise ConfigError(f"config: {key}: {text}") from None


class _Problems:
    """The config's problems found so far: each check runs under :meth:`check`, and
    :meth:`raise_any` raises them all in one line (``config: 2 problems: ...; ...``)."""

    def __init__(self) -> None:
        self.found: list[str] = []

    @contextmanager
    def check(self) -> Iterator[None]:
        try:
            yield
        except ConfigError as exc:
            self.found.append(str(exc).removeprefix("config: "))

    def raise_any(self) -> None:
        if len(self.found) == 1:
            raise ConfigError(f"config: {self.found[0]}")
        if self.found:
            raise ConfigError(f"config: {len(self.found)} problems: " + "; ".join(self.found))


def _vehicle_entries(doc: dict[str, Any]) -> list[str]:
    """The scenarios the config's ``vehicles`` adds (none without the key); one already in
    its ``scenarios`` is an error (the run would be made twice)."""
    if "vehicles" not in doc:
        return []
    added = vehicle_scenarios(doc["vehicles"])
    given = doc.get("scenarios")
    twice = [s for s in added if isinstance(given, list) and s in given]
    if twice:
        raise ConfigError(f"config: vehicles: {', '.join(twice)} is also in scenarios (its "
                          "runs would be made twice)")  # fmt: skip
    return added


def named_configs() -> list[str]:
    """The names ``suite --config`` takes besides files: the configs shipped in
    ``benchmarks/configs``, ``default`` first."""
    names = sorted(p.stem for p in CONFIG_DIR.glob("*.toml"))
    return sorted(names, key=lambda n: n != "default")


def _config_path(spec: str | Path) -> Path:
    """The file of a named config (``default``) or the TOML file ``spec`` itself."""
    path = Path(spec)
    if not path.suffix and (CONFIG_DIR / f"{spec}.toml").is_file():
        path = CONFIG_DIR / f"{spec}.toml"
    elif not path.suffix and not path.is_file():
        names = named_configs()
        raise ConfigError(f"config: unknown name {str(spec)!r} (known: {', '.join(names)}, or "
                          f"a .toml file){did_you_mean(spec, names)}")  # fmt: skip
    return path


def _check_keys(doc: dict[str, Any], problems: _Problems) -> bool:
    """Every key of the config known, the required lists given and non-empty; returns
    whether the required lists are there (the rest of the check needs them; an unknown key
    does not stop it)."""
    for key in doc:
        if key not in _KEYS:
            problems.found.append(str(unknown_key("", key, _KEYS, renamed=RENAMED)))
    required = ["solvers", "policies"]
    if "vehicles" not in doc or "scenarios" in doc:
        required.insert(1, "scenarios")
    missing = [key for key in required if not isinstance(doc.get(key), list) or not doc[key]]
    problems.found.extend(f"{key} must be a non-empty list"
                          + (" (unless vehicles is given)" if key == "scenarios" else "")
                          for key in missing)  # fmt: skip
    return not missing


def load_suite_config(spec: str | Path) -> SuiteConfig:
    """A named config (``default``, ``quick``) or a TOML file, expanded into cases and
    validated whole (every solver spec, option, backend, weighting, scenario) before any
    run; every problem found is reported at once."""
    path = _config_path(spec)
    doc = read_toml(path, "config", str(spec))
    problems = _Problems()
    complete = _check_keys(doc, problems)
    with problems.check():
        doc["scenarios"] = list(doc.get("scenarios", [])) + _vehicle_entries(doc)
    if not complete or not doc.get("scenarios"):
        problems.raise_any()
    with problems.check():
        seeds = _seeds(doc)
    offset = doc.get("initial_offset_m", 0.0)
    if not isinstance(offset, (int, float)) or isinstance(offset, bool):
        problems.found.append(f"initial_offset_m must be a number, got {offset!r}")
    heading = doc.get("initial_heading", "scenario")
    with problems.check():
        deadline = check_deadline_ms(doc.get("deadline_ms"))
    steps = doc.get("steps")
    limits = {}
    for key in ("run_timeout_s", "memory_limit_mb"):
        with problems.check():
            limits[key] = check_limit(doc.get(key), f"config: {key}")
    solvers = []
    for entry in doc["solvers"]:
        with problems.check(), _config_entry("solvers"):
            solvers.append(SolverRef.parse(plugin_beside_config(path, entry)))
    for i, scenario in enumerate(doc["scenarios"]):
        with problems.check():
            if not isinstance(scenario, str):
                raise ConfigError(f"scenarios entries must be strings, got {scenario!r}")
            doc["scenarios"][i] = beside_config(path, scenario)
            with _config_entry("scenarios"):
                load_scenario(doc["scenarios"][i])
    policies = _policies(doc, problems)
    problems.raise_any()
    cases = []
    for scenario in doc["scenarios"]:
        for spec_text, ref in zip(doc["solvers"], solvers, strict=True):
            for policy, only in policies:
                if only is not None and spec_text not in only:
                    continue
                for seed in seeds:
                    cases.append(CaseConfig(
                        solver=ref.name, policy=policy, scenario=scenario, steps=steps,
                        solver_options=dict(ref.options), seed=seed,
                        initial_offset_m=float(offset),
                        initial_heading=heading, deadline_ms=deadline,
                    ))  # fmt: skip
    _check_unique(cases)
    return SuiteConfig(cases=tuple(cases), source=str(path), **limits)
