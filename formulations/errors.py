"""The one exception type for bad user input (scenario files, CLI values, configs)."""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from typing import Any


class ConfigError(ValueError):
    """A user-supplied value is invalid; the message is one line naming the field and value."""


def field_name(key: object) -> str:
    """A user-supplied key as it may appear in a one-line message (quoted if unusual)."""
    text = str(key)
    return text if text.isidentifier() or text.replace("-", "_").isidentifier() else repr(text)


def did_you_mean(word: object, choices: Iterable[str]) -> str:
    """``"; did you mean 'horizon'?"`` for the closest of ``choices`` (letter case ignored),
    else for the longest choice that begins the word (``mass`` -> ``m``), or ``""``."""
    by_lower = {c.lower(): c for c in choices}
    text = str(word).lower()
    hint = difflib.get_close_matches(text, list(by_lower), n=1)
    if not hint:
        hint = sorted((c for c in by_lower if c and text.startswith(c)), key=len)[-1:]
    return f"; did you mean {by_lower[hint[0]]!r}?" if hint else ""


def unknown_key(where: str, key: object, known: Iterable[str], source: str = "",
                renamed: Mapping[str, str] | None = None) -> ConfigError:  # fmt: skip
    """The error for a key that is not one of ``known``: names the field (``where.key``, or
    ``key`` alone when ``where`` is empty), lists the known keys and suggests the closest,
    or, for a key of an older file in ``renamed``, names its new name."""
    names = sorted(known)
    field = f"{where}.{field_name(key)}" if where else field_name(key)
    place = f" in {source}" if source else ""
    hint = (f"; renamed {renamed[key]}" if renamed and isinstance(key, str) and key in renamed
            else did_you_mean(key, names))  # fmt: skip
    return ConfigError(f"{field}: unknown key{place} (known: {', '.join(names)}){hint}")


def finite_number(name: str, value: Any) -> float:
    """``value`` as a float, or a ConfigError naming ``name``: not a number (a bool is
    not one), or not finite."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ConfigError(f"{name}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{name}: must be finite, got {value!r}")
    return float(value)
