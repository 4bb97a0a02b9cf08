"""The parity check of a refactoring: the same closed loops in the working tree and in
another commit's, their trajectories and scores compared to the last bit.

Both trees run ``python -m benchmarks suite --config CONFIG`` (the stable command line, so
that any two commits can be compared) into folders of their own, with one compile cache;
then every run of the config is compared by key: each trace column (plant states,
applied inputs, alpha, path error, iterations, status, the predicted objectives) and each
score of ``results.csv``, exactly. Timing columns are left out: they are the only ones
allowed to differ.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.gate.commit_tree import commit_tree
from benchmarks.harness.environment import ROOT
from benchmarks.harness.score_catalogue import DETERMINISTIC
from benchmarks.harness.store import load_results, load_trace
from formulations.errors import ConfigError
from solvers.compile_cache import CACHE

CONFIG = "parity"
"""The named suite config of the check: every registered solver and QP-backend variant
on paper and paper-ff, 60 steps."""
TIMING = ("solve_time_s",)
"""Trace columns that measure time, never compared."""
SCORES = DETERMINISTIC
"""The results.csv columns compared: the outcome and the deterministic scores."""


@dataclass(frozen=True)
class Difference:
    """One run that differs: its key, what differs and by how much (the largest absolute
    difference of a numeric column, nan for text)."""

    key: str
    what: str
    largest: float


def run_tree(tree: Path, config: str, out: Path, workers: int) -> None:
    """``suite --config config`` with the code of ``tree`` into ``out``; raises
    RuntimeError with the command's last line if it fails."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["MOMPC_CACHE"] = str(CACHE)
    argv = [sys.executable, "-m", "benchmarks", "suite", "--config", config, "--workers",
            str(workers), "--out", str(out)]  # fmt: skip
    done = subprocess.run(argv, cwd=tree, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        lines = done.stderr.strip().splitlines()
        raise RuntimeError(f"parity: the suite in {tree} failed: {lines[-1] if lines else ''}")


def _column_difference(a: pd.Series, b: pd.Series) -> float | None:
    """None when the columns are equal to the bit (NaN equal to NaN), else the largest
    absolute difference (nan when they are not numbers or differ in length)."""
    if len(a) != len(b):
        return math.nan
    if pd.api.types.is_numeric_dtype(a) and pd.api.types.is_numeric_dtype(b):
        x, y = a.to_numpy(float), b.to_numpy(float)
        same = (x == y) | (np.isnan(x) & np.isnan(y))
        return None if same.all() else float(np.nanmax(np.abs(x - y)[~same]))
    return None if a.astype(str).tolist() == b.astype(str).tolist() else math.nan


def compare_stores(mine: Path, theirs: Path) -> list[Difference]:
    """Every difference between two stores of the same config, run by run."""
    a, b = load_results(mine), load_results(theirs)
    rows_a = {str(r["key"]): r for r in a.to_dict("records")}
    rows_b = {str(r["key"]): r for r in b.to_dict("records")}
    out = [Difference(k, "only in one tree", math.nan) for k in sorted(set(rows_a) ^ set(rows_b))]
    for key in sorted(set(rows_a) & set(rows_b)):
        ra, rb = rows_a[key], rows_b[key]
        for score in SCORES:
            diff = _column_difference(pd.Series([ra.get(score)]), pd.Series([rb.get(score)]))
            if diff is not None:
                out.append(Difference(key, score, diff))
        ta, tb = load_trace(mine, str(ra["hash"])), load_trace(theirs, str(rb["hash"]))
        if ta is None or tb is None:
            out.append(Difference(key, "trace missing", math.nan))
            continue
        for column in sorted((set(ta.columns) | set(tb.columns)) - set(TIMING)):
            if column not in ta or column not in tb:
                out.append(Difference(key, f"trace column {column} in one tree only", math.nan))
                continue
            diff = _column_difference(ta[column], tb[column])
            if diff is not None:
                out.append(Difference(key, f"trace {column}", diff))
    return out


def parity(base: str, out: Path, config: str = CONFIG, workers: int = 2) -> list[Difference]:
    """Run ``config`` in the working tree and in commit ``base``'s (into ``out``/mine and
    ``out``/base) and compare them."""
    with commit_tree(base) as (tree, why):
        if tree is None:
            raise ConfigError(f"--base: {why}")
        run_tree(ROOT, config, out / "mine", workers)
        run_tree(tree, config, out / "base", workers)
    return compare_stores(out / "mine", out / "base")
