"""Atomic file writes, the JSON/CSV formats of the outputs, and the checks that an output
location can be written before any work is done."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd

from formulations.errors import ConfigError


def _clean(value: Any) -> Any:
    """JSON-safe copy: NaN and inf become null, numpy scalars become Python numbers."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file and rename: never half-written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """UTF-8 text, written atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: Path, data: Any) -> None:
    """Pretty, sorted, JSON-safe, atomic."""
    atomic_write_text(path, json.dumps(_clean(data), indent=2, sort_keys=True) + "\n")


def write_csv(path: Path, frame: pd.DataFrame) -> None:
    """CSV with full float precision, atomic."""
    atomic_write_text(path, frame.to_csv(index=False, float_format="%.10g"))


def _existing_ancestor(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (``.`` for a relative path)."""
    current = path
    while not current.exists() and current != current.parent:
        current = current.parent
    return current


def check_output_dir(path: Path, field: str = "out") -> None:
    """Raise ConfigError (one line) unless ``path`` is a folder this process can write
    into, or can be created as one. Creates nothing: a probe file is made and removed in
    ``path`` or in the nearest existing ancestor that would hold it."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{field}: {path} is a file, not a folder")
    ancestor = _existing_ancestor(path)
    if not ancestor.is_dir():
        raise ConfigError(f"{field}: cannot create {path}: {ancestor} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=ancestor, prefix=".mompc-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        what = "write into" if ancestor == path else f"create {path} in"
        raise ConfigError(f"{field}: cannot {what} {ancestor} ({exc.strerror})") from None


def check_output_file(path: Path, field: str = "out") -> None:
    """Raise ConfigError unless the file ``path`` can be written (its folder checked as by
    :func:`check_output_dir`; ``path`` itself must not be a folder)."""
    if path.is_dir():
        raise ConfigError(f"{field}: {path} is a folder, not a file")
    check_output_dir(path.parent if str(path.parent) else Path("."), field)


def format_cell(value: Any, pattern: str) -> str:
    """``value`` formatted by ``pattern`` for a table cell: ``-`` for None or a non-finite
    float, ``str(value)`` where the pattern does not apply."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    try:
        return pattern.format(value)
    except (ValueError, TypeError):
        return str(value)
