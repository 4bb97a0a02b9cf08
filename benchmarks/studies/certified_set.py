"""The certified open-loop problem set: instances, reference optima, certificates.

An instance is (scenario, measured state, alpha), drawn from an IPOPT closed loop of the
scenario under one weighting at chosen sampling instants (the logistic weighting's alpha
is its value at that state). Its reference optimum comes from a multi-start: IPOPT at
``tol = 1e-10`` from the cold start every solver gets, from that start moved inside the
bounds (the barrier solvers' start) and from seeded random input sequences; every
converged answer is polished (:meth:`Certifier.polish`) and certified
(:mod:`benchmarks.studies.certificates`); distinct certified points are the instance's local
minima, the cheapest is marked global (global among those found: a multi-start claim, not
a proof). Saddle points and failed starts are counted, not kept.

The file (``benchmarks/data/certified.json``) holds the instances, the reference closed
loops of ``conformance`` (IPOPT, logistic beta = 1, the paper's two scenarios), a digest
of every scenario definition used, how it was made (command, commit, versions, plan) and
the sha256 of its content (everything but ``sha256`` and ``generated_by``).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.harness.closed_loop import run_closed_loop
from benchmarks.harness.environment import git_commit, package_versions
from benchmarks.harness.io import atomic_write_text
from benchmarks.policies.policy_spec import PolicySpec
from benchmarks.studies.certificates import (
    ACTIVE_FRAC,
    CURVATURE_REL,
    KKT_TOL,
    Certificate,
    Certifier,
)
from formulations.errors import ConfigError
from formulations.experiment import Experiment
from formulations.problem import Problem, build_problem
from formulations.scenario import load_scenario
from formulations.weights import WeightPolicy
from solvers.base import FloatArray, SolveResult, Status
from solvers.peers.ipopt_casadi import IpoptSolver
from solvers.registry import reference_solver
from solvers.warmstart import cold_start, strictly_inside

DATA = Path(__file__).resolve().parents[1] / "data" / "certified.json"
FORMAT = "mompc-certified-set/1"
SAME_POINT_FRAC = 1e-6
"""Two polished minima are the same point when no input differs by more than this
fraction of its range (polished copies of one minimum agree to ~1e-12)."""
OTTER_STARTS = 1000
"""Random starts of each ``vehicle-otter`` instance (the others take ``Plan.random_starts``):
its instances are cheap to solve, and their local minima other than the global one have
small basins (docs/adding-a-solver.md, "The certified set")."""
MINIMA_SEED = 20261224
"""The seed of the random starts of the ``minima`` command
(:mod:`benchmarks.studies.first_minima`), with its case's index as the stream."""
CLOSED_LOOP_SCORES = ("convergence_time_s", "path_rms_m", "path_max_m", "speed_mean",
                      "speed_rms", "constraint_margin", "violations", "failures")  # fmt: skip


@dataclass(frozen=True)
class Plan:
    """How the set is drawn (recorded in the file).

    ``weightings``: (kind, value) with kind ``fixed`` (value alpha) or ``logistic`` (value
    beta); ``steps``: the sampling instants taken from each closed loop; ``random_starts``:
    seeded random input sequences per instance, thrusts uniform within ``start_scales`` of
    half their range (cycled), v_s uniform in its box; ``scenario_starts``: (scenario,
    count) whose instances take ``count`` such sequences instead, drawn from the same seeded
    stream (their first ``random_starts`` are the others' draws); ``known_starts``: (instance
    id, seed, stream) whose instance also starts from the ``random_starts`` sequences of that
    other seed and stream, a multi-start outside this plan that reached a local minimum the
    plan's own starts miss.
    """

    scenarios: tuple[str, ...] = ("paper", "paper-ff", "circle-centre", "figure-eight",
                                  "current", "vehicle-supply", "vehicle-otter")  # fmt: skip
    weightings: tuple[tuple[str, float], ...] = (("fixed", 0.5), ("fixed", 0.9),
                                                 ("fixed", 0.99), ("logistic", 1.0))  # fmt: skip
    steps: tuple[int, ...] = (0, 5, 15, 40)
    random_starts: int = 30
    scenario_starts: tuple[tuple[str, int], ...] = (("vehicle-otter", OTTER_STARTS),)
    known_starts: tuple[tuple[str, int, int], ...] = (
        ("vehicle-otter/logistic 1/k00", MINIMA_SEED, 8),
    )
    start_scales: tuple[float, ...] = (0.05, 0.2, 0.5, 1.0)
    seed: int = 20261216
    reference_tol: float = 1e-10
    closed_loops: tuple[str, ...] = ("paper", "paper-ff")
    closed_loop_beta: float = 1.0


@dataclass(frozen=True)
class Minimum:
    """One certified local minimum: inputs (N, nu), certificate, starts that reached it."""

    x: FloatArray
    certificate: Certificate
    starts: int
    is_global: bool = False


@dataclass(frozen=True)
class Instance:
    """One certified open-loop problem; ``minima`` cheapest first (the first is global)."""

    id: str
    scenario: str
    weighting: str
    step: int
    alpha: float
    state: FloatArray
    minima: tuple[Minimum, ...]
    starts: int
    converged: int
    saddles: int = 0

    @property
    def klass(self) -> str:
        """The instance class of the conformance table: ``scenario / weighting``."""
        return f"{self.scenario} / {self.weighting}"

    @property
    def best(self) -> Minimum:
        """The global minimum (the cheapest found)."""
        return self.minima[0]


@dataclass(frozen=True)
class CertifiedSet:
    """The loaded file: instances, reference closed loops and the document itself."""

    instances: tuple[Instance, ...]
    closed_loops: dict[str, dict[str, Any]]
    sha256: str
    document: dict[str, Any] = field(repr=False)

    def problems(self) -> dict[str, Problem]:
        """One built problem per scenario of the set."""
        return {s: build_problem(load_scenario(s)) for s in sorted({i.scenario for i in
                                                                    self.instances})}  # fmt: skip


def weighting_label(kind: str, value: float) -> str:
    """``fixed 0.5`` or ``logistic 1``."""
    return f"{kind} {value:g}"


def _policy(kind: str, value: float) -> WeightPolicy:
    return PolicySpec.of_value(kind, value).build_weight()


def draw_states(problem: Problem, experiment: Experiment, kind: str, value: float,
                steps: tuple[int, ...]) -> list[tuple[int, FloatArray, float]]:  # fmt: skip
    """(step, measured heading-wrapped state, alpha) at ``steps`` of an IPOPT closed loop
    of ``experiment``."""
    policy = _policy(kind, value)
    solver = IpoptSolver()
    solver.setup(problem)
    log = run_closed_loop(problem, experiment, solver, policy, steps=max(steps) + 1)
    if log.run_status != "ok" or log.failures:
        raise RuntimeError(f"certify: the IPOPT closed loop of {problem.spec.name} "
                           f"({kind} {value:g}) failed: {log.message}")  # fmt: skip
    out = []
    for k in steps:
        xi = problem.wrap_heading(log.states[k])
        out.append((k, xi, float(policy.alpha(problem, xi))))
    return out


def random_inputs(problem: Problem, rng: np.random.Generator, plan: Plan, count: int
                  ) -> list[FloatArray]:  # fmt: skip
    """``count`` seeded random input sequences (N, nu) of ``plan``'s kind (see :class:`Plan`)."""
    k = problem.nu - 1  # the vehicle's inputs, v_s last
    half = (problem.ub[:k] - problem.lb[:k]) / 2
    centre = (problem.ub[:k] + problem.lb[:k]) / 2
    out = []
    for i in range(count):
        scale = plan.start_scales[i % len(plan.start_scales)]
        thrust = centre + rng.uniform(-scale, scale, (problem.N, k)) * half
        vs = rng.uniform(problem.lb[k], problem.ub[k], (problem.N, 1))
        out.append(np.hstack([thrust, vs]))
    return out


def starting_points(problem: Problem, xi: FloatArray, rng: np.random.Generator, plan: Plan,
                    count: int | None = None, extra: tuple[FloatArray, ...] = ()
                    ) -> list[SolveResult | None]:  # fmt: skip
    """None (IPOPT's own cold start), the cold start moved inside the bounds, ``count``
    (default ``plan.random_starts``) seeded random input sequences and the ``extra`` input
    sequences (each with its rollout)."""
    inside = strictly_inside(problem, cold_start(problem, xi)[1])
    count = plan.random_starts if count is None else count
    inputs = [inside, *random_inputs(problem, rng, plan, count), *extra]
    starts: list[SolveResult | None] = [None]
    for U in inputs:
        starts.append(SolveResult(x=U, states=problem.rollout(xi, U), fun=math.nan,
                                  status=Status.SUCCESS, nit=0))  # fmt: skip
    return starts


def instance_starts(problem: Problem, xi: FloatArray, plan: Plan, ident: str, scenario: str,
                    index: int) -> list[SolveResult | None]:  # fmt: skip
    """The starts of instance ``ident`` (number ``index`` of the plan, seeding its stream):
    :func:`starting_points` with the scenario's count and the instance's known starts."""
    rng = np.random.default_rng([plan.seed, index])
    count = dict(plan.scenario_starts).get(scenario, plan.random_starts)
    extra = [U for known, seed, stream in plan.known_starts if known == ident
             for U in random_inputs(problem, np.random.default_rng([seed, stream]), plan,
                                    plan.random_starts)]  # fmt: skip
    return starting_points(problem, xi, rng, plan, count, tuple(extra))


def reference_minima(
    problem: Problem, certifier: Certifier, reference: IpoptSolver, xi: FloatArray,
    alpha: float, starts: list[SolveResult | None],
) -> tuple[tuple[Minimum, ...], int, int]:  # fmt: skip
    """(distinct certified minima cheapest first, converged starts, saddle points)."""
    width = np.tile(problem.ub - problem.lb, (problem.N, 1))
    found: list[tuple[FloatArray, Certificate, int]] = []
    converged = saddles = 0
    for start in starts:
        result = reference.solve(xi, alpha, start, shift=False)
        if not result.status.ok or not np.all(np.isfinite(result.x)):
            continue
        converged += 1
        U = certifier.polish(xi, result.x, alpha)
        cert = certifier.certify(xi, U, alpha)
        if not cert.holds():
            saddles += not cert.second_order
            continue
        for i, (V, c, n) in enumerate(found):
            if np.max(np.abs(U - V) / width) <= SAME_POINT_FRAC:
                found[i] = (V, c, n + 1)
                break
        else:
            found.append((U, cert, 1))
    found.sort(key=lambda m: m[1].cost)
    minima = tuple(Minimum(U, c, n, is_global=i == 0) for i, (U, c, n) in enumerate(found))
    return minima, converged, saddles


def certify_instances(plan: Plan, progress: Callable[[str], None] | None = None,
                      only: set[str] | None = None) -> list[Instance]:  # fmt: skip
    """Draw and certify every instance of ``plan`` (``only``: just these ids, for the
    reproducibility test; the closed loops still run up to their last step)."""
    out = []
    for i_scenario, scenario in enumerate(plan.scenarios):
        experiment = load_scenario(scenario).experiment
        problem = build_problem(load_scenario(scenario))
        certifier = Certifier(problem)
        reference = IpoptSolver(tol=plan.reference_tol, max_iter=1000)
        reference.setup(problem)
        for i_weight, (kind, value) in enumerate(plan.weightings):
            label = weighting_label(kind, value)
            wanted = [k for k in plan.steps
                      if only is None or f"{scenario}/{label}/k{k:02d}" in only]  # fmt: skip
            drawn = draw_states(problem, experiment, kind, value, plan.steps) if wanted else []
            for i_step, (step, xi, alpha) in enumerate(drawn):
                ident = f"{scenario}/{label}/k{step:02d}"
                if step not in wanted:
                    continue
                tic = time.perf_counter()
                index = (i_scenario * len(plan.weightings) + i_weight) * len(plan.steps) + i_step
                starts = instance_starts(problem, xi, plan, ident, scenario, index)
                minima, converged, saddles = reference_minima(problem, certifier, reference,
                                                              xi, alpha, starts)  # fmt: skip
                if not minima:
                    raise RuntimeError(f"certify: {ident}: no start reached a certified minimum")
                out.append(Instance(ident, scenario, label, step, alpha, xi, minima, len(starts),
                                    converged, saddles))  # fmt: skip
                if progress is not None:
                    progress(
                        f"{ident}: alpha {alpha:.4f}, {len(minima)} minima, {converged}/"
                        f"{len(starts)} starts converged ({time.perf_counter() - tic:.1f} s)"
                    )
    return out


def reference_closed_loops(plan: Plan) -> dict[str, dict[str, Any]]:
    """The reference solver's closed-loop scores (logistic beta, whole scenario) per
    scenario (the registered solver that declares itself the ``reference``)."""
    reference = reference_solver()
    out = {}
    for scenario in plan.closed_loops:
        summary, _, _ = run_case(
            CaseConfig(
                solver=reference,
                policy=PolicySpec.of_value("logistic", plan.closed_loop_beta),
                scenario=scenario,
            )
        )
        out[scenario] = {"solver": reference, "beta": plan.closed_loop_beta,
                         "steps": summary["steps"],
                         **{k: summary[k] for k in CLOSED_LOOP_SCORES}}  # fmt: skip
    return out


def scenario_digest(name: str) -> str:
    """sha256 (16 hex digits) of a named scenario's definition: the set is valid for it."""
    return hashlib.sha256(repr(load_scenario(name)).encode()).hexdigest()[:16]


def _instance_doc(inst: Instance) -> dict[str, Any]:
    return {
        "id": inst.id, "class": inst.klass, "scenario": inst.scenario,
        "weighting": inst.weighting, "step": inst.step, "alpha": inst.alpha,
        "state": [float(v) for v in inst.state], "starts": inst.starts,
        "converged": inst.converged, "saddles": inst.saddles,
        "minima": [{"global": m.is_global, "starts": m.starts, "x": m.x.tolist(),
                    "certificate": m.certificate.to_dict()} for m in inst.minima],
    }  # fmt: skip


def content_hash(doc: dict[str, Any]) -> str:
    """sha256 of the document without ``sha256`` and ``generated_by`` (canonical JSON)."""
    body = {k: v for k, v in doc.items() if k not in ("sha256", "generated_by")}
    blob = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(blob.encode()).hexdigest()


def build_document(plan: Plan, instances: list[Instance], closed_loops: dict[str, Any],
                   command: str, seconds: float) -> dict[str, Any]:  # fmt: skip
    """The file's content, hash included."""
    doc: dict[str, Any] = {
        "format": FORMAT,
        "tolerances": {"kkt_tol": KKT_TOL, "active_frac": ACTIVE_FRAC,
                       "curvature_rel": CURVATURE_REL, "same_point_frac": SAME_POINT_FRAC},
        "scenarios": {s: scenario_digest(s) for s in sorted({*plan.scenarios,
                                                              *plan.closed_loops})},
        "plan": asdict(plan),
        "closed_loops": closed_loops,
        "instances": [_instance_doc(i) for i in instances],
        "generated_by": {
            "command": command, "commit": git_commit(), "versions": package_versions(),
            "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "seconds": round(seconds, 1),
        },
    }  # fmt: skip
    doc["sha256"] = content_hash(doc)
    return doc


def write_set(path: Path, doc: dict[str, Any]) -> None:
    """One instance per line block, stable key order (diffs stay readable)."""
    atomic_write_text(path, json.dumps(doc, sort_keys=True, indent=1, allow_nan=False) + "\n")


def _certificate(doc: dict[str, Any]) -> Certificate:
    return Certificate(**doc)


def parse_instance(doc: dict[str, Any]) -> Instance:
    minima = tuple(Minimum(np.array(m["x"], dtype=float), _certificate(m["certificate"]),
                           int(m["starts"]), bool(m["global"])) for m in doc["minima"])  # fmt: skip
    return Instance(
        doc["id"],
        doc["scenario"],
        doc["weighting"],
        int(doc["step"]),
        float(doc["alpha"]),
        np.array(doc["state"], dtype=float),
        minima,
        int(doc["starts"]),
        int(doc["converged"]),
        int(doc.get("saddles", 0)),
    )


def load_set(path: Path = DATA) -> CertifiedSet:
    """Read and check a certified set (format, hash, scenario definitions unchanged)."""
    if not path.is_file():
        raise ConfigError(f"certified set: file not found: {path} (python -m benchmarks "
                          "certify --out FILE makes one)")  # fmt: skip
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"certified set: {path} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ConfigError(f"certified set: {path} is not a {FORMAT} file")
    if doc.get("sha256") != content_hash(doc):
        raise ConfigError(f"certified set: {path}: content does not match its sha256 "
                          "(edited by hand? regenerate it with certify)")  # fmt: skip
    for name, digest in doc["scenarios"].items():
        if scenario_digest(name) != digest:
            raise ConfigError(f"certified set: scenario {name!r} changed since {path} was "
                              "made (regenerate it with certify)")  # fmt: skip
    return CertifiedSet(tuple(parse_instance(i) for i in doc["instances"]), doc["closed_loops"],
                        doc["sha256"], doc)  # fmt: skip
