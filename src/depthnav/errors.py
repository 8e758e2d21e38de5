"""The user-facing error type.

A :class:`DepthnavError` is a problem with what the user asked for (a config value, a file, a
path). Its message is one line that names the problem and the fix; the CLI prints it without a
traceback and exits non-zero. Internal invariants use ``assert`` instead.
"""

from __future__ import annotations


class DepthnavError(Exception):
    """A user error whose message is a single line naming the problem and the remedy."""


class ConfigError(DepthnavError):
    """An unknown config key or an invalid config value; the message names the key."""
