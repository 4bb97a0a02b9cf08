"""Compile CasADi functions to C once and load them back (a cache keyed by the C source).

The interpreted CasADi virtual machine evaluates a large SX graph (e.g. the PMP Newton
system, ~60k instructions at N = 10) about 4x slower than the same graph compiled with
``gcc -O1``. ``-O2`` and ``-O3`` were measured no faster on this graph and take 6x longer to
compile. Each caller picks the level by measurement (:data:`LEVELS`); the level changes
how fast the code runs, never what it computes (the closed loops were compared bit for
bit). Compiled libraries are cached in ``.cache/compiled/`` at the repository root (or
``$MOMPC_CACHE``), written atomically so that parallel workers can share them. Without a C
compiler, or with ``MOMPC_NO_COMPILE=1``, the interpreted functions are used and the
solver records that in its settings.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import casadi as ca

CACHE = Path(
    os.environ.get("MOMPC_CACHE", Path(__file__).resolve().parents[1] / ".cache" / "compiled")
)
FLAGS = ("-fPIC", "-shared")
O1, OG = "-O1", "-Og"
LEVELS = (O1, OG)
"""gcc's optimisation levels the callers choose from. ``-Og`` was measured against ``-O1``
on the generated code of every compiled solver (closed loops identical bit for bit): the
SQP's linearisations, the condensing functions and the NLP functions of FATROP and
CasADi's SQP ran as fast (-5 % to +5 % a step, N = 10 to 80) and gcc took 1.3 to 2.7x less
time (the exact-Hessian SQP at N = 80: 96 s -> 36 s, 1.4 GB); the PMP's Riccati step ran
10-12 % slower at N = 80, and is cheap to compile, so it keeps ``-O1``."""
MAX_INSTRUCTIONS = 1_500_000
"""Graphs larger than this are left interpreted: gcc time grows faster than the gain."""


@contextlib.contextmanager
def _exclusive(library: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``library``'s lock file: of several processes that need
    the same library at once (the suite's workers), one compiles it and the others wait
    and load it, instead of all running gcc on the same source."""
    CACHE.mkdir(parents=True, exist_ok=True)
    with open(library.with_suffix(".lock"), "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def compile_library(tag: str, functions: list[ca.Function], level: str = O1
                    ) -> tuple[Path | None, str]:  # fmt: skip
    """A shared library holding ``functions`` compiled with gcc at ``level`` (one of
    :data:`LEVELS`; cached), and a note.

    Returns ``(path, "gcc -O1")``, or ``(None, reason)`` when they are to stay interpreted.
    """
    if level not in LEVELS:
        raise ValueError(f"level: expected one of {', '.join(LEVELS)}, got {level!r}")
    flags = (level, *FLAGS)
    if os.environ.get("MOMPC_NO_COMPILE") == "1":
        return None, "interpreted (MOMPC_NO_COMPILE=1)"
    size = sum(f.n_instructions() for f in functions)
    if size > MAX_INSTRUCTIONS:
        return None, f"interpreted ({size} instructions > {MAX_INSTRUCTIONS})"
    compiler = shutil.which(os.environ.get("CC", "gcc"))
    if compiler is None:
        return None, "interpreted (no C compiler)"
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{tag}.c", {"with_header": False})
        for f in functions:
            gen.add(f)
        gen.generate(tmp + os.sep)
        source = Path(tmp, f"{tag}.c")
        digest = hashlib.sha256(source.read_bytes() + " ".join(flags).encode()).hexdigest()[:16]
        library = CACHE / f"{tag}-{digest}.so"
        if not library.exists():
            with _exclusive(library):
                if not library.exists():
                    failed = _gcc(compiler, [*flags, str(source)], library)
                    if failed:
                        return None, f"interpreted (compile failed: {failed})"
    return library, f"gcc {level}"


def _gcc(compiler: str, arguments: list[str], library: Path) -> str:
    """Run ``compiler arguments -o TMP`` and move TMP to ``library`` atomically; returns ""
    or the name of the error that stopped it."""
    partial = Path(tempfile.mkstemp(dir=CACHE, suffix=".so.tmp")[1])
    try:
        subprocess.run([compiler, *arguments, "-o", str(partial)], check=True,
                       capture_output=True)  # fmt: skip
        os.replace(partial, library)
    except (OSError, subprocess.CalledProcessError) as exc:
        return type(exc).__name__
    finally:
        partial.unlink(missing_ok=True)
    return ""


def compile_c_source(tag: str, source: Path, extra: tuple[str, ...] = ()) -> Path:
    """A shared library built from the C file ``source`` with gcc and ``extra`` flags
    (include paths, libraries), cached by the source's and the flags' hash, written
    atomically. Raises RuntimeError (with gcc's message) if it does not build."""
    compiler = shutil.which(os.environ.get("CC", "gcc"))
    if compiler is None:
        raise RuntimeError(f"{tag}: no C compiler (gcc) to build {source.name}")
    flags = ("-O2", "-fPIC", "-shared", *extra)
    digest = hashlib.sha256(source.read_bytes() + " ".join(flags).encode()).hexdigest()[:16]
    library = CACHE / f"{tag}-{digest}.so"
    if library.exists():
        return library
    with _exclusive(library):
        if library.exists():
            return library
        partial = Path(tempfile.mkstemp(dir=CACHE, suffix=".so.tmp")[1])
        try:
            done = subprocess.run([compiler, str(source), "-o", str(partial), *flags],
                                  capture_output=True, text=True)  # fmt: skip
            if done.returncode != 0:
                raise RuntimeError(f"{tag}: gcc failed on {source.name}: {done.stderr.strip()}")
            os.replace(partial, library)
        finally:
            partial.unlink(missing_ok=True)
    return library


def compile_functions(tag: str, functions: list[ca.Function], level: str = O1
                      ) -> tuple[list[ca.Function], str]:  # fmt: skip
    """Compiled equivalents of ``functions`` (same names and signatures, gcc at ``level``)
    and a note: ``"gcc -O1"`` when compiled, otherwise the reason they were not."""
    library, note = compile_library(tag, functions, level)
    if library is None:
        return functions, note
    return [ca.external(f.name(), str(library)) for f in functions], note


def compiled_nlpsol(
    tag: str, plugin: str, nlp: dict[str, ca.SX], options: dict[str, Any], level: str = OG
) -> tuple[ca.Function, str]:
    """``nlpsol(plugin)`` on ``nlp`` with its derivative functions compiled (cached), and
    the note of :func:`compile_library`. The NLP and the functions the plugin asks for are
    generated from an interpreted instance and loaded back from the library by name."""
    interpreted = ca.nlpsol(f"{tag}_vm", plugin, nlp, {**options, "expand": True})
    functions = [interpreted.oracle()]  # "nlp": the loader looks for it by that name
    functions += [interpreted.get_function(n) for n in interpreted.get_function()]
    library, note = compile_library(tag, functions, level)
    if library is None:
        return interpreted, note
    return ca.nlpsol(tag, plugin, str(library), options), note
