"""The report's real-time section: the worst-case table and verdicts from stored rows."""

from __future__ import annotations

import numpy as np
import pandas as pd

from reports.realtime import (
    nominal_runs,
    realtime_findings,
    realtime_limitations,
    split_deadline_runs,
    worst_case_table,
)


def _rows() -> pd.DataFrame:
    """Two solvers on two scenarios; sqp has one run whose first solve took 120 ms."""
    rows = []
    for solver, first, worst, misses in (("pmp", 5.0, 9.0, 0), ("sqp", 120.0, 120.0, 1)):
        for scenario in ("paper", "line"):
            late = misses if scenario == "line" else 0
            rows.append({"solver_label": solver, "scenario": scenario, "policy": "logistic",
                         "status": "ok", "solve_p99_ms": worst / 2, "solve_max_ms":
                         worst if late else worst / 3, "solve_first_ms": first if late else 2.0,
                         "deadline_misses": late, "deadline_stops": 0, "failures": 0,
                         "deadline_ms": np.nan})  # fmt: skip
    rows.append({**rows[0], "policy": "lexicographic", "solve_max_ms": 150.0,
                 "deadline_misses": 2})  # fmt: skip
    return pd.DataFrame(rows)


def test_the_worst_case_table_includes_the_cold_first_solve_and_gives_a_verdict() -> None:
    table = worst_case_table(_rows(), deadline=False)
    assert table is not None
    assert table["header"][:4] == [
        "solver",
        "runs",
        "line: the study's p99 / max (ms)",
        "paper: the study's p99 / max (ms)",
    ]
    rows = {r[0]: r for r in table["rows"]}
    assert set(rows) == {"pmp", "pmp (lexicographic)", "sqp"}  # a solving policy apart
    assert rows["pmp"][-1] == "real-time"
    assert rows["sqp"][2] == "60.0 / 120.0" and rows["sqp"][4] == "120.0"
    assert rows["sqp"][-1] == "not real-time: 1 steps over 100 ms in 1 of 2 runs, worst 120 ms"


def test_deadline_runs_are_kept_apart_and_counted_as_misses() -> None:
    free = _rows()
    held = free.assign(deadline_ms=100.0, deadline_misses=0, deadline_stops=3)
    both = pd.concat([free, held])
    split = split_deadline_runs(both)
    assert len(split[0]) == len(free) and len(split[1]) == len(held)
    table = worst_case_table(held, deadline=True)
    assert table is not None
    assert "missed deadlines" in table["header"]
    assert all(r[-1].startswith("real-time (6 solves stopped") for r in table["rows"]
               if r[0] != "pmp (lexicographic)")  # fmt: skip
    findings = realtime_findings(free, held)
    assert findings[0].startswith("Real time. Without a deadline, 1 of 3 solvers")
    assert findings[1].startswith("Real time. Under the 100 ms deadline, 3 of 3 solvers")


def test_failures_are_explained_where_the_method_explains_them() -> None:
    rows = _rows().assign(solver_label="sqp-gn[qp=daqp]", failures=5)
    notes = realtime_limitations(rows, rows.iloc[0:0])
    assert len(notes) == 1 and notes[0].startswith("sqp-gn[qp=daqp]: 25 failed solves")
    assert "converges linearly" in notes[0]


def test_a_deadline_run_stands_for_its_missing_free_run_only_if_the_deadline_never_acted(
) -> None:  # fmt: skip
    free = _rows().assign(weighting="logistic 1", seed=0)
    paper = free[free.scenario == "paper"]  # the free runs of paper only
    held = free.assign(deadline_ms=100.0)  # pmp line: clean; sqp line: 1 step late
    held.loc[(held.solver_label == "pmp") & (held.scenario == "paper"), "deadline_stops"] = 2
    nominal, acted = nominal_runs(paper, held)
    line = nominal[nominal.scenario == "line"]
    assert list(line.solver_label) == ["pmp"] and line.deadline_ms.notna().all()
    assert acted == 1  # sqp on line: its deadline acted, so no nominal run stands for it
    # a case with a free run keeps it, whatever its deadline twin did
    assert len(nominal[nominal.scenario == "paper"]) == len(paper)
    assert nominal[nominal.scenario == "paper"].deadline_ms.isna().all()
