"""gcc runs of the suite: the announcement of a long compile (and what it is for), the
tally and log of every run, and shared libraries built from C sources into the compile
cache (:mod:`solvers.compile_cache`)."""

from __future__ import annotations

import contextlib
import contextvars
import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from solvers import compile_cache

SECONDS_PER_MB: dict[str, float] = {"-O0": 2.0, "-Og": 4.5, "-O1": 8.0, "-O2": 18.0,
                                    "-O3": 22.0}  # fmt: skip
"""gcc's CPU time per MB of C at each optimisation level, s, on an idle core, from this
repository's generated and hand-written C (the C size predicts it better than the
instruction count; docs/solvers.md, "Compiled code"). A level not listed counts as
``-O2``. A guide for the announcement, not a promise."""
STARTUP_S = 0.3
"""gcc's CPU time beside the C's size (start-up, headers, linking), s, a run."""
ANNOUNCE_S = 10.0
"""Compiles expected to take longer than this (s of wall time, at the machine's load when
they start) are announced on stderr."""


CPU_FLAGS = ("-march=native", "-ffp-contract=off")
"""Appended to every gcc run of the suite: the instructions of this machine's CPU (acados's
BLASFEO and HPIPM come built for one too), with no fused multiply-add contraction, so that
the results equal a build for the generic CPU to the last bit (docs/solvers.md, "Compiled
code"). The cache key holds the CPU's identity (:func:`cpu_identity`)."""


@functools.cache
def cpu_identity() -> str:
    """The CPU's model name and instruction-set flags from ``/proc/cpuinfo`` (empty where it
    cannot be read): part of every compiled library's cache key, so that a cache moved to
    another CPU builds its libraries again rather than loading code it may not run."""
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return ""
    keep = ("model name", "flags", "Features", "CPU implementer", "CPU part")
    lines = {line.split(":", 1)[0].strip(): line for line in text.splitlines()
             if line.split(":", 1)[0].strip() in keep}  # fmt: skip
    return "\n".join(lines[k] for k in sorted(lines))


def cache_digest(text: bytes, flags: tuple[str, ...]) -> str:
    """The cache key of a library built from ``text`` with ``flags`` on this CPU (16 hex)."""
    key = text + " ".join(flags).encode() + cpu_identity().encode()
    return hashlib.sha256(key).hexdigest()[:16]


def optimisation_level(flags: tuple[str, ...]) -> str:
    """The optimisation level gcc applies for ``flags``: the last ``-O...`` (``-O0``
    without one)."""
    levels = [f for f in flags if f.startswith("-O")]
    return levels[-1] if levels else "-O0"


def estimate_s(source_bytes: int, level: str = "-O1") -> float:
    """About how much CPU time gcc at ``level`` takes on ``source_bytes`` of C, s, on an
    idle core (:data:`SECONDS_PER_MB`, :data:`STARTUP_S`)."""
    per_mb = SECONDS_PER_MB.get(level, SECONDS_PER_MB["-O2"])
    return STARTUP_S + source_bytes / 1e6 * per_mb


def machine_load() -> tuple[float, int]:
    """The 1-minute load average and the number of cores (0 load where it cannot be read)."""
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = 0.0
    return load, os.cpu_count() or 1


def expected_wall_s(cpu_s: float, load: float, cores: int) -> float:
    """About how long a compile of ``cpu_s`` CPU seconds takes with ``load`` runnable
    processes on ``cores`` cores, s: stretched by the load per core when it exceeds 1."""
    return cpu_s * max(1.0, load / cores)


@contextlib.contextmanager
def announced(what: str, size: int, level: str) -> Iterator[None]:
    """Around a gcc run of ``size`` bytes of C at ``level``: when it is expected to take
    more than :data:`ANNOUNCE_S` at the present load, say so first (what it builds, the
    estimate, the load when it stretches it) and, once built, how long it took."""
    cpu = estimate_s(size, level)
    load, cores = machine_load()
    wall = expected_wall_s(cpu, load, cores)
    if wall <= ANNOUNCE_S:
        yield
        return
    loaded = (f"; about {cpu:.0f} s on an idle core, the load is {load:.1f} on {cores} "
              f"cores" if wall > cpu else "")  # fmt: skip
    print(f"compiling {what} ({size / 1e6:.1f} MB of C) with gcc {level}: about {wall:.0f} s, "
          f"once (cached in {compile_cache.CACHE}){loaded}",
          file=sys.stderr, flush=True)  # fmt: skip
    tic = time.perf_counter()
    yield
    print(f"compiled {what} in {time.perf_counter() - tic:.0f} s", file=sys.stderr, flush=True)


_PURPOSE: contextvars.ContextVar[str] = contextvars.ContextVar("compile_purpose", default="")
"""What the functions compiled now are for (``pmp on scenario heavy``), for the messages."""


@contextlib.contextmanager
def compiling_for(purpose: str) -> Iterator[None]:
    """Within the block, announcements of a long compile say what it is for."""
    token = _PURPOSE.set(purpose)
    try:
        yield
    finally:
        _PURPOSE.reset(token)


def run_gcc(compiler: str, source: Path, tag: str, flags: tuple[str, ...]) -> Path:
    """Compile ``source`` next to it with ``flags``; announced if it will take a while
    (:func:`announced`)."""
    size = source.stat().st_size
    level = optimisation_level(flags)
    what = f"{tag} for {_PURPOSE.get()}" if _PURPOSE.get() else tag
    built = source.with_suffix(".so")
    with announced(what, size, level):
        tic = time.perf_counter()
        subprocess.run([compiler, *flags, str(source), "-o", str(built)],
                       check=True, capture_output=True)  # fmt: skip
        log_compile(tag, size, level, time.perf_counter() - tic)
    return built


COMPILE_LOG_ENV = "MOMPC_COMPILE_LOG"
"""When set, a file to which every gcc run of this module appends one line: tag, bytes of
C, optimisation level, wall seconds (tab-separated). ``make bench`` reads it to report the
compile time of each stage."""


_TALLY: list[float] = [0, 0.0]
"""gcc runs of this process: their number and summed wall time (s)."""


def gcc_tally() -> tuple[int, float]:
    """How many gcc runs this process made and their summed wall time, s (0 when every
    library it needed was cached)."""
    return int(_TALLY[0]), float(_TALLY[1])


def log_compile(tag: str, size: int, level: str, seconds: float) -> None:
    """Count one gcc run (:func:`gcc_tally`) and append it to the file
    :data:`COMPILE_LOG_ENV` names (nothing when unset)."""
    _TALLY[0] += 1
    _TALLY[1] += seconds
    path = os.environ.get(COMPILE_LOG_ENV)
    if not path:
        return
    with open(path, "a", encoding="utf-8") as fh:  # one short line: appends do not interleave
        fh.write(f"{tag}\t{size}\t{level}\t{seconds:.3f}\n")


def compile_c_source(tag: str, source: Path, extra: tuple[str, ...] = (),
                     companions: tuple[Path, ...] = (), includes: tuple[Path, ...] = (),
                     what: str = "") -> Path:  # fmt: skip
    """A shared library built from the C file ``source`` with gcc and ``extra`` flags
    (include paths, libraries), cached by the hash of the source, its ``companions`` (further
    C files compiled with it, headers it includes) and the flags, published atomically.
    ``includes`` are folders passed as ``-I`` that do not enter the hash (a temporary folder
    of generated code, whose files are ``companions``); gcc applies the last ``-O`` of the
    flags (``extra`` may set another level than ``-O2``). A build expected to take more than
    :data:`ANNOUNCE_S` is announced on stderr, as ``what`` when given (:func:`announced`).
    Raises RuntimeError (with gcc's message) if it does not build."""
    compiler = shutil.which(os.environ.get("CC", "gcc"))
    if compiler is None:
        raise RuntimeError(f"{tag}: no C compiler (gcc) to build {source.name}")
    flags = ("-O2", "-fPIC", "-shared", *extra, *CPU_FLAGS)
    text = b"".join(f.read_bytes() for f in (source, *companions))
    digest = cache_digest(text, flags)
    cache = compile_cache.CACHE
    library = cache / f"{tag}-{digest}.so"
    if compile_cache.looks_valid(library):
        return library
    units = [str(f) for f in (source, *companions) if f.suffix == ".c"]
    with (compile_cache.exclusive(library),
          tempfile.TemporaryDirectory(prefix="mompc-compile-") as tmp):  # fmt: skip
        if compile_cache.looks_valid(library):  # another process built it meanwhile
            return library
        built = Path(tmp, f"{tag}.so")
        level = optimisation_level(flags)
        with announced(what or tag, len(text), level):
            tic = time.perf_counter()
            done = subprocess.run([compiler, *units, "-o", str(built), *flags,
                                   *(f"-I{d}" for d in includes)],
                                  capture_output=True, text=True)  # fmt: skip
            log_compile(tag, len(text), level, time.perf_counter() - tic)
        if done.returncode != 0:
            raise RuntimeError(f"{tag}: gcc failed on {source.name}: {done.stderr.strip()}")
        compile_cache.publish(built, library)
    return library
