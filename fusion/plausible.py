"""What a measurement can physically be: the limits every input is held to before it reaches the engines.

Problem: a finite but absurd value (an increment of 1e300 rad, a height of 1e300 m, a
sigma of 1e-300 m, a fix at the pole) passes every "is it a number" check and then
breaks the maths downstream: gtsam finds the system indeterminate, the east axis of
the NED frame is undefined at the pole (a longitude of 4e9 deg came out), a block of
1e300 s cannot be cut into pieces. Such a value is not a measurement of a ship: it is
rejected, with its reason, before it is used.

The limits are wider than any sensor or vessel seapath is for, never tuned to data:

* IMU: angular rate up to ``MAX_RATE_RAD_S`` (50 rad/s, 2900 deg/s, above the range of
  any navigation or automotive gyro), specific force up to ``MAX_ACCEL_M_S2`` (50 g);
  increments over ``(t_prev, t]`` are held to these times the interval.
* GNSS position: latitude within ``MAX_ABS_LAT_RAD`` (89.9 deg: the NED mechanisation
  and the east-north conversion need a defined east; 11 km from the pole), longitude
  finite, height in ``H_RANGE_M`` (-10 km to 100 km), sigmas in ``POS_SIGMA_RANGE_M`` or nan.
* GNSS velocity, course over ground, speed log: speed up to ``MAX_SPEED_M_S`` (100 m/s,
  194 kn: three times the fastest craft at sea); sigmas in ``VEL_SIGMA_RANGE_M_S`` or nan.
* heading: finite; sigma in ``HEADING_SIGMA_RANGE_RAD`` or nan.
* time: ``|t| <= MAX_ABS_T_S`` (1e10 s, 300 years: any sensor time base).

:func:`record_problem` names what is wrong with a record (None if nothing);
:func:`imu_problems` does the same for a block of IMU samples, vectorised. The replay
readers (:mod:`seapath.io.textfiles`) stop at such a value with file and line; the
live processor counts it per reason (``imu_implausible``, ``implausible_<kind>_<reason>``)
and drops it, or, for an IMU sample whose time is good, holds the last good increments.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import G0
from .types import CourseOverGround, GnssFix, GnssVelocity, Heading, SpeedLog

MAX_RATE_RAD_S = 50.0
MAX_ACCEL_M_S2 = 50.0 * G0
MAX_ABS_LAT_RAD = math.radians(89.9)
H_RANGE_M = (-1.0e4, 1.0e5)
POS_SIGMA_RANGE_M = (1.0e-4, 1.0e4)
MAX_SPEED_M_S = 100.0
VEL_SIGMA_RANGE_M_S = (1.0e-4, 1.0e2)
HEADING_SIGMA_RANGE_RAD = (1.0e-6, math.pi)
MAX_ABS_T_S = 1.0e10


def _sigma_ok(s: float, lo_hi: tuple[float, float]) -> bool:
    return math.isnan(s) or lo_hi[0] <= s <= lo_hi[1]


def record_problem(ev: Any) -> str | None:
    """The reason an aiding record cannot be a measurement (a short key), or None."""
    t = float(ev.t)
    if not (math.isfinite(t) and abs(t) <= MAX_ABS_T_S):
        return "time"
    if isinstance(ev, GnssFix):
        if not (math.isfinite(ev.lat) and abs(ev.lat) <= MAX_ABS_LAT_RAD and math.isfinite(ev.lon)):
            return "position"
        if not (math.isfinite(ev.h) and H_RANGE_M[0] <= ev.h <= H_RANGE_M[1]):
            return "height"
        if not all(_sigma_ok(s, POS_SIGMA_RANGE_M) for s in (ev.sigma_n, ev.sigma_e, ev.sigma_d)):
            return "sigma"
    elif isinstance(ev, GnssVelocity):
        v = ev.vel_n
        if not (math.isfinite(v[0]) and math.isfinite(v[1])) or math.isinf(v[2]):
            return "velocity"
        if math.hypot(v[0], v[1], 0.0 if math.isnan(v[2]) else v[2]) > MAX_SPEED_M_S:
            return "speed"
        if not all(_sigma_ok(float(s), VEL_SIGMA_RANGE_M_S) for s in ev.sigma):
            return "sigma"
    elif isinstance(ev, CourseOverGround):
        if math.isfinite(ev.speed) and abs(ev.speed) > MAX_SPEED_M_S or math.isinf(ev.course):
            return "speed"
    elif isinstance(ev, SpeedLog):
        for x in (ev.longitudinal, ev.transverse):
            if math.isinf(x) or (math.isfinite(x) and abs(x) > MAX_SPEED_M_S):
                return "speed"
    elif isinstance(ev, Heading):
        if not math.isfinite(ev.heading):
            return "heading"
        if not _sigma_ok(ev.sigma, HEADING_SIGMA_RANGE_RAD):
            return "sigma"
    return None


def imu_problems(t: np.ndarray, dtheta: np.ndarray, dv: np.ndarray, t_prev: float = math.nan) -> np.ndarray:
    """Boolean mask (N,): samples whose time or increments no IMU can give.

    An increment is held to the limit times its interval ``t - t_prev`` (the first sample
    of a block uses ``t_prev``, the last sample before it; without one, the next interval).
    Non-finite values are problems too.
    """
    t = np.asarray(t, dtype=float)
    n = t.size
    if n <= 4:                       # the live loop's one sample a step: scalar maths, a few microseconds
        return np.array(_few(t.tolist(), np.asarray(dtheta).tolist(), np.asarray(dv).tolist(), t_prev), dtype=bool)
    bad = bad_times(t)
    bad |= ~(np.isfinite(dtheta).all(axis=1) & np.isfinite(dv).all(axis=1))
    if n == 0:
        return bad
    dt = np.empty(n)
    dt[1:] = np.diff(t)
    dt[0] = t[0] - t_prev if math.isfinite(t_prev) else (dt[1] if n > 1 else math.inf)
    with np.errstate(invalid="ignore", over="ignore"):
        span = np.where(np.isfinite(dt) & (dt > 0), dt, np.inf)       # time faults are the MRU's to count
        bad |= _norm(dtheta) > MAX_RATE_RAD_S * span
        bad |= _norm(dv) > MAX_ACCEL_M_S2 * span
    return bad


def bad_times(t: np.ndarray) -> np.ndarray:
    """Boolean mask: times no sensor time base has (non-finite, or beyond ``MAX_ABS_T_S``)."""
    t = np.asarray(t, dtype=float)
    return ~(np.isfinite(t) & (np.abs(t) <= MAX_ABS_T_S))


def _few(t: list[float], dtheta: list[list[float]], dv: list[list[float]], t_prev: float) -> list[bool]:
    """:func:`imu_problems` for a few samples, the same rules."""
    out = []
    for i, ti in enumerate(t):
        prev = t[i - 1] if i else t_prev
        dt = ti - prev if math.isfinite(prev) else (t[1] - ti if len(t) > 1 else math.inf)
        span = dt if math.isfinite(dt) and dt > 0 else math.inf
        a, b = dtheta[i], dv[i]
        finite = all(map(math.isfinite, a)) and all(map(math.isfinite, b))
        out.append(not (math.isfinite(ti) and abs(ti) <= MAX_ABS_T_S and finite
                        and math.hypot(*a) <= MAX_RATE_RAD_S * span and math.hypot(*b) <= MAX_ACCEL_M_S2 * span))
    return out


def _norm(a: np.ndarray) -> np.ndarray:
    """Row norms without overflow (1e300 stays 1e300); nan counts as 0 (caught as non-finite)."""
    a = np.nan_to_num(np.asarray(a, dtype=float), nan=0.0, posinf=np.inf, neginf=np.inf)
    return np.hypot(np.hypot(a[:, 0], a[:, 1]), a[:, 2])


def held_increments(bad: np.ndarray, dtheta: np.ndarray, dv: np.ndarray,
                    last: tuple[np.ndarray, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The increments with each ``bad`` sample's replaced by the last good sample's (``last``:
    the one before the block, or None), and the mask of samples to keep: a bad sample before
    any good one has nothing to hold and is dropped. A hold, not a drop: the rotation of the
    sample's interval is not lost."""
    dth, dvv = np.array(dtheta, dtype=float), np.array(dv, dtype=float)
    keep = np.ones(bad.size, bool) if last is not None else np.cumsum(~bad) > 0
    for i in range(bad.size):
        if not bad[i]:
            last = (dth[i], dvv[i])
        elif last is not None:
            dth[i], dvv[i] = last
    return dth, dvv, keep
