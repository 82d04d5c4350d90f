"""The exception tree of seapath: every error says what was expected and what was found.

The input layer's :class:`~seapath.io.errors.InputFormatError` (a ``ValueError``: bad input, named by
file and line) is re-exported here; the command line reports it like a :class:`SeapathError`.
"""
from __future__ import annotations

from seapath.io.errors import InputFormatError

__all__ = ["ConfigError", "InputFormatError", "SeapathError"]


class SeapathError(Exception):
    """Root of all seapath errors."""


class ConfigError(SeapathError):
    """A configuration file or value is invalid (names section and key)."""
