"""Line framing of text byte streams (NMEA 0183, TSS1) from serial ports, TCP and UDP datagrams.

Problem: a serial read or a TCP segment ends anywhere, often mid-sentence,
and a line may be garbage without an end. :class:`LineSplitter` turns chunks
into complete lines (LF terminated; a CR before it is removed later by the
decoders' strip) and keeps the incomplete tail for the next chunk. A line
longer than ``max_line_bytes`` without LF is cut there and handed on as it is
(the decoder rejects and counts it), so memory stays bounded on a binary
stream. A datagram is a complete message: its last line needs no LF.
"""
from __future__ import annotations


class LineSplitter:
    """Chunks of bytes in, lines (without LF) out; ``overlong`` counts cut lines."""

    def __init__(self, max_line_bytes: int = 1024) -> None:
        self.max_line_bytes = max_line_bytes
        self._tail = b""
        self.overlong = 0

    def feed(self, data: bytes, end_of_message: bool = False) -> list[bytes]:
        """Complete lines of ``self._tail + data``; with ``end_of_message`` the rest too."""
        buf = self._tail + data
        parts = buf.split(b"\n")
        self._tail = parts.pop()
        lines = [p for p in parts]
        while len(self._tail) > self.max_line_bytes:
            lines.append(self._tail[:self.max_line_bytes])
            self._tail = self._tail[self.max_line_bytes:]
            self.overlong += 1
        if end_of_message and self._tail:
            lines.append(self._tail)
            self._tail = b""
        return [line for line in lines if line.strip()]
