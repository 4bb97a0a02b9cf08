"""Read a TOML document from a file, with one-line errors naming the field that gave it."""

from __future__ import annotations

import sys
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
        raise ConfigError(f"{field}: file not found: {spec}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"{field}: {spec} is not valid TOML: {first}") from None
