"""The one exception type for bad user input (scenario files, CLI values, configs)."""

from __future__ import annotations


class ConfigError(ValueError):
    """A user-supplied value is invalid; the message is one line naming the field and value."""
