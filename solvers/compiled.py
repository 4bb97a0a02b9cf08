"""Compile CasADi functions to C once and load them back (a cache keyed by the C source).

The interpreted CasADi virtual machine evaluates a large SX graph slower than the same
graph compiled with gcc; ``-O1`` is the default level, and callers choose another per
function where it is faster (docs/solvers.md, "Compiled code"). Compiled
libraries are cached in ``.cache/compiled/`` at the repository root (or ``$MOMPC_CACHE``).
Without a C compiler, or with ``MOMPC_NO_COMPILE=1``, the interpreted functions are used
and the solver records that in its settings.

The cache is safe to share between processes and to interrupt:

- gcc writes into a private temporary folder; the library is then copied into the cache
  under a temporary name that carries this process's id and renamed into place (atomic);
- a temporary file whose process is gone (killed mid-copy) is removed by the next
  compile; an interrupted compile removes its own;
- an entry that is empty, not a shared library, or that fails to load is removed and
  built again;
- of several processes that need the same library at once, one compiles it (a lock file
  per library in ``.locks/``) and the others wait and load it;
- a compile expected to take more than :data:`solvers.gcc_compile.ANNOUNCE_S` says on
  stderr what it compiles and about how long it takes.

The cache's folder, locks and publishing are :mod:`solvers.compile_cache`'s; gcc's runs,
their announcements and log, and libraries from C sources :mod:`solvers.gcc_compile`'s.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

from solvers import compile_cache, gcc_compile

FLAGS = ("-O1", "-fPIC", "-shared")
MAX_INSTRUCTIONS = 1_500_000
"""Graphs larger than this are left interpreted: gcc time grows faster than the gain."""


def _load(library: Path, functions: list[ca.Function]) -> list[ca.Function] | None:
    """The functions from ``library``, or None if it is not a loadable library holding them."""
    if not compile_cache.looks_valid(library):
        return None
    try:
        return [ca.external(f.name(), str(library)) for f in functions]
    except RuntimeError:
        return None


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
    flags = (optimisation, *FLAGS[1:], *gcc_compile.CPU_FLAGS)
    with tempfile.TemporaryDirectory(prefix="mompc-compile-") as tmp:
        gen = ca.CodeGenerator(f"{tag}.c", {"with_header": False})
        for f in functions:
            gen.add(f)
        gen.generate(tmp + os.sep)
        source = Path(tmp, f"{tag}.c")
        digest = gcc_compile.cache_digest(source.read_bytes(), flags)
        library = compile_cache.CACHE / f"{tag}-{digest}.so"
        if not rebuild and compile_cache.looks_valid(library):
            return library, "gcc " + optimisation
        with compile_cache.exclusive(library):
            if not rebuild and compile_cache.looks_valid(library):  # built meanwhile
                return library, "gcc " + optimisation
            library.unlink(missing_ok=True)  # absent, empty or corrupt: build it (again)
            try:
                compile_cache.sweep_temporaries(compile_cache.CACHE)
                compile_cache.publish(gcc_compile.run_gcc(compiler, source, tag, flags), library)
            except (OSError, subprocess.CalledProcessError) as exc:
                return None, f"interpreted (compile failed: {type(exc).__name__})"
    return library, "gcc " + optimisation


@dataclass(frozen=True)
class CompiledFunctions:
    """Functions as :func:`compile_functions` returns them, with the library that holds
    them (None when they stay interpreted): C code may call them there by name."""

    functions: list[ca.Function]
    note: str
    library: Path | None


_LOADED: dict[tuple[str, ...], CompiledFunctions] = {}
"""Functions this process already compiled or loaded, by :func:`_memo_key`: the next
solver built on the same graphs (the suite's next run of a solver and scenario) reuses
them instead of generating their C again to find the cached library."""


_KEYS: OrderedDict[tuple[object, ...], tuple[list[ca.Function], tuple[str, ...] | None]] = (
    OrderedDict()
)
""":func:`_memo_key` of the very function objects it was computed for (kept alive here,
so that their ids stay theirs): the graphs a builder memoised per process
(:mod:`formulations.graph_memo`) returns again are not serialised again."""
MAX_KEYS = 64


def _memo_key(tag: str, functions: list[ca.Function], level: str) -> tuple[str, ...] | None:
    """What decides the compiled functions: the graphs (their serialisation), the tag, the
    level, the cache folder and ``MOMPC_NO_COMPILE``; None when a graph cannot be
    serialised (then nothing is reused)."""
    identity = (tag, level, str(compile_cache.CACHE), os.environ.get("MOMPC_NO_COMPILE", ""),
                *(id(f) for f in functions))  # fmt: skip
    known = _KEYS.get(identity)
    if known is not None and all(a is b for a, b in zip(known[0], functions, strict=True)):
        _KEYS.move_to_end(identity)
        return known[1]
    key = _serialised_key(tag, functions, level)
    _KEYS[identity] = (list(functions), key)
    while len(_KEYS) > MAX_KEYS:
        _KEYS.popitem(last=False)
    return key


def _serialised_key(tag: str, functions: list[ca.Function], level: str
                    ) -> tuple[str, ...] | None:  # fmt: skip
    """:func:`_memo_key` from the graphs' serialisation."""
    digest = hashlib.sha256()
    try:
        for f in functions:
            digest.update(f.serialize().encode())
    except RuntimeError:
        return None
    return (tag, level, str(compile_cache.CACHE), os.environ.get("MOMPC_NO_COMPILE", ""),
            digest.hexdigest())  # fmt: skip


def _memoised(key: tuple[str, ...] | None, build: Callable[[], CompiledFunctions]
              ) -> CompiledFunctions:  # fmt: skip
    """``build()``, or what it returned before for ``key`` in this process."""
    if key is not None and key in _LOADED:
        found = _LOADED[key]
        return CompiledFunctions(list(found.functions), found.note, found.library)
    built = build()
    if key is not None:
        _LOADED[key] = CompiledFunctions(list(built.functions), built.note, built.library)
    return built


def compile_located(tag: str, functions: list[ca.Function], optimisation: str = "-O1"
                    ) -> CompiledFunctions:  # fmt: skip
    """:func:`compile_functions`, with the library's path."""
    key = _memo_key(tag, functions, optimisation)
    return _memoised(key, lambda: _compile_located(tag, functions, optimisation))


def _compile_located(tag: str, functions: list[ca.Function], optimisation: str
                     ) -> CompiledFunctions:  # fmt: skip
    library, note = compile_library(tag, functions, optimisation)
    if library is None:
        return CompiledFunctions(functions, note, None)
    loaded = _load(library, functions)
    if loaded is None:
        library, note = compile_library(tag, functions, optimisation, rebuild=True)
        loaded = _load(library, functions) if library is not None else None
    if loaded is None or library is None:
        return CompiledFunctions(functions, "interpreted (the compiled library does not load)",
                                 None)  # fmt: skip
    return CompiledFunctions(loaded, note, library)


def compile_functions(tag: str, functions: list[ca.Function], optimisation: str = "-O1"
                      ) -> tuple[list[ca.Function], str]:  # fmt: skip
    """Compiled equivalents of ``functions`` (same names and signatures) and a note.

    The note is ``"gcc -O1"`` (the level used) when compiled, otherwise the reason they
    were not. A cached library that does not load is built again once. Within one process
    the same graphs are compiled and loaded once (:data:`_LOADED`).
    """
    compiled = compile_located(tag, functions, optimisation)
    return compiled.functions, compiled.note


FLAT_MAX_N = 10
"""Stage-wise functions (``map``/``mapaccum`` over stage kernels) are expanded into one flat
SX graph up to this horizon, where the flat graph evaluates faster; longer horizons keep
the MX graph, whose loops make its code size, and gcc's time, independent of N. Each
caller picks gcc's level for the flat and the looped graphs (see
:func:`compile_stagewise`). The PMP's Riccati step does not use this: its fused stage
kernels are as fast as MX graphs and compile at -O2 at every N
(:data:`solvers.pmp.graphs.RICCATI_OPTIMISATION`; figures in docs/solvers.md, "Compiled
code")."""
FLAT_MAX_INSTRUCTIONS = 70_000
"""Flat graphs larger than this keep the MX graph at any N: the spline path's exact SQP
linearisation (77k instructions flat; the other scenarios' 32-57k) linearises as fast
looped, for an eighth of the gcc time (docs/solvers.md, "Compiled code")."""


def stagewise_graphs(functions: list[ca.Function], N: int, flat_max_n: int = FLAT_MAX_N
                     ) -> list[ca.Function]:  # fmt: skip
    """The graphs :func:`compile_stagewise` compiles for horizon ``N``: ``functions``
    expanded into flat SX up to ``flat_max_n`` stages and :data:`FLAT_MAX_INSTRUCTIONS`,
    the MX graphs as they are otherwise (the standalone C export generates the same
    ones)."""
    if flat_max_n < N:
        return list(functions)
    flat = [f.expand() for f in functions]
    if sum(f.n_instructions() for f in flat) > FLAT_MAX_INSTRUCTIONS:
        return list(functions)
    return flat


def compile_stagewise(tag: str, functions: list[ca.Function], N: int, flat_level: str = "-O1",
                      loop_level: str = "-O1") -> tuple[list[ca.Function], str]:  # fmt: skip
    """:func:`compile_functions` of stage-wise ``functions`` of horizon ``N``: flat SX at
    ``flat_level`` up to :data:`FLAT_MAX_N`, the MX graphs at ``loop_level`` beyond (the
    levels' timings: docs/solvers.md, "Compiled code")."""
    compiled = compile_stagewise_located(tag, functions, N, flat_level, loop_level)
    return compiled.functions, compiled.note


def compile_stagewise_located(tag: str, functions: list[ca.Function], N: int,
                              flat_level: str = "-O1", loop_level: str = "-O1",
                              flat_max_n: int = FLAT_MAX_N) -> CompiledFunctions:  # fmt: skip
    """:func:`compile_stagewise`, with the library's path (flat up to ``flat_max_n``
    stages)."""

    def build() -> CompiledFunctions:
        graphs = stagewise_graphs(functions, N, flat_max_n)
        if graphs[0].is_a("SXFunction"):
            return compile_located(f"{tag}_sx", graphs, flat_level)
        return compile_located(tag, graphs, loop_level)

    # the key before expanding: that costs too
    options = f"{flat_level} {loop_level} {flat_max_n}"
    return _memoised(_memo_key(f"{tag} from", functions, options), build)


NLP_OPTIMISATION = "-Og"
"""gcc's level for :func:`compiled_nlpsol` (FATROP, CasADi's SQP, IPOPT where compiled): as
fast a step as -O1 for much less gcc time (docs/solvers.md, "The peers' generated code")."""


def compiled_nlpsol(
    tag: str, plugin: str, nlp: dict[str, ca.SX], options: dict[str, Any]
) -> tuple[ca.Function, str]:
    """``nlpsol(plugin)`` on ``nlp`` with its derivative functions compiled (cached, at
    :data:`NLP_OPTIMISATION`), and the note of :func:`compile_library`. The NLP and the
    functions the plugin asks for are generated from an interpreted instance and loaded back
    from the library by name."""
    solver, note, _ = compiled_nlpsol_located(tag, plugin, nlp, options)
    return solver, note


def compiled_nlpsol_located(
    tag: str, plugin: str, nlp: dict[str, ca.SX], options: dict[str, Any]
) -> tuple[ca.Function, str, Path | None]:
    """:func:`compiled_nlpsol`, with the library's path (None when interpreted)."""
    key = _nlp_key(tag, plugin, nlp, options)
    known = _NLP_LIBRARIES.get(key) if key is not None else None
    if known is not None and known[0].is_file():
        return ca.nlpsol(tag, plugin, str(known[0]), options), known[1], known[0]
    interpreted = ca.nlpsol(f"{tag}_vm", plugin, nlp, {**options, "expand": True})
    functions = [interpreted.oracle()]  # "nlp": the loader looks for it by that name
    functions += [interpreted.get_function(n) for n in interpreted.get_function()]
    library, note = compile_library(tag, functions, NLP_OPTIMISATION)
    if library is None:
        return interpreted, note, None
    if key is not None:
        _NLP_LIBRARIES[key] = (library, note)
    return ca.nlpsol(tag, plugin, str(library), options), note, library


_NLP_LIBRARIES: dict[tuple[str, ...], tuple[Path, str]] = {}
""":func:`compiled_nlpsol`'s libraries in this process, by :func:`_nlp_key`: the next set-up
of the same NLP loads its library at once, without generating the plugin's functions and
their C again."""


def _nlp_key(tag: str, plugin: str, nlp: dict[str, Any], options: dict[str, Any]
             ) -> tuple[str, ...] | None:  # fmt: skip
    """What decides :func:`compiled_nlpsol`'s library: the NLP's expressions (serialised),
    the plugin, its options, the tag, the cache folder and ``MOMPC_NO_COMPILE``; None when
    the NLP cannot be serialised."""
    try:
        graph = ca.Function("nlp_key", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]]).serialize()
    except (RuntimeError, KeyError):
        return None
    digest = hashlib.sha256(graph.encode()).hexdigest()
    return (tag, plugin, repr(sorted(options.items())), str(compile_cache.CACHE),
            os.environ.get("MOMPC_NO_COMPILE", ""), digest)  # fmt: skip
