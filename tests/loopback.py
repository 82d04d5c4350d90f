"""Loopback helpers shared by the daemon tests: free ports and a UDP telegram sink."""
from __future__ import annotations

import socket
import threading
import time


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class UdpSink:
    """A UDP socket on 127.0.0.1 receiving the daemon's telegrams: every datagram with its arrival time."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.port = self.sock.getsockname()[1]
        self.received: list[tuple[float, bytes]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            self.received.append((time.monotonic(), data))

    def since(self, t: float) -> list[bytes]:
        return [d for tr, d in list(self.received) if tr >= t]

    @property
    def lines(self) -> list[tuple[float, str]]:
        """Every text line received, with the arrival time of its datagram."""
        return [(t, ln) for t, d in list(self.received) for ln in d.decode("ascii", "replace").splitlines() if ln]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sock.close()
