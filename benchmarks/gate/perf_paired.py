"""Paired timing of two source trees on one machine: the working tree against a reference.

A *sample* is one process of :mod:`benchmarks.gate.perf_sample` (step time of every gated
solver) or of :mod:`benchmarks.gate.micro_sample` (fastest round of each micro-benchmark),
run in one tree. Samples of the candidate and of the reference alternate (C R R C ...), so both
meet the same load; a figure's statistic is the candidate's fastest sample over the
reference's fastest (noise on a shared machine only ever adds time). A figure whose
statistic exceeds its tolerance is measured again, both trees, up to ``CONFIRMATIONS``
times, the new samples joining the old: noise passes on a closer look, a slowdown stays.

Tolerances come from measured noise: :func:`noise_tolerances` takes repeated samples of
one tree and finds, per figure, the largest statistic any split of them into a
candidate and a reference group gives (the statistic's spread with no change at all),
bounded to [``FLOOR``, ``CAP``].
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from benchmarks.harness.environment import ROOT
from solvers.compiled import CACHE

PAIRS = 2
"""Candidate and reference samples per figure before any confirmation."""
CONFIRMATIONS = 2
"""Extra sample pairs for a figure outside its tolerance, at most."""
FLOOR = 1.05
"""No tolerance below this: the statistic's spread over the recorded samples can be
smaller than what a later run on a busier machine meets."""
MICRO_FLOOR = 1.10
"""The floor of a micro-benchmark's tolerance: the fastest round of one warm solve (0.04-0.7
ms) moves with the machine more than a suite figure's run medians (at a 1.06 tolerance a
quiet unchanged tree measured 1.064 for micro:test_warm_solve[pmp] after confirmation)."""
CAP = 1.15
"""No tolerance above this, so that a 20 % slowdown is outside every gate."""


def floor_for(name: str) -> float:
    """The smallest tolerance of the figure ``name`` (:data:`MICRO_FLOOR` for ``micro:``)."""
    return MICRO_FLOOR if name.startswith("micro:") else FLOOR


DEFAULT_TOLERANCE = 1.10
"""For a figure without a recorded noise (new since the baseline)."""
SAMPLE_TIMEOUT_S = 900


@dataclass(frozen=True)
class Tree:
    """A source tree to sample: its folder and extra environment (e.g. a mutation)."""

    path: Path
    label: str
    env: Mapping[str, str] = field(default_factory=dict)


def _env(tree: Tree) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("MOMPC_PERF_MUTATION", "PYTHONPATH", "MOMPC_PERF_SOLVERS")}  # fmt: skip
    env["MOMPC_CACHE"] = str(CACHE)  # one content-addressed cache for both trees
    env["MOMPC_PERF_PAIRED"] = "1"  # the micro-benchmarks skip their calibration
    env.update(tree.env)
    return env


def _run(tree: Tree, argv: list[str], what: str) -> None:
    proc = subprocess.run([sys.executable, *argv], cwd=tree.path, env=_env(tree), text=True,
                          capture_output=True, timeout=SAMPLE_TIMEOUT_S)  # fmt: skip
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RuntimeError(f"{what} in the {tree.label} tree failed: {tail}")


SAMPLE_MODULE = "benchmarks.gate.perf_sample"
MICRO_SAMPLE_MODULE = "benchmarks.gate.micro_sample"
MICRO_BENCHMARKS = "benchmarks/gate/micro/test_micro.py"
_FLAT_LAYOUT = {SAMPLE_MODULE: "benchmarks.perf_sample",
                MICRO_BENCHMARKS: "benchmarks/perf/test_micro.py"}  # fmt: skip
"""Where a reference commit from before benchmarks/ had sub-packages keeps the same two."""


def in_tree(tree: Tree, name: str) -> str:
    """The sample module or the micro-benchmark file ``name`` as ``tree`` lays it out."""
    as_path = name if name.endswith(".py") else name.replace(".", "/") + ".py"
    return name if (tree.path / as_path).is_file() else _FLAT_LAYOUT[name]


def suite_sample(tree: Tree, solvers: list[str] | None, passes: int | None = None
                 ) -> dict[str, float]:  # fmt: skip
    """``suite:LABEL`` -> step time (s) of one :mod:`benchmarks.gate.perf_sample` process."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sample.json"
        argv = ["-m", in_tree(tree, SAMPLE_MODULE), "--out", str(out)]
        if solvers:
            argv += ["--solvers", ",".join(solvers)]
        if passes:
            argv += ["--passes", str(passes)]
        _run(tree, argv, "the suite sample")
        figures = json.loads(out.read_text())["figures"]
    return {f"suite:{label}": float(v["step_s"]) for label, v in figures.items()}


def micro_sample(tree: Tree, nodes: list[str] | None, solvers: list[str] | None
                 ) -> dict[str, float]:  # fmt: skip
    """``micro:NAME`` -> fastest round (s) of the tree's own micro-benchmarks: its
    round-robin :mod:`benchmarks.gate.micro_sample`, or in a reference commit from before
    that module, its pytest-benchmark file (each case's rounds back to back)."""
    if not (tree.path / (MICRO_SAMPLE_MODULE.replace(".", "/") + ".py")).is_file():
        return _pytest_micro_sample(tree, nodes, solvers)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "micro.json"
        argv = ["-m", MICRO_SAMPLE_MODULE, "--out", str(out)]
        if solvers is not None:
            argv += ["--solvers", ",".join(solvers)]
        if nodes:
            argv += ["--names", ",".join(nodes)]
        _run(tree, argv, "the micro-benchmarks")
        figures = json.loads(out.read_text())["figures"]
    return {f"micro:{name}": float(v) for name, v in figures.items()}


def _pytest_micro_sample(tree: Tree, nodes: list[str] | None, solvers: list[str] | None
                         ) -> dict[str, float]:  # fmt: skip
    target = in_tree(tree, MICRO_BENCHMARKS)
    targets = [f"{target}::{n}" for n in nodes] if nodes else [target]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "micro.json"
        argv = ["-m", "pytest", *targets, "-q", "-p", "no:cacheprovider", "-o", "addopts=",
                "--benchmark-only", f"--benchmark-json={out}", "-W", "ignore"]  # fmt: skip
        env_tree = tree
        if solvers is not None:
            env_tree = Tree(tree.path, tree.label,
                            {**tree.env, "MOMPC_PERF_SOLVERS": ",".join(solvers)})  # fmt: skip
        _run(env_tree, argv, "the micro-benchmarks")
        benches = json.loads(out.read_text())["benchmarks"]
    return {f"micro:{b['name']}": float(b["stats"]["min"]) for b in benches}


Sampler = Callable[[Tree, list[str]], dict[str, float]]
"""Samples the named figures (all when the list is empty) in a tree."""


def make_sampler(solvers: list[str] | None, micro: bool, passes: int | None = None,
                 respell: Callable[[str], str] = lambda name: name) -> Sampler:  # fmt: skip
    """The gate's sampler: suite figures, and micro figures if ``micro``; figure names
    pass through ``respell`` (a tree that spells a label differently names the same run)."""

    def sample(tree: Tree, names: list[str]) -> dict[str, float]:
        labels = sorted({n.removeprefix("suite:") for n in names if n.startswith("suite:")})
        nodes = [n.removeprefix("micro:") for n in names if n.startswith("micro:")]
        figures: dict[str, float] = {}
        if not names or labels:
            picked = solvers if not names else sorted({_solver_of(lb) for lb in labels})
            figures.update(suite_sample(tree, picked, passes))
        if micro and (not names or nodes):
            figures.update(micro_sample(tree, nodes or None, solvers))
        figures = {respell(k): v for k, v in figures.items()}
        return figures if not names else {k: v for k, v in figures.items() if k in names}

    return sample


def _solver_of(label: str) -> str:
    """The registered name of a solver label (``sqp[qp=hpipm]`` -> ``sqp``)."""
    return label.split("[", 1)[0]


@dataclass
class Paired:
    """Every sample of each figure so far, per tree (s)."""

    candidate: dict[str, list[float]] = field(default_factory=dict)
    reference: dict[str, list[float]] = field(default_factory=dict)

    def add(self, into: dict[str, list[float]], figures: dict[str, float]) -> None:
        for name, value in figures.items():
            into.setdefault(name, []).append(value)

    def ratio(self, name: str) -> float | None:
        """Candidate's fastest over reference's fastest (None unless both were measured)."""
        c, r = self.candidate.get(name), self.reference.get(name)
        if not c or not r:
            return None
        return min(c) / min(r)


def measure_pair(sample: Sampler, candidate: Tree, reference: Tree, names: list[str],
                 paired: Paired, pairs: int, progress: Callable[[str], None]) -> None:  # fmt: skip
    """``pairs`` rounds of samples, alternating which tree goes first (C R, R C, ...)."""
    for k in range(pairs):
        order = [(candidate, paired.candidate), (reference, paired.reference)]
        for tree, into in order if k % 2 == 0 else order[::-1]:
            progress(f"sample {tree.label} ({k + 1}/{pairs})")
            paired.add(into, sample(tree, names))


def gate_timings(sample: Sampler, candidate: Tree, reference: Tree,
                 tolerance: Callable[[str], float], progress: Callable[[str], None],
                 pairs: int = PAIRS, confirmations: int = CONFIRMATIONS) -> Paired:  # fmt: skip
    """Measure both trees, then measure again the figures outside their tolerance."""
    paired = Paired()
    measure_pair(sample, candidate, reference, [], paired, pairs, progress)
    for _ in range(confirmations):
        suspects = [n for n in sorted(paired.candidate)
                    if (r := paired.ratio(n)) is not None and r > tolerance(n)]  # fmt: skip
        if not suspects:
            break
        progress(f"measuring again: {', '.join(suspects)}")
        measure_pair(sample, candidate, reference, suspects, paired, 1, progress)
    return paired


def noise_tolerances(samples: dict[str, list[float]], group: int = PAIRS) -> dict[str, float]:
    """Per figure, the largest statistic (fastest of ``group`` samples over the fastest of
    ``group`` others) over every split of the repeated samples of one tree, within
    [:func:`floor_for`, CAP]; the floor when there are fewer than 2 * ``group`` samples."""
    out = {}
    for name, values in samples.items():
        worst = 1.0
        if len(values) >= 2 * group:
            idx = range(len(values))
            for cand in itertools.combinations(idx, group):
                rest = [i for i in idx if i not in cand]
                for ref in itertools.combinations(rest, group):
                    worst = max(worst, min(values[i] for i in cand) / min(values[i] for i in ref))
        out[name] = min(CAP, max(floor_for(name), worst))
    return out


@contextmanager
def reference_tree(commit: str) -> Iterator[Path | None]:
    """The source of ``commit`` extracted into a temporary folder (None, with the reason
    on stderr, if this clone does not have it or it predates the paired gate)."""
    with tempfile.TemporaryDirectory(prefix="mompc-ref-") as tmp:
        archive = Path(tmp) / "ref.tar"
        proc = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "-o",
                               str(archive), commit], capture_output=True, text=True)  # fmt: skip
        if proc.returncode != 0:
            print(f"perf-check: reference commit {commit[:12]} not in this clone "
                  f"({proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else 'git'})",
                  file=sys.stderr)  # fmt: skip
            yield None
            return
        dest = Path(tmp) / "tree"
        with tarfile.open(archive) as tar:
            safe = {"filter": "data"} if hasattr(tarfile, "data_filter") else {}
            tar.extractall(dest, **safe)  # type: ignore[arg-type]
        module = in_tree(Tree(dest, "reference"), SAMPLE_MODULE)
        if not (dest / (module.replace(".", "/") + ".py")).is_file():
            print(f"perf-check: reference commit {commit[:12]} predates paired sampling",
                  file=sys.stderr)  # fmt: skip
            yield None
            return
        yield dest
