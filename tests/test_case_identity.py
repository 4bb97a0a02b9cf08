"""A case's identity, run key and stored columns do not depend on how the case holds its
policy and solver: the values below were computed from the code before ``PolicySpec`` and
``SolverRef`` (commit f978be6), so stored results, resume and the parity check's keys
still match."""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np
import pytest

from benchmarks.harness.cases import CaseConfig
from benchmarks.harness.run_task import Task, row_base
from benchmarks.policies.policy_spec import PolicySpec, fixed, logistic

CASES = {
    "logistic": (CaseConfig("pmp", logistic(1.0)), "3b283444865c930a",
                 "pmp/logistic(beta=1)/paper"),
    "fixed": (CaseConfig("sqp", fixed(0.5), scenario="paper-ff",
                         solver_options={"qp_solver": "daqp"}, steps=60),
              "246db06be59717b8", "sqp[qp=daqp]/fixed(alpha=0.5)/paper-ff"),
    "stabilizing": (CaseConfig("ipopt", PolicySpec.of("stabilizing", beta=10.0, slack=0.05),
                               seed=3, initial_offset_m=3.0, initial_heading="any"),
                    "54516da2f7c07d7a", "ipopt/stabilizing(beta=10,slack=0.05)/paper/seed=3"),
    "lexicographic": (CaseConfig("pmp-rt", PolicySpec("lexicographic"), scenario="current",
                                 deadline_ms=100.0),
                      "325fa9753bf9c758", "pmp-rt/lexicographic(eps=0.05)/current/deadline=100ms"),
}  # fmt: skip
"""Case, the hash of its identity (the run hash's case part) and its run key at f978be6."""
COLUMNS = {
    "logistic": ("pmp", "logistic", {"beta": 1.0}),
    "fixed": ("sqp[qp=daqp]", "fixed", {"alpha": 0.5}),
    "stabilizing": ("ipopt", "stabilizing", {"beta": 10.0, "slack": 0.05}),
    "lexicographic": ("pmp-rt", "lexicographic", {"eps": 0.05}),
}
"""The stored row's solver label, policy and policy columns (NaN for the others) there."""


def _identity_hash(case: CaseConfig) -> str:
    part = {k: v for k, v in case.identity().items() if k != "scenario"}
    return hashlib.sha256(json.dumps(part, sort_keys=True, default=str).encode()).hexdigest()[:16]


@pytest.mark.parametrize("name", list(CASES))
def test_a_case_s_identity_and_key_are_as_before(name: str) -> None:
    case, digest, key = CASES[name]
    assert case.label() == key
    assert _identity_hash(case) == digest


@pytest.mark.parametrize("name", list(COLUMNS))
def test_a_case_s_stored_columns_are_as_before(name: str) -> None:
    label, kind, params = COLUMNS[name]
    row: dict[str, Any] = row_base(Task(CASES[name][0], "h", {"commit": "c"}))
    assert (row["solver_label"], row["policy"]) == (label, kind)
    for option in ("alpha", "beta", "eps", "slack"):
        value = row[option]
        assert value == params[option] if option in params else np.isnan(value)


def test_the_identity_changes_with_the_policy() -> None:
    base = _identity_hash(CaseConfig("pmp", logistic(1.0)))
    others = [CaseConfig("pmp", logistic(2.0)), CaseConfig("pmp", fixed(0.5)),
              CaseConfig("pmp", PolicySpec.of("stabilizing", beta=1.0))]  # fmt: skip
    assert base not in {_identity_hash(c) for c in others}
