"""Paired timing of two source trees on one machine: the working tree against a reference.

Each tree runs one timing worker (:mod:`benchmarks.gate.perf_worker`, the units of
:mod:`benchmarks.gate.timing` as the tree's own code measures them), both alive at once and
pinned to the same CPU (:func:`worker_cpu`).
The gate asks them for passes in turn, unit by unit, the first of each pair alternating
(C R, R C, ...), so both trees meet the same moments of the machine's load: a shared
machine's speed changes within a second, far faster than one process a tree could follow.
A figure's statistic is the median over its pass pairs of the candidate's pass over the
reference's: the two passes of a pair ran back to back, so the load they met is nearly the
same and cancels in their ratio, and the median ignores the pairs a change of load split.
A figure whose statistic exceeds its tolerance gets ``PASSES`` more pass pairs, up to
``CONFIRMATIONS`` times, the new pairs joining the old: noise passes on a closer look, a
slowdown stays.

Tolerances come from measured noise: :func:`noise_tolerances` takes the statistics of
sessions of one tree against itself (an A/A comparison: the statistic's spread with no
change at all), each timed as the gate times, with the floor as tolerance and its
confirmations, and keeps, per figure, the largest deviation from 1 either way, bounded to
[:func:`floor_for`, ``CAP``]. A figure's tolerance thus rises above the floor only when an
A/A session's deviation outlasted the confirmations, as a false alarm of the gate would.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Protocol

from benchmarks.gate.commit_tree import commit_tree
from solvers.compile_cache import CACHE

PASSES = 8
"""Passes of each tree per figure before any confirmation."""
CONFIRMATIONS = 2
"""Rounds of ``PASSES`` more passes for a figure outside its tolerance, at most."""
FLOOR = 1.05
"""No tolerance below this: the spread recorded with the baseline can be smaller than
what a later run on a busier machine meets."""
MICRO_FLOOR = 1.10
"""The floor of a micro-benchmark's tolerance: the micro-benchmarks are outside the power
study (:mod:`benchmarks.gate.perf_power`, suite figures only), so their gate keeps a margin
over the A/A spread recorded with the baseline."""
CAP = 1.15
"""No tolerance above this, so that a 20 % slowdown is outside every gate."""
DEFAULT_TOLERANCE = 1.10
"""For a figure without a recorded noise (new since the baseline)."""
WORKER_MODULE = "benchmarks.gate.perf_worker"


def worker_cpu() -> int | None:
    """The one CPU every timing worker is pinned to (None where affinity is not supported).
    Only one worker computes at a time, so sharing costs nothing; on a virtual machine each
    CPU meets its own contention on the host, and two workers left on different CPUs can
    time the same code tens of per cent apart."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    return max(os.sched_getaffinity(0))


WORKER_TIMEOUT_S = 900
"""Longest wait for a worker to exit once its output has ended (it stopped or failed)."""


def floor_for(name: str) -> float:
    """The smallest tolerance of the figure ``name`` (:data:`MICRO_FLOOR` for ``micro:``)."""
    return MICRO_FLOOR if name.startswith("micro:") else FLOOR


@dataclass(frozen=True)
class Tree:
    """A source tree to time: its folder and extra environment (e.g. a mutation)."""

    path: Path
    label: str
    env: Mapping[str, str] = field(default_factory=dict)


def _env(tree: Tree) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("MOMPC_PERF_MUTATION", "PYTHONPATH", "MOMPC_PERF_SOLVERS")}  # fmt: skip
    env["MOMPC_CACHE"] = str(CACHE)  # one content-addressed cache for both trees
    env.update(tree.env)
    return env


class Worker:
    """A running :mod:`benchmarks.gate.perf_worker` in ``tree`` (a context manager)."""

    def __init__(self, tree: Tree, solvers: list[str] | None, micro: bool) -> None:
        self.tree = tree
        argv = [sys.executable, "-m", WORKER_MODULE]
        if solvers:
            argv += ["--solvers", ",".join(solvers)]
        if not micro:
            argv.append("--no-micro")
        self._log = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 (closed in close())
        self._proc = subprocess.Popen(argv, cwd=tree.path, env=_env(tree), text=True,
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=self._log)  # fmt: skip
        cpu = worker_cpu()
        if cpu is not None:
            os.sched_setaffinity(self._proc.pid, {cpu})
        self.figures: list[str] = self._read("setting up")["figures"]

    def _read(self, what: str) -> dict:  # type: ignore[type-arg]
        stdout: IO[str] | None = self._proc.stdout
        line = stdout.readline() if stdout is not None else ""
        if not line:
            self._proc.wait(timeout=WORKER_TIMEOUT_S)
            self._log.seek(0)
            lines = self._log.read().strip().splitlines() or ["(no output)"]
            raise RuntimeError(f"the timing worker in the {self.tree.label} tree stopped while "
                               f"{what} (exit {self._proc.returncode}): {lines[-1]}")  # fmt: skip
        reply: dict = json.loads(line)  # type: ignore[type-arg]
        return reply

    def one_pass(self, names: list[str]) -> dict[str, float]:
        """One pass of each named unit: this pass's values (s)."""
        assert self._proc.stdin is not None
        self._proc.stdin.write(json.dumps({"pass": names}) + "\n")
        self._proc.stdin.flush()
        return {k: float(v) for k, v in self._read(f"timing {', '.join(names)}").items()}

    def close(self) -> None:
        if self._proc.stdin is not None and not self._proc.stdin.closed:
            self._proc.stdin.close()
        try:
            self._proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._log.close()

    def __enter__(self) -> Worker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Sides(Protocol):
    """What the paired timing needs: the figures both trees have, and one pass of a tree."""

    names: list[str]

    def one_pass(self, side: str, names: list[str]) -> dict[str, float]: ...


class WorkerPair:
    """The candidate's and the reference's workers, paired on the figures both name."""

    def __init__(self, candidate: Worker, reference: Worker) -> None:
        self._workers = {"candidate": candidate, "reference": reference}
        self.names = [n for n in candidate.figures if n in reference.figures]

    def one_pass(self, side: str, names: list[str]) -> dict[str, float]:
        return self._workers[side].one_pass(names)


@dataclass
class Paired:
    """Every pass of each figure so far, per tree (s), in order: the k-th entries of a figure
    are a pair, timed back to back."""

    candidate: dict[str, list[float]] = field(default_factory=dict)
    reference: dict[str, list[float]] = field(default_factory=dict)

    def add(self, side: str, figures: dict[str, float]) -> None:
        into = self.candidate if side == "candidate" else self.reference
        for name, value in figures.items():
            into.setdefault(name, []).append(value)

    def ratio(self, name: str) -> float | None:
        """The median over pass pairs of the candidate's pass over the reference's (the
        k-th passes of both trees ran back to back); None unless both were measured."""
        c, r = self.candidate.get(name), self.reference.get(name)
        if not c or not r:
            return None
        return float(statistics.median(a / b for a, b in zip(c, r, strict=False)))


def run_passes(sides: Sides, names: list[str], paired: Paired, passes: int,
               progress: Callable[[str], None]) -> None:  # fmt: skip
    """``passes`` passes of each named figure in both trees, in turn, unit by unit; which
    tree goes first alternates from unit to unit and from pass to pass."""
    for k in range(passes):
        progress(f"pass {k + 1}/{passes} of {len(names)} figures, both trees in turn")
        for i, name in enumerate(names):
            order = ("candidate", "reference") if (k + i) % 2 == 0 else ("reference", "candidate")
            for side in order:
                paired.add(side, sides.one_pass(side, [name]))


def deviation(ratio: float) -> float:
    """How far a ratio is from 1 either way: ``max(r, 1 / r)``."""
    return max(ratio, 1.0 / ratio) if ratio > 0 else float("inf")


def gate_timings(sides: Sides, tolerance: Callable[[str], float],
                 progress: Callable[[str], None], passes: int = PASSES,
                 confirmations: int = CONFIRMATIONS, two_sided: bool = False
                 ) -> Paired:  # fmt: skip
    """Time both trees, then time again the figures outside their tolerance: above it, or
    with ``two_sided`` (an A/A session, whose two sides are alike) below its inverse too."""
    paired = Paired()
    run_passes(sides, sides.names, paired, passes, progress)
    for _ in range(confirmations):
        suspects = [n for n in sides.names
                    if (r := paired.ratio(n)) is not None
                    and (deviation(r) if two_sided else r) > tolerance(n)]  # fmt: skip
        if not suspects:
            break
        progress(f"measuring again: {', '.join(suspects)}")
        run_passes(sides, suspects, paired, passes, progress)
    return paired


def noise_tolerances(ratios: dict[str, list[float]]) -> dict[str, float]:
    """Per figure, the largest :func:`deviation` of its statistics over A/A sessions (one
    tree against itself, each timed as the gate times, confirmations included), within
    [:func:`floor_for`, CAP]."""
    out = {}
    for name, values in ratios.items():
        worst = max([1.0, *(deviation(r) for r in values if r > 0)])
        out[name] = min(CAP, max(floor_for(name), worst))
    return out


@contextmanager
def reference_tree(commit: str) -> Iterator[Path | None]:
    """The source of ``commit`` extracted into a temporary folder (None, with the reason
    on stderr, if this clone does not have it or it predates the paired gate)."""
    with commit_tree(commit) as (dest, why):
        if dest is None:
            print(f"perf-check: reference {why}", file=sys.stderr)
            yield None
            return
        if not (dest / (WORKER_MODULE.replace(".", "/") + ".py")).is_file():
            print(f"perf-check: reference commit {commit[:12]} predates the paired timing "
                  f"workers", file=sys.stderr)  # fmt: skip
            yield None
            return
        yield dest
