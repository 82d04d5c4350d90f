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
from typing import Any, Callable, Iterable

from seapath.config import ConfigError
from seapath.fusion.types import GnssFix, Health, Heading, SpeedLog, Status

log = logging.getLogger(__name__)

STATES = tuple(Health)     # in order of severity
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
        self.state, self.reason = Health.ABSENT, "nothing received"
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

    def evaluate(self, now: float) -> Health:
        state, reason = self._classify(now)
        if state != self.state:
            level = logging.INFO if STATES.index(state) <= STATES.index(Health.NOMINAL) else logging.WARNING
            log.log(level, "health: %s %s -> %s (%s)", self.name, self.state, state, reason)
            self.transitions += 1
        self.state, self.reason = state, reason
        return state

    def _classify(self, now: float) -> tuple[Health, str]:
        rule = self.rule
        if self.n_good == 0:
            if self.n_bad:
                return Health.INVALID, f"{self.n_bad} messages, none valid"
            return Health.ABSENT, "nothing received"
        age = now - self.t_good
        if age > rule.invalid_after_s:
            return Health.INVALID, f"no valid data for {age:.3f} s"
        if self.n_good < rule.warmup:
            return Health.ALIGNING, f"{self.n_good} of {rule.warmup} messages"
        if age > rule.degraded_after_s:
            return Health.DEGRADED, f"late: last valid data {age:.3f} s ago"
        rejected = self._recent.count(False)
        if self._recent and rejected > rule.max_reject_fraction * len(self._recent):
            return Health.DEGRADED, f"{rejected} of the last {len(self._recent)} messages rejected"
        if self._complaint is not None and now < self._complaint[0]:
            return Health.DEGRADED, self._complaint[1]
        return Health.NOMINAL, "valid data"


class SolutionHealth:
    """The solution's state from its sensors and the attitude core's status (module doc)."""

    def __init__(self, clock: Clock, imu: SensorHealth, aiding: Iterable[SensorHealth] = ()) -> None:
        self.clock = clock
        self.imu = imu
        self.aiding = list(aiding)
        self.sensors = {s.name: s for s in [imu, *self.aiding]}
        self.state, self.reason = Health.ABSENT, "no IMU data"
        self.transitions = 0

    def evaluate(self, attitude_status: Status, integrity: Health = Health.NOMINAL,
                 integrity_reason: str = "") -> Health:
        """Re-evaluate every sensor at the clock's time, then the solution; returns its state.

        ``integrity``: the estimator's own verdict on its stated accuracy (:mod:`seapath.fusion.integrity`):
        ALIGNING (the smoother's first warm-up) or DEGRADED makes a solution that would be NOMINAL
        that state, with its reason."""
        now = self.clock()
        for s in self.sensors.values():
            s.evaluate(now)
        state, reason = self._classify(attitude_status)
        if state == Health.NOMINAL and integrity != Health.NOMINAL:
            state = Health.ALIGNING if integrity == Health.ALIGNING else Health.DEGRADED
            reason = f"integrity: {integrity_reason or integrity}"
        if state != self.state:
            level = logging.INFO if state in (Health.ALIGNING, Health.NOMINAL) else logging.WARNING
            log.log(level, "health: solution %s -> %s (%s)", self.state, state, reason)
            self.transitions += 1
        self.state, self.reason = state, reason
        return state

    def _classify(self, attitude_status: Status) -> tuple[Health, str]:
        imu = self.imu
        if imu.state == Health.ABSENT:
            return Health.ABSENT, "no IMU data"
        if imu.state == Health.INVALID:
            return Health.INVALID, f"IMU: {imu.reason}"
        if attitude_status != Status.NOMINAL:
            return Health.ALIGNING, f"attitude {attitude_status}"
        bad = [f"{s.name} {s.state}: {s.reason}" for s in self.sensors.values() if s.state != Health.NOMINAL]
        if bad:
            return Health.DEGRADED, "; ".join(bad)
        return Health.NOMINAL, "all sensors nominal"

    def report(self) -> dict[str, dict[str, str | int]]:
        """Per sensor and for the solution: state, reason, transitions (for the health log and zenoh)."""
        out: dict[str, dict[str, str | int]] = {
            name: {"state": s.state, "reason": s.reason, "transitions": s.transitions, "good": s.n_good,
                   "bad": s.n_bad} for name, s in self.sensors.items()}
        out["solution"] = {"state": self.state, "reason": self.reason, "transitions": self.transitions}
        return out


RECORD_ROLE = {GnssFix: "gnss", Heading: "heading", SpeedLog: "speedlog"}


def sensor_time_health(aiding: Iterable[str], clock: Clock, rules: dict[str, SensorRule]) -> SolutionHealth:
    """States for data without receive times (simulator, replay files): named by role, on sensor time."""
    return SolutionHealth(clock, SensorHealth("imu", rules["imu"]),
                          [SensorHealth(role, rules[role]) for role in aiding if role in rules])


def feed_records(states: SolutionHealth, imu_t: Any, records: Iterable[Any]) -> None:
    """Good messages by sensor time: the IMU epochs ``imu_t`` (array) and typed records."""
    if imu_t is not None and len(imu_t):
        states.imu.good(float(imu_t[-1]), len(imu_t))
    for rec in records:
        role = RECORD_ROLE.get(type(rec))
        if role in states.sensors:
            states.sensors[role].good(float(rec.t))


def rules(section: Any) -> dict[str, SensorRule]:
    """The limits of a ``[health]`` section per role (ConfigError naming the section if inconsistent)."""
    h = section
    try:
        return {"imu": imu_rule(h.imu_invalid_after_s),
                "gnss": SensorRule(h.gnss_degraded_after_s, h.gnss_invalid_after_s),
                "heading": SensorRule(h.heading_degraded_after_s, h.heading_invalid_after_s),
                "speedlog": SensorRule(h.speedlog_degraded_after_s, h.speedlog_invalid_after_s),
                "magnetometer": SensorRule(1.0, 10.0)}
    except ValueError as e:
        raise ConfigError(f"[health]: {e} (each *_degraded_after_s at most its *_invalid_after_s)") from None


def for_inputs(section: Any, roles: Iterable[tuple[str, str]], clock: Clock) -> SolutionHealth:
    """States of configured inputs ``(name, role)`` (exactly one role imu) with ``[health]`` limits."""
    limits = rules(section)
    roles = list(roles)
    imu = next(SensorHealth(n, limits[r]) for n, r in roles if r == "imu")
    return SolutionHealth(clock, imu, [SensorHealth(n, limits[r]) for n, r in roles if r != "imu"])


def last_arrivals(chunks: Iterable[tuple[int, Any]], names: list[str]) -> dict[str, float]:
    """Per input name, the receive time of its newest chunk among ``(input index, chunk)``."""
    last: dict[str, float] = {}
    for i, c in chunks:
        last[names[i]] = max(last.get(names[i], c.t_rx), c.t_rx)
    return last


class PipelineFeed:
    """Tells the states what each step of an input pipeline brought (live, and replay of a recording).

    Good and rejected messages are the increments of ``InputPipeline.activity()``,
    dated by the newest arrival of their input; ``smoother_unhealthy`` (a count that
    grows while the smoother's estimates disagree with the fixes) makes the GNSS
    inputs DEGRADED for ``COMPLAINT_HOLD_S``.
    """

    COMPLAINT_HOLD_S = 2.0

    def __init__(self, states: SolutionHealth, gnss_names: Iterable[str]) -> None:
        self.states = states
        self.gnss_names = list(gnss_names)
        self._seen: dict[str, tuple[int, int]] = {}
        self._unhealthy = 0

    def step(self, now: float, activity: dict[str, tuple[int, int]], arrivals: dict[str, float],
             smoother_unhealthy: int = 0) -> None:
        for name, (good, bad) in activity.items():
            g0, b0 = self._seen.get(name, (0, 0))
            t_rx = arrivals.get(name, now)
            self.states.sensors[name].good(t_rx, good - g0)
            self.states.sensors[name].bad(t_rx, bad - b0)
            self._seen[name] = (good, bad)
        if smoother_unhealthy > self._unhealthy:
            self._unhealthy = smoother_unhealthy
            for name in self.gnss_names:
                self.states.sensors[name].complain(now, "the smoother's estimate disagrees with the fixes "
                                                        "(rejected: a jump?)", self.COMPLAINT_HOLD_S)
