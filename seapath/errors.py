"""The exception tree of seapath: every error says what was expected and what was found."""
from __future__ import annotations


class SeapathError(Exception):
    """Root of all seapath errors."""


class ConfigError(SeapathError):
    """A configuration file or value is invalid (names section and key)."""


class InputFormatError(SeapathError):
    """A line or frame of input does not have the expected form.

    ``source`` names the file or port, ``line`` is 1-based (None for streams),
    ``raw`` is the offending input exactly as received.
    """

    def __init__(self, message: str, source: str = "", line: int | None = None, raw: bytes | str = b""):
        self.source = source
        self.line = line
        self.raw = raw
        where = f"{source}:{line}: " if source and line is not None else (f"{source}: " if source else "")
        super().__init__(where + message)
