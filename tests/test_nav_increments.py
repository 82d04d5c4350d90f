"""Position and velocity between smoother estimates follow the MRU's acceleration.

The smoother's estimate is for its epoch and reaches the navigator a batch or
more later; from there the output carries on with the acceleration integrated
since that epoch (``seapath.fusion.nav_increments``), for at most the horizon.
"""
from __future__ import annotations

import math

import numpy as np

from seapath.fusion import earth
from seapath.fusion.nav_increments import InertialIncrements
from seapath.fusion.navigator import INERTIAL_HORIZON_S, PositionTracker
from seapath.fusion.types import GnssFix

DT = 0.005
LAT, LON, H = math.radians(63.4), math.radians(10.4), 5.0


def _accel(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f_n = np.column_stack((0.3 * np.sin(0.7 * t), -0.2 * np.cos(1.3 * t), np.full(t.size, -9.8)))
    return f_n, f_n[:, 2] + 9.8 + 0.5 * np.sin(2.0 * t)


def test_blocks_and_single_samples_give_the_same_sums() -> None:
    t = 100.0 + DT * np.arange(2000)
    f_n, a_down = _accel(t)
    one, blocks = InertialIncrements(), InertialIncrements()
    for i in range(t.size):
        one.add(t[i:i + 1], f_n[i:i + 1], a_down[i:i + 1])
    for i in range(0, t.size, 37):
        blocks.add(t[i:i + 37], f_n[i:i + 37], a_down[i:i + 37])
    assert one.t == blocks.t and one.sums == blocks.sums       # bit for bit
    assert one.t[-1] - one.t[0] <= 2.0 * one.keep_s + 1e-9      # older epochs are let go


def test_constant_acceleration_is_integrated_exactly_and_a_nan_restarts() -> None:
    inc = InertialIncrements()
    t = DT * np.arange(401)
    a = np.array([0.2, -0.1, 0.05])
    inc.add(t, np.tile(a, (t.size, 1)), np.full(t.size, a[2]))
    s = inc.at(2.0)
    assert s is not None
    assert np.allclose(s[:3], a * 2.0, atol=1e-12) and np.allclose(s[3:], a * 2.0**2 / 2.0, atol=1e-12)
    inc.add(np.array([2.005]), np.full((1, 3), math.nan), np.array([math.nan]))
    assert inc.at(2.0) is None and inc.restarts == 1


def _tracker_after_estimate(a_n: np.ndarray, seconds: float) -> tuple[PositionTracker, np.ndarray, object]:
    nav = PositionTracker((0.0, 0.0, 0.0))
    t = 10.0 + DT * np.arange(int(round(seconds / DT)) + 1)
    f_n = np.tile(a_n - np.array([0.0, 0.0, 9.8]), (t.size, 1))
    nav.add_acceleration(t[:41], f_n[:41], np.full(41, a_n[2]))
    nav.add_fix(GnssFix(float(t[40]), LAT, LON, H), None)
    nav.set_state(float(t[40]), LAT, LON, H, np.array([5.0, 1.0, 0.0]), 0.5)   # the estimate is at t[40]
    nav.add_acceleration(t[41:], f_n[41:], np.full(t.size - 41, a_n[2]))
    return nav, t, nav.propagate(t[41:], 0.0)


def test_the_output_carries_on_from_the_estimate_with_the_acceleration() -> None:
    a_n = np.array([0.1, -0.2, 0.3])
    nav, t, nb = _tracker_after_estimate(a_n, 1.0)
    d = t[41:] - t[40]
    assert np.allclose(nb.vel_n, np.array([5.0, 1.0, 0.0]) + d[:, None] * a_n, atol=1e-9)
    rm, rn = earth.radii(LAT)
    north = (nb.lat - LAT) * (rm + H)
    east = (nb.lon - LON) * (rn + H) * math.cos(LAT)
    assert np.allclose(north, 5.0 * d + 0.05 * d**2, atol=1e-6)
    assert np.allclose(east, 1.0 * d - 0.1 * d**2, atol=1e-6)
    assert np.allclose(H - nb.h, 0.15 * d**2, atol=1e-6)


def test_beyond_the_horizon_the_velocity_is_held() -> None:
    a_n = np.array([0.1, 0.0, 0.0])
    nav, t, nb = _tracker_after_estimate(a_n, INERTIAL_HORIZON_S + 2.0)
    d = t[41:] - t[40]
    inside = d <= INERTIAL_HORIZON_S
    assert np.allclose(nb.vel_n[inside, 0], 5.0 + 0.1 * d[inside], atol=1e-9)
    held = nb.vel_n[~inside, 0]
    assert np.allclose(held, held[0]) and abs(held[0] - (5.0 + 0.1 * INERTIAL_HORIZON_S)) < 0.1 * DT + 1e-9
    rm, _ = earth.radii(LAT)
    north = (nb.lat - LAT) * (rm + H)
    assert np.allclose(np.diff(north[~inside]), held[0] * DT, rtol=1e-6)          # position goes on with it
