"""1PPS edge capture on a serial control line (DCD or CTS).

Problem: a GNSS receiver's pulse-per-second marks the start of each UTC
second to well under a microsecond, but Linux gives no PPS interrupt to a
Python program on a plain serial port. pyserial exposes the modem lines
(``port.cd``, ``port.cts``); this module polls the chosen line every
``poll_s`` in its own thread and reports each edge of the chosen polarity
with the host clock reading, so the edge time is good to about ``poll_s``
(1 ms by default) plus scheduling latency. That is coarse for timing work
but far better than the 10-500 ms latency of the ZDA/RMC sentence itself.

Assumptions: ``get_port()`` returns the current port object (it changes on
reconnect) or None; reading a line of a port that does not have modem lines
(a pseudo-terminal raises ``OSError: ENOTTY``) disables capture with one log
line and a counter. ``sink(t_host)`` must be thread-safe and non-blocking
(the input queue's ``put``).
"""
from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from typing import Any, Callable

log = logging.getLogger(__name__)
LINES = ("dcd", "cts", "dsr", "ri")
_ATTR = {"dcd": "cd", "cts": "cts", "dsr": "dsr", "ri": "ri"}


class PpsCapture:
    """Poll a modem line and call ``sink(host_time)`` on each ``edge`` ("rising"/"falling")."""

    def __init__(self, get_port: Callable[[], Any], line: str, sink: Callable[[float], None],
                 edge: str = "rising", poll_s: float = 0.001,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if line not in LINES or edge not in ("rising", "falling"):
            raise ValueError(f"PPS line must be one of {LINES} and edge rising/falling, got {line!r}, {edge!r}")
        self.get_port, self.attr, self.sink = get_port, _ATTR[line], sink
        self.active_level = edge == "rising"
        self.poll_s, self.clock = poll_s, clock
        self.counts: Counter[str] = Counter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"pps-{line}", daemon=True)
        self.supported = True

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)

    def poll_once(self, last: bool | None) -> bool | None:
        """Read the line once; report an edge; return the level (None if unreadable)."""
        port = self.get_port()
        if port is None:
            return None
        try:
            level = bool(getattr(port, self.attr))
        except OSError as e:
            self.supported = False
            self.counts["unsupported"] += 1
            log.warning("PPS: cannot read the %s line of this port (%s); PPS capture disabled", self.attr, e)
            return None
        except Exception:              # a port that is being closed by its reader (reconnect)
            self.counts["read_errors"] += 1
            return None
        if last is not None and level != last and level == self.active_level:
            self.counts["edges"] += 1
            self.sink(self.clock())
        return level

    def _run(self) -> None:
        level: bool | None = None
        while not self._stop.is_set() and self.supported:
            level = self.poll_once(level)
            self._stop.wait(self.poll_s)
