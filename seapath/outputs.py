"""Telegram output ports of the foundation: stdout, a file, UDP unicast.

Each port writes whole telegrams (CR LF appended here, at the edge) and counts
what it sent and dropped; a failing port is counted and logged, never fatal.
Serial, TCP server and IEC 61162-450 multicast ports arrive with the I/O issue.
"""
from __future__ import annotations

import logging
import socket
import sys
from pathlib import Path
from typing import TextIO

from .config import OutputSection

log = logging.getLogger(__name__)


class OutputPort:
    def __init__(self, section: OutputSection) -> None:
        self.section = section
        self.sent = 0
        self.dropped = 0
        self.errors = 0

    def write(self, sentences: list[str]) -> None:
        data = "".join(s + "\r\n" for s in sentences)
        try:
            self._write(data.encode("ascii"))
            self.sent += len(sentences)
        except OSError as e:
            self.dropped += len(sentences)
            self.errors += 1
            if self.errors in (1, 10, 100) or self.errors % 1000 == 0:
                log.warning("output %s: %s (%d write errors so far)", self.describe(), e, self.errors)

    def _write(self, data: bytes) -> None:
        raise NotImplementedError

    def describe(self) -> str:
        return self.section.kind

    def close(self) -> None:
        pass


class StreamPort(OutputPort):
    def __init__(self, section: OutputSection, stream: TextIO) -> None:
        super().__init__(section)
        self.stream = stream

    def _write(self, data: bytes) -> None:
        self.stream.write(data.decode("ascii"))
        self.stream.flush()


class FilePort(OutputPort):
    def __init__(self, section: OutputSection) -> None:
        super().__init__(section)
        Path(section.path).parent.mkdir(parents=True, exist_ok=True)
        self.f = open(section.path, "ab")

    def _write(self, data: bytes) -> None:
        self.f.write(data)
        self.f.flush()

    def describe(self) -> str:
        return f"file {self.section.path}"

    def close(self) -> None:
        self.f.close()


class UdpPort(OutputPort):
    """One datagram per telegram (receivers such as OpenCPN expect that)."""

    def __init__(self, section: OutputSection) -> None:
        super().__init__(section)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.addr = (section.address, section.port)

    def write(self, sentences: list[str]) -> None:
        for s in sentences:
            super().write([s])

    def _write(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)

    def describe(self) -> str:
        return f"udp {self.addr[0]}:{self.addr[1]}"

    def close(self) -> None:
        self.sock.close()


def open_port(section: OutputSection, stdout: TextIO | None = None) -> OutputPort:
    if section.kind == "stdout":
        return StreamPort(section, stdout or sys.stdout)
    if section.kind == "file":
        return FilePort(section)
    return UdpPort(section)
