"""What a result ran on: package versions, git commit, machine."""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import platform
import subprocess
from functools import cache
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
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


CODE_DIRS = ("formulations", "solvers", "benchmarks")
"""The folders whose code decides a run's numbers (reports/ only renders them)."""


def _untracked(dirs: tuple[str, ...]) -> bytes:
    """Names and contents of the files in ``dirs`` that git does not track (and does not
    ignore): a new module is code as much as a changed one."""
    listing = _git("ls-files", "--others", "--exclude-standard", "-z", "--", *dirs)
    blob = b""
    for name in sorted(n for n in listing.split("\0") if n):
        try:
            blob += name.encode() + b"\0" + (ROOT / name).read_bytes() + b"\0"
        except OSError:
            continue
    return blob


@cache
def git_commit() -> str:
    """HEAD's commit, with ``+dirty.<hash>`` when the code folders differ from it: the
    hash covers the diff against HEAD and the untracked files there."""
    head = _git("rev-parse", "HEAD").strip() or "unknown"
    changes = _git("diff", "HEAD", "--", *CODE_DIRS).encode() + _untracked(CODE_DIRS)
    if changes:
        head += "+dirty." + hashlib.sha256(changes).hexdigest()[:10]
    return head


def code_stamp() -> dict[str, Any]:
    """What a process computes runs with: the code (commit and changes) and the versions
    of the packages that decide the numbers. A worker must match its client's."""
    return {"commit": git_commit(), "versions": package_versions()}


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


def usable_cores() -> int:
    """The CPUs this process may run on (its affinity, e.g. under ``taskset``): the default
    number of parallel workers."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0)) or 1
    return os.cpu_count() or 1
