"""Conformance of one solver: the certified open-loop set and two closed loops.

Each certified instance is solved once from a cold start (``reset`` first, no warm
start), timed, and judged by the solver's contract
(:mod:`benchmarks.studies.solver_contracts`) against
every certified local minimum of the instance: the answer *matches* a minimum when its
cost gap and first-input error are within the tolerances (the global minimum is tried
first). Then the closed loops (paper and paper-ff, logistic beta = 1) are run as
``run`` runs them and compared with IPOPT's reference in the set. The solver conforms when
every instance and both closed loops pass. A wrong answer fails whatever its status, and
a SUCCESS status on it is reported as such (the status is part of the contract); a right
answer under an honest non-success status (e.g. the iteration limit reached at a certified
minimum) passes and is noted. Closed loops are judged on their scores; their failed solves
are counted and noted.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from benchmarks.harness.cases import CaseConfig, run_case
from benchmarks.policies.policy_spec import PolicySpec
from benchmarks.studies.certified_set import CertifiedSet, Instance
from benchmarks.studies.contract import Argv, Study
from benchmarks.studies.solver_contracts import Tolerances, tolerances
from formulations.errors import ConfigError
from formulations.problem import Problem
from solvers.base import FloatArray, Solver, SolveResult, Status
from solvers.reference import SolverRef
from solvers.registry import check_solver_name, make_solver

CONFORMANCE_INSTANCES_CSV = "conformance.csv"
CONFORMANCE_LOOPS_CSV = "conformance_loops.csv"
CONFORMANCE_VERDICTS_CSV = "conformance_verdicts.csv"

CLAIMS_SUCCESS = "claims success where the answer is wrong"
NOT_MEASURED = {k: math.nan for k in ("cost", "gap_rel", "match_gap_rel", "first_input_err",
                                      "bound_margin")}  # fmt: skip


@dataclass(frozen=True)
class Candidate:
    """A solver under test (registered or plugin, with its options), its label and
    contract."""

    ref: SolverRef

    @property
    def label(self) -> str:
        return self.ref.label

    @property
    def contract(self) -> str:
        return check_solver_name(self.ref.name).contract

    @property
    def declared(self) -> str:
        """The registry's declared reason for not conforming ("" for none)."""
        return check_solver_name(self.ref.name).nonconformance


@dataclass
class Verdict:
    """The outcome for one solver."""

    solver: str
    contract: str
    conforms: bool
    reasons: list[str]
    tolerance_text: str
    declared: str = ""
    notes: list[str] = field(default_factory=list)
    accuracy: str = ""

    def line(self) -> str:
        """``verdict: ...`` as printed."""
        if self.conforms:
            extra = f" ({'; '.join(self.notes)})" if self.notes else ""
            return f"verdict: {self.solver} conforms (contract {self.contract}){extra}"
        head = f"verdict: {self.solver} does not conform (contract {self.contract})"
        if self.declared:
            head += f", as declared in the registry ({self.declared})"
        return f"{head}: {'; '.join(self.reasons)}"


def select(instances: tuple[Instance, ...], per_class: int | None) -> list[Instance]:
    """Every instance, or ``per_class`` of each class (spread over its sampling instants)."""
    if per_class is None:
        return list(instances)
    classes: dict[str, list[Instance]] = {}
    for inst in instances:
        classes.setdefault(inst.klass, []).append(inst)
    out = []
    for members in classes.values():
        picks = np.unique(np.linspace(0, len(members) - 1, min(per_class, len(members))).round())
        out += [members[int(i)] for i in picks]
    return out


def barrier_gamma(solver: Solver, tol: Tolerances) -> float:
    """The barrier weight a ``barrier`` solver reports (0 for the other contracts)."""
    if not tol.gammas_per_bound:
        return 0.0
    gamma = solver.settings().get("gamma")
    if not isinstance(gamma, (int, float)) or not gamma > 0:
        raise ConfigError(f"solver {solver.name!r}: contract barrier needs settings()['gamma'] "
                          f"(its barrier weight), got {gamma!r}")  # fmt: skip
    return float(gamma)


def judge(problem: Problem, inst: Instance, x: FloatArray, status: Status, tol: Tolerances,
          gamma: float) -> dict[str, Any]:  # fmt: skip
    """The judged figures of one answer ``x`` (N, nu) and its ``passed`` flag and reason."""
    width = problem.ub - problem.lb
    best = inst.best
    row: dict[str, Any] = {"status": status.value, "matched": "none"}
    if x.shape != (problem.N, problem.nu) or not np.all(np.isfinite(x)):
        kind = reason = f"non-finite or mis-shaped inputs {x.shape}"
        if status.ok and tol.judge_optimum:
            kind, reason = CLAIMS_SUCCESS, f"{CLAIMS_SUCCESS}: {reason}"
        return {**row, "passed": False, "kind": kind, "reason": reason, **NOT_MEASURED}
    cost = problem.evaluate(inst.state, x, inst.alpha)[0]
    margin = float(np.min(np.minimum(x - problem.lb, problem.ub - x) / width))
    scale = max(abs(best.certificate.cost), 1.0)
    gap_rel = (cost - best.certificate.cost) / scale
    row.update(cost=cost, gap_rel=gap_rel, match_gap_rel=gap_rel, bound_margin=margin,
               first_input_err=float(np.max(np.abs(x[0] - best.x[0]) / width)))  # fmt: skip
    wrong = []
    if margin < 0.0:
        wrong.append(f"inputs outside their bounds: by {-margin:.1e} of the range")
    elif tol.strictly_inside and margin <= 0.0:
        wrong.append("inputs on their bounds: a barrier solution stays strictly inside")
    notes = []
    if tol.judge_optimum:
        for i, m in enumerate(inst.minima):
            c = m.certificate
            gap = cost - c.cost
            allowed = tol.allowed_gap(c.cost, c.active, gamma)
            first = float(np.max(np.abs(x[0] - m.x[0]) / width))
            if -tol.cost_rel * max(abs(c.cost), 1.0) <= gap <= allowed and \
                    first <= tol.first_input_frac:  # fmt: skip
                row.update(matched="global" if i == 0 else f"local {i + 1}",
                           first_input_err=first,
                           match_gap_rel=gap / max(abs(c.cost), 1.0))  # fmt: skip
                break
        else:
            allowed_rel = tol.allowed_gap(best.certificate.cost, best.certificate.active,
                                          gamma) / scale  # fmt: skip
            if row["gap_rel"] < -tol.cost_rel:
                row["matched"] = "below"
                notes.append(f"{row['gap_rel']:.1e} below the certified optimum")
            else:
                wrong.append(f"off the optimum: cost gap {row['gap_rel']:.1e} (allowed "
                             f"{allowed_rel:.1e}), first input error "
                             f"{row['first_input_err']:.1e} of the range (allowed "
                             f"{tol.first_input_frac:.0e})")  # fmt: skip
        if not wrong and not status.ok:
            notes.append(f"status {status.value} at a certified minimum")
    if not wrong:
        return {**row, "passed": True, "kind": "", "reason": "; ".join(notes)}
    if status.ok and tol.judge_optimum:
        kind, reason = CLAIMS_SUCCESS, f"{CLAIMS_SUCCESS}: {'; '.join(wrong)}"
    else:
        kind, reason = wrong[0].split(":")[0], f"{'; '.join(wrong)} (status {status.value})"
    return {**row, "passed": False, "kind": kind, "reason": reason}


def _cold_solve(solver: Solver, inst: Instance) -> tuple[SolveResult | None, float, str]:
    solver.reset()
    tic = time.perf_counter()
    try:
        result = solver.solve(inst.state, inst.alpha, None)
    except Exception as exc:  # a crashing solver fails the instance, not the command
        return None, time.perf_counter() - tic, f"{type(exc).__name__}: {exc}".splitlines()[0]
    return result, time.perf_counter() - tic, ""


def run_instances(candidate: Candidate, cset: CertifiedSet, instances: list[Instance],
                  problems: dict[str, Problem]
                  ) -> tuple[list[dict[str, Any]], float, dict[str, Any]]:  # fmt: skip
    """One row per instance, the barrier weight the solver ran with and its settings."""
    tol = tolerances(candidate.contract)
    rows = []
    gamma = 0.0
    settings: dict[str, Any] = {}
    solvers: dict[str, Solver] = {}
    for inst in instances:
        if inst.scenario not in solvers:
            solvers[inst.scenario] = make_solver(candidate.ref.name, problems[inst.scenario],
                                                 **candidate.ref.options)  # fmt: skip
            gamma = barrier_gamma(solvers[inst.scenario], tol)
            settings = solvers[inst.scenario].settings()
        result, elapsed, error = _cold_solve(solvers[inst.scenario], inst)
        base = {
            "solver": candidate.label,
            "contract": candidate.contract,
            "id": inst.id,
            "class": inst.klass,
            "scenario": inst.scenario,
            "alpha": inst.alpha,
            "minima": len(inst.minima),
            "time_ms": elapsed * 1e3,
            "set_sha256": cset.sha256,
        }
        if result is None:
            rows.append({**base, "status": "failed", "iterations": 0, "matched": "none",
                         "passed": False, "kind": "raised an exception",
                         "reason": f"raised {error}", **NOT_MEASURED})  # fmt: skip
            continue
        x = np.asarray(result.x, dtype=float)
        rows.append(
            {
                **base,
                "iterations": result.nit,
                **judge(problems[inst.scenario], inst, x, result.status, tol, gamma),
            }
        )
    return rows, gamma, settings


def run_closed_loops(candidate: Candidate, cset: CertifiedSet) -> list[dict[str, Any]]:
    """One row per reference closed loop: the candidate's scores, the reference's, verdict."""
    tol = tolerances(candidate.contract)
    rows = []
    for scenario, ref in sorted(cset.closed_loops.items()):
        policy = PolicySpec.of_value("logistic", float(ref["beta"]))
        case = CaseConfig(solver=candidate.ref.name, policy=policy, scenario=scenario,
                          solver_options=dict(candidate.ref.options))  # fmt: skip
        summary, _, _ = run_case(case)
        rms, ref_rms = summary["path_rms_m"], float(ref["path_rms_m"])
        wrong = []
        rel = (rms - ref_rms) / ref_rms if rms is not None else math.nan
        if summary["status"] == "diverged":
            wrong.append(f"diverged: {summary['message']}")
        elif summary["convergence_time_s"] is None or rms is None:
            wrong.append("never converged to the path (within 5 cm for good)")
        elif not abs(rel) <= tol.path_rms_rel:
            wrong.append(f"path RMS {rms * 1e3:.2f} mm against {ref_rms * 1e3:.2f} mm "
                         f"({rel:+.1%}, allowed {tol.path_rms_rel:.0%})")  # fmt: skip
        surge = abs(summary["speed_mean"] - float(ref["speed_mean"]))
        if not surge <= tol.surge_abs:
            wrong.append(
                f"mean surge {summary['speed_mean']:.4f} m/s against "
                f"{float(ref['speed_mean']):.4f} (allowed {tol.surge_abs:g})"
            )
        if summary["violations"]:
            wrong.append(f"{summary['violations']} input-bound violations")
        rows.append({
            "solver": candidate.label, "scenario": scenario, "steps": summary["steps"],
            "path_rms_m": rms, "reference_path_rms_m": ref_rms, "path_rms_rel": rel,
            "speed_mean": summary["speed_mean"], "reference_speed_mean": ref["speed_mean"],
            "convergence_time_s": summary["convergence_time_s"],
            "reference_convergence_time_s": ref["convergence_time_s"],
            "failures": summary["failures"], "violations": summary["violations"],
            "solve_median_ms": summary["solve_median_ms"], "passed": not wrong,
            "reason": "; ".join(wrong),
        })  # fmt: skip
    return rows


def accuracy_text(candidate: Candidate, settings: dict[str, Any]) -> str:
    """``tol=1e-08``: the declared accuracy knob (and the keywords its sweep sets with it,
    e.g. the PMP's step tolerance) at the values the solver ran with; "" without a knob."""
    spec = check_solver_name(candidate.ref.name)
    if spec.accuracy_option is None:
        return ""
    keys = [spec.accuracy_option]
    keys += sorted({k for p in spec.accuracy_points() for k in p} - {spec.accuracy_option})
    parts = []
    for key in keys:
        value = candidate.ref.options.get(key, settings.get(key))
        parts.append(f"{key}={value:g}" if isinstance(value, (int, float)) else f"{key}={value}")
    return ",".join(parts)


def verdict(candidate: Candidate, rows: list[dict[str, Any]], loops: list[dict[str, Any]],
            gamma: float, accuracy: str) -> Verdict:  # fmt: skip
    """Collect the failures into reasons (the worst instance named for each kind)."""
    tol = tolerances(candidate.contract)
    reasons: list[str] = []
    failed = [r for r in rows if not r["passed"]]
    kinds: dict[str, list[dict[str, Any]]] = {}
    for r in failed:
        kinds.setdefault(str(r["kind"]), []).append(r)
    for kind, members in kinds.items():
        worst = max(members, key=lambda r: abs(r["gap_rel"]) if math.isfinite(r["gap_rel"])
                    else math.inf)  # fmt: skip
        detail = str(worst["reason"]).removeprefix(f"{kind}: ")
        reasons.append(f"{len(members)} of {len(rows)} instances: {kind} (worst "
                       f"{worst['id']}: {detail})")  # fmt: skip
    for loop in loops:
        if not loop["passed"]:
            reasons.append(f"closed loop {loop['scenario']}: {loop['reason']}")
    notes = []
    below = [r for r in rows if r["matched"] == "below"]
    if below:
        notes.append(f"{len(below)} answers below the certified optimum: the set's global "
                     "minimum is not global there")  # fmt: skip
    unsure = sum(str(r["reason"]).startswith("status ") for r in rows if r["passed"])
    if unsure:
        notes.append(f"{unsure} of {len(rows)} instances answered right under a non-success "
                     "status")  # fmt: skip
    failed_solves = sum(int(loop["failures"]) for loop in loops)
    if failed_solves:
        notes.append(f"{failed_solves} failed solves in the closed loops")
    local = sum(str(r["matched"]).startswith("local") for r in rows)
    if local:
        notes.append(f"{local} of {len(rows)} instances at a certified local, not the global, "
                     "minimum")  # fmt: skip
    return Verdict(candidate.label, candidate.contract, not reasons, reasons,
                   tol.describe(gamma if tol.gammas_per_bound else None), candidate.declared,
                   notes, accuracy)  # fmt: skip


def stopped_verdict(candidate: Candidate, how: str) -> Verdict:
    """The verdict on a solver whose conformance run did not finish (its process crashed
    or passed a limit; ``how`` says what happened): it does not conform, for that reason."""
    tol = tolerances(candidate.contract)
    return Verdict(candidate.label, candidate.contract, False,
                   [f"the check did not finish: {how}"], tol.describe(None),
                   candidate.declared)  # fmt: skip


def check(
    candidate: Candidate,
    cset: CertifiedSet,
    per_class: int | None = None,
    closed_loops: bool = True,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], Verdict]:
    """Run the whole conformance of one solver: (instance rows, closed-loop rows, verdict)."""
    problems = cset.problems()
    instances = select(cset.instances, per_class)
    rows, gamma, settings = run_instances(candidate, cset, instances, problems)
    loops = run_closed_loops(candidate, cset) if closed_loops else []
    return rows, loops, verdict(candidate, rows, loops, gamma, accuracy_text(candidate, settings))


def speed_variants() -> list[str]:
    """The solver specs with options (the QP-backend variants) of ``configs/speed.toml``."""
    from benchmarks.harness.suite_config import CONFIG_DIR
    from formulations.toml_files import read_toml

    doc = read_toml(CONFIG_DIR / "speed.toml", "config", "speed")
    return [s for s in doc.get("solvers", []) if isinstance(s, str) and "[" in s]


def _conformance_argv(d: str) -> Argv:
    """Every registered solver at its default options and the speed config's QP-backend
    variants: each solver the report gives a speed verdict has a conformance verdict."""
    solvers = ",".join(["registered", *speed_variants()])
    return (("conformance", "--solver", solvers, "--workers", "2", "--out", d, "--no-fail"),)


STUDIES = (
    Study("conformance", "conformance",
          "every registered solver's and the speed runs' QP-backend variants' cold solves "
          "on the certified set", _conformance_argv,
          (CONFORMANCE_INSTANCES_CSV, CONFORMANCE_LOOPS_CSV, CONFORMANCE_VERDICTS_CSV),
          alone=False, order=70),
)  # fmt: skip
