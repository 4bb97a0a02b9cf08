"""Compile CasADi functions to C once and load them back (a cache keyed by the C source).

The interpreted CasADi virtual machine evaluates a large SX graph (e.g. the PMP Newton
system, ~60k instructions at N = 10) about 4x slower than the same graph compiled with
``gcc -O1``. ``-O2`` and ``-O3`` were measured no faster on this graph and take 6x longer to
compile. Compiled libraries are cached in ``.cache/compiled/`` at the repository root (or
``$MOMPC_CACHE``), written atomically so that parallel workers can share them. Without a C
compiler, or with ``MOMPC_NO_COMPILE=1``, the interpreted functions are used and the
solver records that in its settings.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca

CACHE = Path(
    os.environ.get("MOMPC_CACHE", Path(__file__).resolve().parents[1] / ".cache" / "compiled")
)
FLAGS = ("-O1", "-fPIC", "-shared")
MAX_INSTRUCTIONS = 1_500_000
"""Graphs larger than this are left interpreted: gcc time grows faster than the gain."""


def compile_library(tag: str, functions: list[ca.Function], optimisation: str = "-O1"
                    ) -> tuple[Path | None, str]:  # fmt: skip
    """A shared library holding ``functions`` compiled with gcc at ``optimisation``
    (cached), and a note.

    Returns ``(path, "gcc -O1")``, or ``(None, reason)`` when they are to stay interpreted.
    """
    flags = (optimisation, *FLAGS[1:])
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
            CACHE.mkdir(parents=True, exist_ok=True)
            partial = Path(tempfile.mkstemp(dir=CACHE, suffix=".so.tmp")[1])
            try:
                subprocess.run([compiler, *flags, str(source), "-o", str(partial)],
                               check=True, capture_output=True)  # fmt: skip
                os.replace(partial, library)
            except (OSError, subprocess.CalledProcessError) as exc:
                partial.unlink(missing_ok=True)
                return None, f"interpreted (compile failed: {type(exc).__name__})"
    return library, "gcc " + optimisation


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
    CACHE.mkdir(parents=True, exist_ok=True)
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


def compile_functions(tag: str, functions: list[ca.Function], optimisation: str = "-O1"
                      ) -> tuple[list[ca.Function], str]:  # fmt: skip
    """Compiled equivalents of ``functions`` (same names and signatures) and a note.

    The note is ``"gcc -O1"`` (the level used) when compiled, otherwise the reason they
    were not.
    """
    library, note = compile_library(tag, functions, optimisation)
    if library is None:
        return functions, note
    return [ca.external(f.name(), str(library)) for f in functions], note


FLAT_MAX_N = 10
"""Stage-wise functions (``map``/``mapaccum`` over stage kernels) are expanded into one flat
SX graph and compiled at -O2 up to this horizon. Measured at N = 10: a PMP Newton
iteration 10 us flat against 42 us as an MX graph at -O1, an exact-Hessian SQP
linearisation 12 us against 41 (compile 5-18 s); at N = 20 the flat PMP functions took
66 s of gcc, so longer horizons keep the MX graph (its loops make its code size
independent of N)."""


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
