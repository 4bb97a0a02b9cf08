"""The compile cache's folder and what makes it safe to share and to interrupt: a lock
per library, atomic publishing under a temporary name, the sweep of debris a killed process
left, the check that an entry is a shared library, and recipes (a library found again
without regenerating its sources).

Compiled libraries are cached in ``.cache/compiled/`` at the repository root (or
``$MOMPC_CACHE``); the rules the cache keeps are listed in :mod:`solvers.compiled`.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path

CACHE = Path(
    os.environ.get("MOMPC_CACHE", Path(__file__).resolve().parents[1] / ".cache" / "compiled")
)
STALE_TEMP_AGE_S = 60.0
"""A temporary cache file lives for one copy (milliseconds): one older than this whose
process is gone is debris (the age also protects a process of another PID namespace)."""
LEGACY_TEMP_AGE_S = 6 * 3600.0
"""``tmp*.so.tmp`` files of an older naming (no process id) older than this are debris."""
ELF_MAGIC = b"\x7fELF"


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


@contextlib.contextmanager
def exclusive(library: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``library``'s lock file: of several processes that need
    the same library at once (the suite's workers), one compiles it and the others wait
    and load it, instead of all running gcc on the same source."""
    locks = library.parent / ".locks"
    locks.mkdir(parents=True, exist_ok=True)
    with open(locks / f"{library.stem}.lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def looks_valid(library: Path) -> bool:
    """A non-empty file that starts like a shared library."""
    try:
        with library.open("rb") as fh:
            return fh.read(4) == ELF_MAGIC
    except OSError:
        return False


def publish(built: Path, library: Path) -> None:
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


def recipe_library(tag: str, recipe: str) -> Path | None:
    """The cached library that :func:`remember_recipe` recorded for ``tag`` and the digest
    ``recipe`` of everything its generated sources follow from (a small ``.recipe`` file in
    the cache naming it), or None: a caller whose sources come from a slow generator skips
    the generator for a library it has built before."""
    index = CACHE / f"{tag}-{recipe}.recipe"
    try:
        library = CACHE / index.read_text(encoding="utf-8").strip()
    except OSError:
        return None
    return library if library.parent == CACHE and looks_valid(library) else None


def remember_recipe(tag: str, recipe: str, library: Path) -> None:
    """Record that ``library`` (in the cache) is what ``recipe`` builds (atomically)."""
    index = CACHE / f"{tag}-{recipe}.recipe"
    index.parent.mkdir(parents=True, exist_ok=True)
    partial = index.with_name(f".{index.name}.{os.getpid()}.tmp")
    partial.write_text(library.name, encoding="utf-8")
    os.replace(partial, index)
