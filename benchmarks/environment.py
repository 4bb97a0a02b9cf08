"""What a result was measured on: package versions, git commit, machine."""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import platform
import subprocess
from functools import cache
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("casadi", "numpy", "scipy", "osqp", "qpsolvers", "cvxpy", "control", "pandas",
            "daqp", "clarabel", "piqp", "proxsuite", "quadprog", "highspy")  # fmt: skip


@cache
def package_versions() -> dict[str, str]:
    """Installed versions of the packages that decide the numbers (absent ones omitted)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return out


def _git(*args: str) -> str:
    try:
        proc = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              timeout=10, check=True)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return ""
    return proc.stdout


@cache
def git_commit() -> str:
    """HEAD's commit, with ``+dirty.<hash of the diff>`` when the tree has changes."""
    head = _git("rev-parse", "HEAD").strip() or "unknown"
    diff = _git("diff", "HEAD", "--", "formulations", "solvers", "benchmarks")
    if diff:
        head += "+dirty." + hashlib.sha256(diff.encode()).hexdigest()[:10]
    return head


@cache
def machine() -> dict[str, Any]:
    """CPU model, core count and platform."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count() or 1, "platform": platform.platform()}
