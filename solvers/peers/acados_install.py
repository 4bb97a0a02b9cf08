"""The acados wheel as the suite uses it: its folder, acados_template pointed at it, and
its shared libraries loaded by full path from a private copy in the compile cache in which
HPIPM's library name is changed (``libhpipm.so`` -> ``libhpipa.so``): the casadi wheel
ships an HPIPM of the same name (another build), which the dynamic linker would otherwise
hand to whichever of the two loads second. Also a context that silences acados's output."""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import importlib.util
import io
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from formulations.errors import ConfigError
from solvers.compile_cache import CACHE

LIBRARIES = ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so")
"""The wheel's libraries, in load order (each needs only those before it)."""
RENAMED = {b"libhpipm.so\0": b"libhpipa.so\0"}
"""Library names changed in the private copy (same length: the ELF string tables keep their
layout)."""


def acados_folder() -> Path:
    """The folder that holds ``acados_template`` and the wheel's ``install/`` (ConfigError
    when acados_template cannot be found)."""
    found = importlib.util.find_spec("acados_template")
    if found is None or found.origin is None:
        raise ConfigError("acados: acados_template not found (make installs it, see README)")
    return Path(found.origin).resolve().parents[1]


def environment() -> Path:
    """Point acados_template at the wheel's install folder (lib/, include/, bin/t_renderer)
    and at itself; returns the install folder."""
    root = acados_folder()
    install = root / "install"
    os.environ["ACADOS_SOURCE_DIR"] = str(install)
    os.environ["ACADOS_PYTHON_INTERFACE_PATH"] = str(root / "acados_template")
    os.environ["TERA_PATH"] = str(install / "bin" / "t_renderer")
    return install


def acados_include() -> Path:
    """The wheel's header folder (acados, HPIPM, BLASFEO, qpOASES_e)."""
    return environment() / "include"


_PRIVATE: list[ctypes.CDLL] = []


def private_libraries() -> Path:
    """The wheel's libraries copied into the cache with the names of :data:`RENAMED`
    changed, and loaded (by full path, in :data:`LIBRARIES` order); returns their folder."""
    source = environment() / "lib"
    digest = hashlib.sha256()
    for name in LIBRARIES:
        digest.update((source / name).read_bytes())
    folder = CACHE / f"acados-lib-{digest.hexdigest()[:16]}"
    if not all((folder / renamed(n)).is_file() for n in LIBRARIES):
        folder.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix=".acados-lib-tmp-", dir=folder.parent) as tmp:
            for name in LIBRARIES:
                data = (source / name).read_bytes()
                for old, new in RENAMED.items():
                    data = data.replace(old, new)
                Path(tmp, renamed(name)).write_bytes(data)
            with contextlib.suppress(OSError):  # another process published it first
                Path(tmp).rename(folder)
                Path(tmp).mkdir()  # for the context manager's clean-up
    if not _PRIVATE:
        _PRIVATE.extend(ctypes.CDLL(str(folder / renamed(n))) for n in LIBRARIES)
    return folder


def renamed(name: str) -> str:
    data = (name + "\0").encode()
    for old, new in RENAMED.items():
        data = data.replace(old, new)
    return data[:-1].decode()


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Standard output and error pointed at /dev/null: Python's (acados_template prints)
    and the process's file descriptors (C code and child processes, t_renderer)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    sink = io.StringIO()
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)
