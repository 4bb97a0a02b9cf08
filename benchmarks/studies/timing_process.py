"""The timing process's own conditions: pinned to one CPU, the garbage collector kept off
the objects of the set-up, the CPU's clock as the machine reports it."""

from __future__ import annotations

import gc
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from benchmarks.gate.perf_paired import worker_cpu
from formulations.errors import ConfigError


@contextmanager
def pinned(cpu: int | None) -> Iterator[int | None]:
    """This process (and the children it starts) pinned to ``cpu`` while the context
    lasts (default: the perf gate's timing CPU, :func:`worker_cpu`), its CPUs restored
    after; yields the CPU, or None where affinity is not supported."""
    if not hasattr(os, "sched_setaffinity"):
        yield None
        return
    allowed = os.sched_getaffinity(0)
    chosen = worker_cpu() if cpu is None else cpu
    if chosen not in allowed:
        raise ConfigError(f"timing: --cpu {chosen} is not one this process may run on "
                          f"({sorted(allowed)})")  # fmt: skip
    os.sched_setaffinity(0, {chosen})
    try:
        yield chosen
    finally:
        os.sched_setaffinity(0, allowed)


def cpu_mhz(cpu: int | None) -> float | None:
    """The CPU's current clock from /proc/cpuinfo (MHz), None where the machine does not
    say."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    blocks = [b for b in text.split("\n\n") if b.strip()]
    for block in blocks:
        fields = dict(line.split(":", 1) for line in block.splitlines() if ":" in line)
        fields = {k.strip(): v.strip() for k, v in fields.items()}
        if cpu is None or fields.get("processor") == str(cpu):
            mhz = fields.get("cpu MHz")
            return float(mhz) if mhz else None
    return None


@contextmanager
def frozen_heap() -> Iterator[Callable[[], int]]:
    """The objects alive now (every solver set up) moved out of the garbage collector's
    reach while the context lasts (``gc.freeze``, undone after), so that no full collection
    scans them inside a timed solve: a solver alone in its process would not carry the
    others' objects, and one such collection costs far more than a step. Yields a callable
    that counts the full (generation 2) collections since the context began."""
    gc.collect()
    gc.freeze()
    first = gc.get_stats()[2]["collections"]
    try:
        yield lambda: int(gc.get_stats()[2]["collections"] - first)
    finally:
        gc.unfreeze()
