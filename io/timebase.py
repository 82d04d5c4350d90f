"""Time stamping: sensor clock versus host receive time, and UTC from GNSS sharpened by 1PPS.

Problem: IMU frames carry the sensor's own clock; NMEA lines from a GNSS
receiver, a gyrocompass or a speed log carry none that the host can use
directly, only the host time at which their bytes arrived. The navigation
time base is the IMU sensor time, so every host receive time must be mapped
onto it, and UTC must be mapped onto it for the telegrams.

:class:`ClockOffset` estimates ``offset = host - sensor`` from the pairs
(sensor time of a frame, host receive time of the chunk that completed it).
Assumptions: transport latency is non-negative and often near its minimum,
so the **lower envelope** of ``host - sensor`` over a sliding window
(``window_s`` of host time) is the offset (a chunk that holds several frames
gives its earlier frames a larger apparent latency, which the envelope
ignores); the clocks drift by at most ~100 ppm, i.e. 0.4 ms over 4 s. The
latency above the envelope is reported as ``jitter_s`` (its RMS, exponential
average over ``1 / alpha`` frames). A jump of the sensor clock by more than
``reset_s`` (sensor restart) restarts the estimator and is counted.

:class:`UtcClock` turns ZDA/RMC times into the UTC mapping. Without 1PPS the
mapping is late by the sentence latency (tens to hundreds of ms). With 1PPS
(edge at the start of each UTC second, captured on DCD/CTS by
:mod:`seapath.io.pps`), the sentence that follows a pulse within
``pps_window_s`` and names a whole second is taken to name that pulse (the
usual receiver behaviour, gpsd's too): the mapping is then the pulse time,
good to the edge capture resolution.
"""
from __future__ import annotations

import math
from collections import Counter, deque

from seapath.fusion.types import UtcTime


class ClockOffset:
    """Lower-envelope estimate of ``host - sensor`` [s] with latency jitter (see module doc)."""

    def __init__(self, window_s: float = 4.0, reset_s: float = 1.0, alpha: float = 0.005) -> None:
        self.window_s = window_s
        self.reset_s = reset_s
        self.alpha = alpha
        self._env: deque[tuple[float, float]] = deque()
        self.offset = math.nan
        self._mean = 0.0
        self._mean_sq = 0.0
        self.samples = 0
        self.resets = 0

    def update(self, sensor_t: float, host_t: float) -> None:
        """Account for one (sensor time, host receive time) pair."""
        d = host_t - sensor_t
        if not math.isfinite(d):
            return
        if math.isfinite(self.offset) and abs(d - self.offset) > self.reset_s:
            self._env.clear()
            self.resets += 1
            self._mean = self._mean_sq = 0.0
        env = self._env
        while env and env[-1][1] >= d:
            env.pop()
        env.append((host_t, d))
        while env[0][0] < host_t - self.window_s:
            env.popleft()
        self.offset = env[0][1]
        r = d - self.offset
        a = self.alpha if self.samples else 1.0
        self._mean += a * (r - self._mean)
        self._mean_sq += a * (r * r - self._mean_sq)
        self.samples += 1

    @property
    def latency_s(self) -> float:
        """Mean receive latency above the envelope [s] (nan before the first pair)."""
        return self._mean if self.samples else math.nan

    @property
    def jitter_s(self) -> float:
        """RMS of the receive latency about its mean [s]."""
        if not self.samples:
            return math.nan
        return math.sqrt(max(0.0, self._mean_sq - self._mean * self._mean))

    def to_sensor(self, host_t: float) -> float:
        """Sensor time of a host time (nan until the first pair)."""
        return host_t - self.offset

    def to_host(self, sensor_t: float) -> float:
        return sensor_t + self.offset


class UtcClock:
    """UTC mapping records from ZDA/RMC, sharpened by 1PPS edges (see module doc).

    ``pps(t)`` takes an edge at sensor time ``t``; ``utc(rec)`` takes a
    UtcTime whose ``t`` is the sentence's receive time on the sensor time base
    and returns the record to use (the pulse-anchored one when it applies).
    """

    def __init__(self, pps_window_s: float = 0.95, whole_second_tol_s: float = 0.005) -> None:
        self.pps_window_s = pps_window_s
        self.tol = whole_second_tol_s
        self._pps: float | None = None
        self._pps_used: float | None = None
        self.counts: Counter[str] = Counter()
        self.sentence_latency_s = math.nan

    def pps(self, t: float) -> None:
        if math.isfinite(t):
            if self._pps is not None and not 0.9 < t - self._pps < 1.1:
                self.counts["pps_irregular"] += 1
            self._pps = t
            self.counts["pps_edges"] += 1

    def utc(self, rec: UtcTime) -> UtcTime:
        p = self._pps
        whole = round(rec.utc)
        if (p is None or p == self._pps_used or not 0.0 <= rec.t - p < self.pps_window_s
                or abs(rec.utc - whole) > self.tol):
            self.counts["utc_coarse"] += 1
            return rec
        self._pps_used = p
        self.sentence_latency_s = rec.t - p
        self.counts["utc_pps"] += 1
        return UtcTime(t=p, utc=float(whole))
