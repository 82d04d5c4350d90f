"""A progress bar on stderr for long offline runs (shown only after a few seconds)."""
from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    def __init__(self, total: float, label: str = "", stream: TextIO | None = None, delay_s: float = 2.0) -> None:
        self.total = max(total, 1e-9)
        self.label = label
        self.stream = stream or sys.stderr
        self.start = time.monotonic()
        self.delay_s = delay_s
        self._last = 0.0
        self.shown = False

    def update(self, done: float) -> None:
        now = time.monotonic()
        if now - self.start < self.delay_s or now - self._last < 0.2:
            return
        self._last = now
        self.shown = True
        frac = min(max(done / self.total, 0.0), 1.0)
        elapsed = now - self.start
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * int(frac * 30)
        self.stream.write(f"\r{self.label} [{bar:<30}] {frac * 100:5.1f}%  {elapsed:6.1f} s  eta {eta:5.0f} s")
        self.stream.flush()

    def close(self) -> None:
        if self.shown:
            self.update(self.total)
            self.stream.write("\n")
            self.stream.flush()
