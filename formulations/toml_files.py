"""Read a TOML document from a file, with one-line errors naming the field that gave it, and
write plain data (tables, arrays, numbers, strings, booleans) back as TOML."""

from __future__ import annotations

import json
import math
import re
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from formulations.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_toml(path: Path, field: str, spec: str) -> dict[str, Any]:
    """The document at ``path``; ``field`` (e.g. ``scenario``) and ``spec`` (the name the
    user gave) make the error messages: file not found, or not valid TOML."""
    if not path.is_file():
        where = "" if path.is_absolute() else f" (relative paths are read from {Path.cwd()})"
        raise ConfigError(f"{field}: file not found: {spec}{where}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"{field}: {spec} is not valid TOML: {first}") from None


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key)


def _value(value: Any) -> str:
    """One TOML value: bool, int, float (shortest round-trip repr), string or array."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {type(value).__name__}: {value!r}")


def dumps_toml(doc: Mapping[str, Any], prefix: str = "") -> str:
    """``doc`` as TOML text: its plain values first, then one ``[table]`` per nested mapping
    (dotted for deeper levels). ``tomllib.loads`` of the text gives ``doc`` back (floats
    exactly: their repr is the shortest text that round-trips)."""
    lines = [f"{_key(k)} = {_value(v)}" for k, v in doc.items() if not isinstance(v, Mapping)]
    for k, v in doc.items():
        if isinstance(v, Mapping):
            name = f"{prefix}.{_key(k)}" if prefix else _key(k)
            lines += ["", f"[{name}]", dumps_toml(v, name).rstrip("\n")]
    return "\n".join(lines).lstrip("\n") + "\n"
