"""Solver failures inside a run: fallback, counters, cold start, divergence; interruption."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmarks.harness.closed_loop import run_closed_loop
from benchmarks.policies.policy_spec import logistic
from formulations.problem import Problem
from formulations.weights import LogisticWeight
from solvers.registry import REGISTRY, SolverSpec, register
from solvers.warmstart import shift
from tests.conftest import experiment_of
from tests.doubles import FaultySolver

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def faulty_registered() -> Iterator[None]:
    register(SolverSpec("faulty", "tests.doubles", "FaultySolver", ("casadi",), "test double"))
    yield
    REGISTRY.pop("faulty", None)


def _run(problem: Problem, solver: FaultySolver, steps: int = 20) -> object:
    solver.setup(problem)
    return run_closed_loop(
        problem, experiment_of(problem), solver, LogisticWeight(1.0), steps=steps
    )


def test_failed_solves_fall_back_to_the_shifted_previous_solution(paper: Problem) -> None:
    reference = _run(paper, FaultySolver(), steps=8)
    solver = FaultySolver(fail_on=(5, 6))
    log = _run(paper, solver, steps=8)
    assert log.status[5] == log.status[6] == "failed"  # type: ignore[attr-defined]
    assert log.fallback.tolist() == [False] * 5 + [True, True, False]  # type: ignore[attr-defined]
    assert log.failures == 2  # type: ignore[attr-defined]
    # up to step 4 the runs are identical; at step 5 the input is the step-4 plan's second
    assert np.allclose(log.inputs[:5], reference.inputs[:5])  # type: ignore[attr-defined]
    assert not np.any(log.inputs[5:7] == 123.0)  # type: ignore[attr-defined]
    assert np.all(log.inputs >= paper.lb) and np.all(log.inputs <= paper.ub)  # type: ignore[attr-defined]


def test_fallback_input_is_the_plan_of_the_last_good_solve(paper: Problem) -> None:
    solver = FaultySolver(fail_on=(3,))
    solver.setup(paper)
    plans = []
    original = solver._inner.solve

    def spy(*args: object, **kwargs: object) -> object:
        result = original(*args, **kwargs)  # type: ignore[arg-type]
        plans.append(result)
        return result

    solver._inner.solve = spy  # type: ignore[method-assign]
    log = run_closed_loop(paper, experiment_of(paper), solver, LogisticWeight(1.0), steps=5)
    xi3 = paper.wrap_heading(log.states[3])
    _, expected = shift(paper, plans[2], xi3)
    assert np.allclose(log.inputs[3], np.clip(expected[0], paper.lb, paper.ub))


def test_consecutive_failures_trigger_a_cold_start(paper: Problem) -> None:
    solver = FaultySolver(fail_on=(5, 6, 7))
    log = _run(paper, solver, steps=12)
    assert log.cold_restarts == 1  # type: ignore[attr-defined]
    assert solver.warm_seen[:5] == [False, True, True, True, True]
    assert solver.warm_seen[8] is False  # the solve after three failures in a row is cold
    assert solver.warm_seen[9] is True


def test_an_exception_is_a_recorded_failure(paper: Problem) -> None:
    log = _run(paper, FaultySolver(raise_on=(2,)), steps=6)
    assert log.status[2] == "failed"  # type: ignore[attr-defined]
    assert "injected exception" in log.message  # type: ignore[attr-defined]
    assert log.run_status == "ok" and len(log.states) == 7  # type: ignore[attr-defined]


def test_nan_inputs_stop_the_run_as_diverged(paper: Problem) -> None:
    log = _run(paper, FaultySolver(nan_on=4), steps=10)
    assert log.run_status == "diverged"  # type: ignore[attr-defined]
    assert len(log.states) == 5 and len(log.inputs) == 5  # type: ignore[attr-defined]
    assert np.all(np.isfinite(log.states))  # type: ignore[attr-defined]


def test_faulty_solver_in_a_case_gives_a_diverged_summary(faulty_registered: None) -> None:
    from benchmarks.harness.cases import CaseConfig, run_case

    summary, steps, _ = run_case(
        CaseConfig(solver="faulty", policy=logistic(1.0), steps=10, solver_options={"nan_on": 3})
    )
    assert summary["status"] == "diverged"
    assert len(steps) == 4


@pytest.mark.parametrize(("sig", "workers"), [
    (signal.SIGKILL, "1"), (signal.SIGTERM, "1"), (signal.SIGTERM, "2"), (signal.SIGINT, "1"),
])  # fmt: skip
def test_an_interrupted_suite_loses_nothing_and_resumes(tmp_path: Path, sig: int,
                                                        workers: str) -> None:  # fmt: skip
    config = tmp_path / "c.toml"
    # 12 full-length runs; the table is first written as soon as the first run ends (later
    # rewrites come every TABLE_EVERY_S), and the signal lands then, while most are to come
    config.write_text('solvers = ["pmp", "ipopt", "pmp-rt"]\nscenarios = ["paper", "paper-ff"]\n'
                      'policies = [{kind = "logistic", beta = 1.0}, '
                      '{kind = "fixed", alpha = 0.5}]\n')  # fmt: skip
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "benchmarks", "suite", "--config", str(config), "--workers",
           workers, "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    deadline = time.monotonic() + 120
    results = out / "results.csv"
    while time.monotonic() < deadline:
        if results.is_file() and len(pd.read_csv(results)) >= 1:
            break
        time.sleep(0.05)
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    if sig in (signal.SIGTERM, signal.SIGINT):
        assert proc.returncode == 130, err
        assert err.strip().splitlines()[-1].startswith("error: interrupted;"), err
    done = pd.read_csv(results)
    assert 1 <= len(done) < 12, "kill the suite before it finishes"
    assert (done.status == "ok").all()
    assert all((out / "runs" / f"{h}.parquet").is_file() for h in done.hash)
    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    final = pd.read_csv(results)
    assert len(final) == 12 and (final.status == "ok").all()
    kept = final.set_index("key").loc[done.key]
    assert list(kept.hash) == list(done.hash)
    assert np.allclose(kept.wall_s, done.wall_s)  # completed runs were skipped, not redone
    assert not list(out.glob(".*.tmp")) and not list((out / "runs").glob(".*.tmp"))


def test_outcomes_read_consistently(faulty_registered: None) -> None:
    """status, success, failures and message of the same vocabulary (docs/outputs.md):
    failed solves make status ``failures`` and are counted and named in the message; a
    diverged run is never a success and says where it stopped."""
    from benchmarks.harness.cases import CaseConfig, run_case

    def outcome(**options: object) -> dict[str, object]:
        case = CaseConfig(solver="faulty", policy=logistic(1.0), steps=30, solver_options=options)
        summary = run_case(case)[0]
        return {k: summary[k] for k in ("status", "success", "failures", "message",
                                        "convergence_time_s")}  # fmt: skip

    clean = outcome()
    assert clean["status"] == "ok" and clean["failures"] == 0
    assert clean["message"] == f"success: converged at {clean['convergence_time_s']:.1f} s; " \
        "all 30 solves succeeded"  # fmt: skip
    failed = outcome(fail_on=(2, 5), raise_on=(7,))
    assert failed["status"] == "failures" and failed["failures"] == 3
    expected = ("3 of 30 solves failed (first at t = 0.2 s: failed; RuntimeError: injected "
                "exception at call 7), the shifted previous solution applied")  # fmt: skip
    assert expected in str(failed["message"])
    assert str(failed["message"]).startswith(
        "success: " if failed["success"] else "not a success: "
    )
    diverged = outcome(nan_on=3)
    assert diverged["status"] == "diverged" and diverged["success"] is False
    assert str(diverged["message"]).startswith("not a success: diverged at t = 0.3 s "
                                               "(non-finite input from the solver")  # fmt: skip
