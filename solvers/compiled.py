"""Compile CasADi functions to C once and load them back (a cache keyed by the C source).

The interpreted CasADi virtual machine evaluates a large SX graph (e.g. the PMP Newton
system, ~60k instructions at N = 10) about 4x slower than the same graph compiled with
``gcc -O1``. ``-O2`` and ``-O3`` were measured no faster on this graph and take 6x longer to
compile. Compiled libraries are cached in ``.cache/compiled/`` at the repository root (or
``$MOMPC_CACHE``). Without a C compiler, or with ``MOMPC_NO_COMPILE=1``, the interpreted
functions are used and the solver records that in its settings.

The cache is safe to share between processes and to interrupt:

- gcc writes into a private temporary folder; the library is then copied into the cache
  under a temporary name that carries this process's id and renamed into place (atomic);
- a temporary file whose process is gone (killed mid-copy) is removed by the next
  compile; an interrupted compile removes its own;
- an entry that is empty, not a shared library, or that fails to load is removed and
  built again;
- a compile expected to take more than :data:`ANNOUNCE_S` says on stderr what it
  compiles and about how long it takes.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import casadi as ca

CACHE = Path(
    os.environ.get("MOMPC_CACHE", Path(__file__).resolve().parents[1] / ".cache" / "compiled")
)
FLAGS = ("-O1", "-fPIC", "-shared")
MAX_INSTRUCTIONS = 1_500_000
"""Graphs larger than this are left interpreted: gcc time grows faster than the gain."""
SECONDS_PER_MB = 15.0
"""gcc -O1 time per MB of generated C, s. Measured on this repository's functions on a
shared 2-core machine: 8-36 s/MB (pmp_riccati_N80 1.7 MB in 18 s, sqp_exact_N80 3.0 MB
in 106 s, qp_condensed_N10 3.4 MB in 29 s); the C size predicts it better than the
instruction count (sqp_exact: 18k instructions, the largest source). A guide for the
announcement, not a promise."""
ANNOUNCE_S = 10.0
"""Compiles expected to take longer than this (s) are announced on stderr."""
STALE_TEMP_AGE_S = 60.0
"""A temporary cache file lives for one copy (milliseconds): one older than this whose
process is gone is debris (the age also protects a process of another PID namespace)."""
LEGACY_TEMP_AGE_S = 6 * 3600.0
"""``tmp*.so.tmp`` files of an older naming (no process id) older than this are debris."""
ELF_MAGIC = b"\x7fELF"


def estimate_s(source_bytes: int) -> float:
    """About how long gcc -O1 takes on ``source_bytes`` of generated C, s."""
    return source_bytes / 1e6 * SECONDS_PER_MB


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep_temporaries(cache: Path) -> list[Path]:
    """Remove temporary files left in ``cache`` by processes that no longer run (and old
    ones of the previous naming); returns what was removed."""
    removed = []
    now = time.time()
    candidates = [(p, STALE_TEMP_AGE_S) for p in cache.glob(".*.tmp")]
    candidates += [(p, LEGACY_TEMP_AGE_S) for p in cache.glob("tmp*.so.tmp")]
    for path, age in candidates:
        pid_text = path.name.rsplit(".", 2)[-2] if path.name.startswith(".") else ""
        if pid_text.isdigit() and _alive(int(pid_text)):
            continue
        try:
            old = now - path.stat().st_mtime > age
        except OSError:
            continue
        if old:
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


def _looks_valid(library: Path) -> bool:
    """A non-empty file that starts like a shared library."""
    try:
        with library.open("rb") as fh:
            return fh.read(4) == ELF_MAGIC
    except OSError:
        return False


def _load(library: Path, functions: list[ca.Function]) -> list[ca.Function] | None:
    """The functions from ``library``, or None if it is not a loadable library holding them."""
    if not _looks_valid(library):
        return None
    try:
        return [ca.external(f.name(), str(library)) for f in functions]
    except RuntimeError:
        return None


def _publish(built: Path, library: Path) -> None:
    """Copy ``built`` into the cache as ``library``: a temporary name with this process's
    id, then an atomic rename (readers see the old entry or the whole new one)."""
    library.parent.mkdir(parents=True, exist_ok=True)
    partial = library.with_name(f".{library.name}.{os.getpid()}.tmp")
    try:
        shutil.copyfile(built, partial)
        os.replace(partial, library)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise


def _gcc(compiler: str, source: Path, tag: str, flags: tuple[str, ...]) -> Path:
    """Compile ``source`` next to it with ``flags``; announce it first if it will take a
    while."""
    size = source.stat().st_size
    expected = estimate_s(size)
    if expected > ANNOUNCE_S:
        print(
            f"compiling {tag} ({size / 1e6:.1f} MB of C) with gcc {flags[0]}: about "
            f"{expected:.0f} s, once (cached in {CACHE})",
            file=sys.stderr,
            flush=True,
        )
    tic = time.perf_counter()
    built = source.with_suffix(".so")
    subprocess.run([compiler, *flags, str(source), "-o", str(built)],
                   check=True, capture_output=True)  # fmt: skip
    if expected > ANNOUNCE_S:
        print(f"compiled {tag} in {time.perf_counter() - tic:.0f} s", file=sys.stderr, flush=True)
    return built


def compile_library(tag: str, functions: list[ca.Function], optimisation: str = "-O1",
                    rebuild: bool = False) -> tuple[Path | None, str]:  # fmt: skip
    """A shared library holding ``functions`` compiled with gcc at ``optimisation``
    (cached; ``rebuild`` replaces a cached entry), and a note: ``(path, "gcc -O1")``, or
    ``(None, reason)`` when they are to stay interpreted."""
    if os.environ.get("MOMPC_NO_COMPILE") == "1":
        return None, "interpreted (MOMPC_NO_COMPILE=1)"
    size = sum(f.n_instructions() for f in functions)
    if size > MAX_INSTRUCTIONS:
        return None, f"interpreted ({size} instructions > {MAX_INSTRUCTIONS})"
    compiler = shutil.which(os.environ.get("CC", "gcc"))
    if compiler is None:
        return None, "interpreted (no C compiler)"
    flags = (optimisation, *FLAGS[1:])
    with tempfile.TemporaryDirectory(prefix="mompc-compile-") as tmp:
        gen = ca.CodeGenerator(f"{tag}.c", {"with_header": False})
        for f in functions:
            gen.add(f)
        gen.generate(tmp + os.sep)
        source = Path(tmp, f"{tag}.c")
        digest = hashlib.sha256(source.read_bytes() + " ".join(flags).encode()).hexdigest()[:16]
        library = CACHE / f"{tag}-{digest}.so"
        if not rebuild and _looks_valid(library):
            return library, "gcc " + optimisation
        library.unlink(missing_ok=True)  # absent, empty or corrupt: build it (again)
        try:
            CACHE.mkdir(parents=True, exist_ok=True)
            sweep_temporaries(CACHE)
            _publish(_gcc(compiler, source, tag, flags), library)
        except (OSError, subprocess.CalledProcessError) as exc:
            return None, f"interpreted (compile failed: {type(exc).__name__})"
    return library, "gcc " + optimisation


def compile_functions(tag: str, functions: list[ca.Function], optimisation: str = "-O1"
                      ) -> tuple[list[ca.Function], str]:  # fmt: skip
    """Compiled equivalents of ``functions`` (same names and signatures) and a note.

    The note is ``"gcc -O1"`` (the level used) when compiled, otherwise the reason they
    were not. A cached library that does not load is built again once.
    """
    library, note = compile_library(tag, functions, optimisation)
    if library is None:
        return functions, note
    loaded = _load(library, functions)
    if loaded is None:
        library, note = compile_library(tag, functions, optimisation, rebuild=True)
        loaded = _load(library, functions) if library is not None else None
    if loaded is None:
        return functions, "interpreted (the compiled library does not load)"
    return loaded, note


def compile_c_source(tag: str, source: Path, extra: tuple[str, ...] = ()) -> Path:
    """A shared library built from the C file ``source`` with gcc and ``extra`` flags
    (include paths, libraries), cached by the source's and the flags' hash, published
    atomically. Raises RuntimeError (with gcc's message) if it does not build."""
    compiler = shutil.which(os.environ.get("CC", "gcc"))
    if compiler is None:
        raise RuntimeError(f"{tag}: no C compiler (gcc) to build {source.name}")
    flags = ("-O2", "-fPIC", "-shared", *extra)
    digest = hashlib.sha256(source.read_bytes() + " ".join(flags).encode()).hexdigest()[:16]
    library = CACHE / f"{tag}-{digest}.so"
    if _looks_valid(library):
        return library
    with tempfile.TemporaryDirectory(prefix="mompc-compile-") as tmp:
        built = Path(tmp, f"{tag}.so")
        done = subprocess.run([compiler, str(source), "-o", str(built), *flags],
                              capture_output=True, text=True)  # fmt: skip
        if done.returncode != 0:
            raise RuntimeError(f"{tag}: gcc failed on {source.name}: {done.stderr.strip()}")
        CACHE.mkdir(parents=True, exist_ok=True)
        _publish(built, library)
    return library


FLAT_MAX_N = 10
"""Stage-wise functions (``map``/``mapaccum`` over stage kernels) are expanded into one flat
SX graph and compiled at -O2 up to this horizon. Measured at N = 10: an exact-Hessian SQP
linearisation 12 us flat against 41 us as an MX graph at -O1 (compile 5-18 s); at N = 20
a flat PMP iteration took 66 s of gcc, so longer horizons keep the MX graph (its loops
make its code size independent of N). The PMP's Riccati step does not use this: its fused
stage kernels are as fast as MX graphs (16 us against 14 us flat at N = 10, 31 s of gcc
flat) and compile at -O2 at every N (:data:`solvers.pmp_barrier.RICCATI_OPTIMISATION`)."""


def stagewise_graphs(functions: list[ca.Function], N: int) -> list[ca.Function]:
    """The graphs :func:`compile_stagewise` compiles for horizon ``N``: ``functions``
    expanded into flat SX up to :data:`FLAT_MAX_N`, the MX graphs as they are beyond (the
    standalone C export generates the same ones)."""
    return [f.expand() for f in functions] if N <= FLAT_MAX_N else list(functions)


def compile_stagewise(tag: str, functions: list[ca.Function], N: int
                      ) -> tuple[list[ca.Function], str]:  # fmt: skip
    """:func:`compile_functions` of stage-wise ``functions`` of horizon ``N``: flat SX at
    -O2 up to :data:`FLAT_MAX_N`, the MX graphs at -O1 beyond."""
    if N <= FLAT_MAX_N:
        return compile_functions(f"{tag}_sx", stagewise_graphs(functions, N), "-O2")
    return compile_functions(tag, stagewise_graphs(functions, N))


def compiled_nlpsol(
    tag: str, plugin: str, nlp: dict[str, ca.SX], options: dict[str, Any]
) -> tuple[ca.Function, str]:
    """``nlpsol(plugin)`` on ``nlp`` with its derivative functions compiled (cached), and
    the note of :func:`compile_library`. The NLP and the functions the plugin asks for are
    generated from an interpreted instance and loaded back from the library by name."""
    interpreted = ca.nlpsol(f"{tag}_vm", plugin, nlp, {**options, "expand": True})
    functions = [interpreted.oracle()]  # "nlp": the loader looks for it by that name
    functions += [interpreted.get_function(n) for n in interpreted.get_function()]
    library, note = compile_library(tag, functions)
    if library is None:
        return interpreted, note
    return ca.nlpsol(tag, plugin, str(library), options), note
