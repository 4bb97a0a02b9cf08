"""The paper's claims, each checked against the stored runs: a verdict (holds, holds in
part, does not hold) and the numbers it rests on.

Which runs stand for "the paper's PMP", "the reference" or "an SQP with one linearisation
per step" comes from the solvers' declarations (family, reference, realtime) stamped into
the runs, never from their names. A claim whose runs are missing from a study is left out.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.harness.outcome import NO_SCORES
from benchmarks.studies.horizon import HORIZON_CSV
from formulations.scenario import Scenario
from formulations.vehicle import VehicleParams
from reports.analysis import median_step_ms
from reports.common import (
    PAPER_SCENARIOS,
    declared,
    family_of,
    fmt,
    plain_paper_runs,
    plural,
    reference_label,
    study_median_ms,
)

HOLDS, PARTLY, FAILS = "holds", "holds in part", "does not hold"
PAPER_BETAS = (0.1, 1.0, 10.0)
"""The logistic slopes the paper compares (its Fig. 3), which its claims are about."""
SURGE_TOLERANCE = 0.05
"""|mean surge - u_r| (m/s) within which the surge counts as holding the desired speed."""
LINEARISATION_RATIO = 2.0
"""A one-linearisation SQP within this factor of the PMP's step time contradicts "fast
because it avoids successive linearisations"."""
PMP_FAMILY, SQP_FAMILY = "barrier-pmp", "sqp"

Claim = dict[str, str]


def _claim(claim: str, source: str, verdict: str, evidence: str) -> Claim:
    return {"claim": claim, "source": source, "verdict": verdict, "evidence": evidence}


def _pick(t: pd.DataFrame, label: str, scenario: str, beta: float = 1.0) -> pd.Series | None:
    sel = t[(t.solver_label == label) & (t.scenario == scenario) & (t.policy == "logistic")]
    sel = sel[np.isclose(sel.beta.astype(float), beta)]
    return sel.iloc[0] if len(sel) else None


def _labels(t: pd.DataFrame, family: str, realtime: bool) -> list[str]:
    """Solver labels of ``family`` that are (not) real-time, by their stamped declarations."""
    return sorted(
        str(label) for label, g in t.groupby("solver_label")
        if family_of(g) == family and declared(g, "solver_realtime") == realtime
    )  # fmt: skip


def _plain_first(labels: list[str]) -> str | None:
    """The variant without options if there is one, else the first."""
    plain = [s for s in labels if "[" not in s]
    return (plain or labels)[0] if labels else None


def surge_claim(t: pd.DataFrame, scenarios: dict[str, Scenario]) -> Claim | None:
    """Fig. 2: the surge holds the desired speed, under both input penalties."""
    ref = reference_label(t)
    if ref is None or "paper" not in scenarios:
        return None
    a, b = _pick(t, ref, "paper"), _pick(t, ref, "paper-ff")
    if a is None or b is None:
        return None
    u_r = scenarios["paper"].surge_ref
    near = [abs(float(r.speed_mean) - u_r) <= SURGE_TOLERANCE for r in (a, b)]
    verdict = HOLDS if all(near) else (PARTLY if any(near) else FAILS)
    evidence = (f"Mean surge over the second half ({ref}, logistic beta = 1): "
                f"{a.speed_mean:.3f} m/s with the cost as printed (paper, |w|^2_R), "
                f"{b.speed_mean:.3f} m/s with the deviation from the feed-forward input "
                f"penalised (paper-ff), against u_r = {u_r:g} m/s. Holding {u_r:g} m/s takes "
                f"about {_holding_thrust(scenarios['paper'], u_r):.0f} N of surge thrust, which "
                "the printed R weight outbids.")  # fmt: skip
    return _claim("The surge settles at the desired speed u_r.", "Fig. 2", verdict, evidence)


def _holding_thrust(scenario: Scenario, surge: float) -> float:
    """The surge force (N) that holds ``surge`` (m/s) straight ahead in still water:
    the vehicle's drag ``X_u u + D_u u |u|`` (the paper's scenarios: a diagonal vehicle)."""
    v = scenario.vehicle
    assert isinstance(v, VehicleParams), "the paper's scenarios have the Falcon"
    return v.X_u * surge + v.D_u * surge * abs(surge)


def _converged(runs: pd.DataFrame, what: str) -> str:
    """``k of n WHAT reach the path for good between a s and b s; not: ...``."""
    conv = runs.convergence_time_s.dropna()
    lo, hi = (f"{conv.min():.1f}", f"{conv.max():.1f}") if len(conv) else ("", "")
    spread = (f" between {lo} s and {hi} s" if lo != hi else f" at {lo} s") if len(conv) else ""
    never = runs[runs.convergence_time_s.isna()]
    listed = ", ".join(f"{r.solver_label} on {r.scenario}" for r in never.head(6).itertuples())
    more = f" and {len(never) - 6} more" if len(never) > 6 else ""
    return (f"{len(conv)} of {len(runs)} {what} reach the path for good{spread}"
            + (f" (not: {listed}{more})" if len(never) else ""))  # fmt: skip


def convergence_claim(t: pd.DataFrame) -> Claim | None:
    """The vehicle converges to the path (error below 5 cm for good) under the logistic
    weight: judged on the reference solver's runs of the paper's scenarios (the controller
    as posed, solved to tolerance); every solver's runs and the scenarios beyond the paper
    are the evidence around it."""
    ref = reference_label(t)
    runs = t[(t.policy == "logistic") & (~t.status.isin(NO_SCORES))]
    paper = runs[runs.scenario.isin(PAPER_SCENARIOS)]
    mine = paper[paper.solver_label == ref]
    if ref is None or mine.empty:
        return None
    share = float(mine.convergence_time_s.notna().mean())
    verdict = HOLDS if share == 1.0 else (PARTLY if share > 0.0 else FAILS)
    parts = [_converged(mine, f"{ref} runs of the paper's scenarios"),
             _converged(paper, "runs of every solver there")]  # fmt: skip
    beyond = runs[~runs.scenario.isin(PAPER_SCENARIOS)]
    if len(beyond):
        parts.append(_converged(beyond, "runs of the scenarios beyond the paper"))
    evidence = "Logistic weight: " + "; ".join(parts) + "."
    return _claim("The vehicle converges to the path.", "Fig. 1", verdict, evidence)


def beta_claim(t: pd.DataFrame) -> Claim | None:
    """IV-C: a larger beta converges faster (the reference solver, scenario paper)."""
    ref = reference_label(t)
    rows = [_pick(t, ref, "paper", beta) for beta in PAPER_BETAS] if ref else []
    if not rows or any(r is None for r in rows):
        return None
    times = [float(r.convergence_time_s) if r is not None else math.nan for r in rows]
    finite = [x if math.isfinite(x) else math.inf for x in times]
    falling = all(b < a for a, b in itertools.pairwise(finite))
    verdict = HOLDS if falling else (PARTLY if finite[-1] < finite[0] else FAILS)
    pairs = zip(PAPER_BETAS, times, strict=True)
    listed = ", ".join(f"beta = {b:g}: {fmt(x, '{:.1f}')} s" for b, x in pairs)
    return _claim("A larger beta gives faster convergence.", "section IV-C", verdict,
                  f"Convergence time ({ref}, paper): {listed}.")  # fmt: skip


def constraint_claim(t: pd.DataFrame) -> Claim | None:
    """Fig. 3: the applied inputs stay within their bounds."""
    ok = t[~t.status.isin(NO_SCORES)]
    if ok.empty:
        return None
    violations = int(ok.violations.fillna(0).sum())
    margins = [c for c in ("margin_Fu", "margin_Fv", "margin_Fr") if c in ok]
    thrust = min(float(ok[c].min()) for c in margins) if margins else math.nan
    active = ok[ok[margins].min(axis=1) < 1e-6] if margins else ok.iloc[:0]
    evidence = (f"{violations} input-bound violations over {len(ok)} runs; the smallest "
                f"thrust margin is {fmt(thrust, '{:.3f}')} of the range; a thrust bound is "
                f"active in {len(active)} runs.")  # fmt: skip
    return _claim(
        "The inputs stay within their bounds.",
        "Fig. 3",
        HOLDS if violations == 0 else FAILS,
        evidence,
    )


def _horizon_lead(root: Path, pmp: str, ref: str) -> str:
    """``the lead ... from Ax at N = 10 to Bx at N = 80`` from horizon.csv, or ""."""
    path = root / HORIZON_CSV
    if not path.is_file():
        return ""
    h = pd.read_csv(path)
    mine, theirs = h[h.solver == pmp].set_index("N"), h[h.solver == ref].set_index("N")
    Ns = sorted(set(mine.index) & set(theirs.index))
    if len(Ns) < 2:
        return ""
    lead = [float(theirs.median_ms[n]) / float(mine.median_ms[n]) for n in Ns]
    listed = ", ".join(f"{x:.1f}x at N = {n}" for n, x in zip(Ns, lead, strict=True))
    return f" Against the horizon (horizon study), {pmp}'s lead over {ref}: {listed}."


def speed_claim(t: pd.DataFrame, root: Path) -> Claim | None:
    """The paper's PMP is fast because it avoids successive linearisations: its step time
    against the reference's, its Newton steps per instant, and the fastest SQP that makes
    one linearisation per step."""
    plain = plain_paper_runs(t)
    pmp, ref = _plain_first(_labels(plain, PMP_FAMILY, False)), reference_label(plain)
    if pmp is None or ref is None:
        return None
    mine, theirs = plain[plain.solver_label == pmp], plain[plain.solver_label == ref]
    pmp_ms, ref_ms = median_step_ms(mine), median_step_ms(theirs)
    newton = float(mine.iterations_median.astype(float).median())
    evidence = (f"Median step time over the paper scenarios' fixed and logistic runs: {pmp} "
                f"{pmp_ms:.3f} ms, {ref} {ref_ms:.3f} ms ({ref_ms / pmp_ms:.1f}x). {pmp} "
                f"takes a median {newton:.0f} Newton steps per sampling instant, each a "
                "linearisation of its optimality conditions.")  # fmt: skip
    rti = {s: median_step_ms(plain[plain.solver_label == s])
           for s in _labels(plain, SQP_FAMILY, True)}  # fmt: skip
    close = False
    if rti:
        best = min(rti, key=lambda s: rti[s])
        close = rti[best] <= LINEARISATION_RATIO * pmp_ms
        evidence += (f" {best}, one linearisation and one QP per step, takes "
                     f"{rti[best]:.3f} ms ({rti[best] / pmp_ms:.1f}x {pmp}'s).")  # fmt: skip
    evidence += _horizon_lead(root, pmp, ref)
    verdict = FAILS if pmp_ms >= ref_ms else (PARTLY if (close or newton > 1) else HOLDS)
    return _claim("The PMP solves the MO-MPC problem fast because it avoids successive "
                  "linearisations.", "sections I and IV-A", verdict, evidence)  # fmt: skip


def stability_claim(t: pd.DataFrame) -> Claim | None:
    """Section V with eq. (22): under the stabilizing weight the value V does not rise."""
    ref = reference_label(t)
    if ref is None or "value_increases" not in t:
        return None
    for scenario in PAPER_SCENARIOS:
        sc = t[(t.scenario == scenario) & (t.solver_label == ref)]
        stab = sc[(sc.policy == "stabilizing") & (sc.slack.fillna(0) == 0)] if "slack" in sc \
            else sc[sc.policy == "stabilizing"]  # fmt: skip
        log = sc[(sc.policy == "logistic") & np.isclose(sc.beta.astype(float), 10.0)]
        if len(stab) and len(log):
            a, b = log.iloc[0], stab.iloc[0]
            rises, bound = int(b.value_increases), int(b.weight_increases)
            verdict = HOLDS if rises == 0 else (PARTLY if bound == 0 else FAILS)
            evidence = (
                f"{ref}, {scenario}, beta = 10: V rose at {rises} steps with the stabilizing "
                f"weight ({int(a.value_increases)} with the plain logistic weight; largest "
                f"rise {b.value_increase_max:.1%}); the weight itself put V above eq. (22)'s "
                f"bound at {bound} steps ({int(a.weight_increases)} logistic). The remaining "
                "rises come from the shifted sequence (no terminal ingredients, the speed "
                f"reference restarted each instant). Cost: {b.solves_per_step:.2f} solves per "
                f"step, median {study_median_ms(b) / study_median_ms(a):.1f}x the logistic step "
                "(the study's own step times of both)."
            )
            return _claim("With the stabilizing weight of eq. (22) the value function does "
                          "not rise.", "section V, eq. (22)", verdict, evidence)  # fmt: skip
    return None


CHECKS: tuple[Callable[[pd.DataFrame], Claim | None], ...] = (
    beta_claim,
    constraint_claim,
    stability_claim,
)


def paper_claims(t: pd.DataFrame, root: Path, scenarios: dict[str, Scenario]) -> list[Claim]:
    """Every claim the study has the runs for, in a fixed order, the speed claim first
    (``scenarios``: the study's scenarios by name, as the store kept them)."""
    out = [speed_claim(t, root), convergence_claim(t), surge_claim(t, scenarios),
           *(check(t) for check in CHECKS)]  # fmt: skip
    return [c for c in out if c is not None]


def verdict_counts(claims: list[Claim]) -> dict[str, Any]:
    """How many claims hold, hold in part and do not hold, and ``text``, the summary line's
    words for them (``1 holds, 2 hold in part, 0 do not``)."""
    counts: dict[str, Any] = {v: sum(c["verdict"] == v for c in claims)
                              for v in (HOLDS, PARTLY, FAILS)}  # fmt: skip

    counts["text"] = ", ".join([plural(counts[HOLDS], "holds", "hold"),
                                plural(counts[PARTLY], "holds in part", "hold in part"),
                                plural(counts[FAILS], "does not", "do not")])  # fmt: skip
    return counts
