"""The one exception type for bad user input (scenario files, CLI values, configs)."""

from __future__ import annotations


class ConfigError(ValueError):
    """A user-supplied value is invalid; the message is one line naming the field and value."""


def field_name(key: object) -> str:
    """A user-supplied key as it may appear in a one-line message (quoted if unusual)."""
    text = str(key)
    return text if text.isidentifier() or text.replace("-", "_").isidentifier() else repr(text)
