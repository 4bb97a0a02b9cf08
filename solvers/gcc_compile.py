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

SECONDS_PER_MB = 8.0
"""gcc -O1 time per MB of generated C, s, from this repository's functions (the C size
predicts it better than the instruction count; docs/solvers.md, "Compiled code"). A guide
for the announcement, not a promise."""
ANNOUNCE_S = 10.0
"""Compiles expected to take longer than this (s) are announced on stderr."""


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


def estimate_s(source_bytes: int) -> float:
    """About how long gcc -O1 takes on ``source_bytes`` of generated C, s."""
    return source_bytes / 1e6 * SECONDS_PER_MB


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
    """Compile ``source`` next to it with ``flags``; announce it first if it will take a
    while."""
    size = source.stat().st_size
    expected = estimate_s(size)
    what = f"{tag} for {_PURPOSE.get()}" if _PURPOSE.get() else tag
    if expected > ANNOUNCE_S:
        print(
            f"compiling {what} ({size / 1e6:.1f} MB of C) with gcc {flags[0]}: about "
            f"{expected:.0f} s, once (cached in {compile_cache.CACHE})",
            file=sys.stderr,
            flush=True,
        )
    tic = time.perf_counter()
    built = source.with_suffix(".so")
    subprocess.run([compiler, *flags, str(source), "-o", str(built)],
                   check=True, capture_output=True)  # fmt: skip
    seconds = time.perf_counter() - tic
    if expected > ANNOUNCE_S:
        print(f"compiled {what} in {seconds:.0f} s", file=sys.stderr, flush=True)
    log_compile(tag, size, flags[0], seconds)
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
    of generated code, whose files are ``companions``). A build expected to take more than
    :data:`ANNOUNCE_S` is announced on stderr, as ``what`` when given. Raises RuntimeError
    (with gcc's message) if it does not build."""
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
        expected = estimate_s(len(text))
        if expected > ANNOUNCE_S:
            print(f"compiling {what or tag} with gcc {flags[0]}: about {expected:.0f} s, "
                  f"once (cached in {cache})", file=sys.stderr, flush=True)  # fmt: skip
        tic = time.perf_counter()
        done = subprocess.run([compiler, *units, "-o", str(built), *flags,
                               *(f"-I{d}" for d in includes)],
                              capture_output=True, text=True)  # fmt: skip
        log_compile(tag, len(text), flags[0], time.perf_counter() - tic)
        if done.returncode != 0:
            raise RuntimeError(f"{tag}: gcc failed on {source.name}: {done.stderr.strip()}")
        compile_cache.publish(built, library)
    return library
