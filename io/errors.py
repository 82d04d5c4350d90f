"""The one exception of the input layer: a line or frame that does not have the expected form.

Decoders of streams never raise (they count a rejection); readers of whole files raise this,
naming the file and the line, so that a replay stops at the first line it cannot trust. The
service reports it like its own errors (:mod:`seapath.errors`).
"""
from __future__ import annotations


class InputFormatError(ValueError):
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
