"""Health states of each sensor and of the solution, with an injected clock.

Problem: a DP operator or a survey engineer must see at once whether each
sensor and the navigation solution can be trusted, every telegram must say
so in its own quality fields, and a sensor that stops must turn the outputs
invalid within a bounded time (100 ms for the IMU), whether or not the loop
gets any data. One small state machine per sensor, and one for the solution
built on them, all evaluated against a clock passed in (the host monotonic
clock live, sensor time for the simulator, a fake clock in tests):

``ABSENT -> ALIGNING -> NOMINAL -> DEGRADED -> INVALID``

Sensor (:class:`SensorHealth`), from the time of its last good message and
the share of rejected messages among the last :attr:`SensorRule.window`:

* ABSENT: nothing received yet;
* ALIGNING: good data, but fewer than ``warmup`` good messages so far;
* NOMINAL: fresh good data, few rejections;
* DEGRADED: good data late (older than ``degraded_after_s``), more than
  ``max_reject_fraction`` rejected, or a consumer's complaint (:meth:`SensorHealth.complain`:
  e.g. the smoother rejecting the fixes that arrive, a GNSS jump);
* INVALID: no good data for ``invalid_after_s``, or only rejected data.

Solution (:class:`SolutionHealth`): ABSENT until the IMU sends, INVALID while
the IMU is INVALID (nothing else can carry attitude), ALIGNING while the
attitude core levels or aligns, DEGRADED while the IMU or a configured aiding
sensor is not NOMINAL (the reasons are listed), else NOMINAL.

Each transition is logged once, with its reason and time; :attr:`transitions`
counts them.
"""
from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterable

log = logging.getLogger(__name__)

ABSENT, ALIGNING, NOMINAL, DEGRADED, INVALID = "ABSENT", "ALIGNING", "NOMINAL", "DEGRADED", "INVALID"
STATES = (ABSENT, ALIGNING, NOMINAL, DEGRADED, INVALID)
Clock = Callable[[], float]


@dataclass(frozen=True)
class SensorRule:
    """When a sensor's data are late, degraded or invalid (seconds of the health clock)."""

    degraded_after_s: float
    invalid_after_s: float
    warmup: int = 3
    window: int = 20
    max_reject_fraction: float = 0.2

    def __post_init__(self) -> None:
        if not (0.0 < self.degraded_after_s <= self.invalid_after_s < math.inf):
            raise ValueError(f"SensorRule: expected 0 < degraded_after_s <= invalid_after_s, found "
                             f"{self.degraded_after_s!r}, {self.invalid_after_s!r}")


def imu_rule(invalid_after_s: float) -> SensorRule:
    """The IMU (at any rate): late at 60 % of ``invalid_after_s``; 5 % rejected frames degrade it."""
    return SensorRule(0.6 * invalid_after_s, invalid_after_s, warmup=20, window=200, max_reject_fraction=0.05)


class SensorHealth:
    """The state of one sensor (module doc); ``good``/``bad`` record messages, ``evaluate`` decides."""

    def __init__(self, name: str, rule: SensorRule) -> None:
        self.name, self.rule = name, rule
        self.state, self.reason = ABSENT, "nothing received"
        self.t_good = -math.inf
        self.n_good = self.n_bad = 0
        self.transitions = 0
        self._recent: deque[bool] = deque(maxlen=rule.window)
        self._complaint: tuple[float, str] | None = None

    def good(self, now: float, n: int = 1) -> None:
        if n <= 0:
            return
        self.n_good += n
        self.t_good = max(self.t_good, now)
        self._recent.extend([True] * min(n, self.rule.window))

    def bad(self, now: float, n: int = 1) -> None:
        if n <= 0:
            return
        self.n_bad += n
        self._recent.extend([False] * min(n, self.rule.window))

    def complain(self, now: float, reason: str, hold_s: float) -> None:
        """A consumer finds the data wrong (e.g. rejected by the smoother): DEGRADED for ``hold_s``."""
        self._complaint = (now + hold_s, reason)

    def evaluate(self, now: float) -> str:
        state, reason = self._classify(now)
        if state != self.state:
            level = logging.INFO if STATES.index(state) <= STATES.index(NOMINAL) else logging.WARNING
            log.log(level, "health: %s %s -> %s (%s)", self.name, self.state, state, reason)
            self.transitions += 1
        self.state, self.reason = state, reason
        return state

    def _classify(self, now: float) -> tuple[str, str]:
        rule = self.rule
        if self.n_good == 0:
            return (INVALID, f"{self.n_bad} messages, none valid") if self.n_bad else (ABSENT, "nothing received")
        age = now - self.t_good
        if age > rule.invalid_after_s:
            return INVALID, f"no valid data for {age:.3f} s"
        if self.n_good < rule.warmup:
            return ALIGNING, f"{self.n_good} of {rule.warmup} messages"
        if age > rule.degraded_after_s:
            return DEGRADED, f"late: last valid data {age:.3f} s ago"
        rejected = self._recent.count(False)
        if self._recent and rejected > rule.max_reject_fraction * len(self._recent):
            return DEGRADED, f"{rejected} of the last {len(self._recent)} messages rejected"
        if self._complaint is not None and now < self._complaint[0]:
            return DEGRADED, self._complaint[1]
        return NOMINAL, "valid data"


class SolutionHealth:
    """The solution's state from its sensors and the attitude core's status (module doc)."""

    def __init__(self, clock: Clock, imu: SensorHealth, aiding: Iterable[SensorHealth] = ()) -> None:
        self.clock = clock
        self.imu = imu
        self.aiding = list(aiding)
        self.sensors = {s.name: s for s in [imu, *self.aiding]}
        self.state, self.reason = ABSENT, "no IMU data"
        self.transitions = 0

    def evaluate(self, attitude_status: str) -> str:
        """Re-evaluate every sensor at the clock's time, then the solution; returns its state."""
        now = self.clock()
        for s in self.sensors.values():
            s.evaluate(now)
        state, reason = self._classify(attitude_status)
        if state != self.state:
            level = logging.INFO if state in (ALIGNING, NOMINAL) else logging.WARNING
            log.log(level, "health: solution %s -> %s (%s)", self.state, state, reason)
            self.transitions += 1
        self.state, self.reason = state, reason
        return state

    def _classify(self, attitude_status: str) -> tuple[str, str]:
        imu = self.imu
        if imu.state == ABSENT:
            return ABSENT, "no IMU data"
        if imu.state == INVALID:
            return INVALID, f"IMU: {imu.reason}"
        if attitude_status != NOMINAL:
            return ALIGNING, f"attitude {attitude_status}"
        bad = [f"{s.name} {s.state}: {s.reason}" for s in self.sensors.values() if s.state != NOMINAL]
        if bad:
            return DEGRADED, "; ".join(bad)
        return NOMINAL, "all sensors nominal"

    def report(self) -> dict[str, dict[str, str | int]]:
        """Per sensor and for the solution: state, reason, transitions (for the health log and zenoh)."""
        out: dict[str, dict[str, str | int]] = {
            name: {"state": s.state, "reason": s.reason, "transitions": s.transitions, "good": s.n_good,
                   "bad": s.n_bad} for name, s in self.sensors.items()}
        out["solution"] = {"state": self.state, "reason": self.reason, "transitions": self.transitions}
        return out
