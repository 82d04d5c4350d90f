"""Position and velocity at the IMU point, before the GNSS smoother exists.

Problem: telegrams need a position and velocity at every IMU epoch, while GNSS
fixes arrive at 1-10 Hz at an antenna that sits metres away from the IMU and
moves with the ship's roll and pitch. Assumptions: the MRU attitude is good
(lever-arm terms use it), the velocity is constant between GNSS velocity epochs.

* A fix at the antenna is moved to the IMU: ``p_imu = p_ant - C_nb L``
  (``L = lever_imu_to_antenna_b``); a GNSS velocity likewise:
  ``v_imu = v_ant - C_nb (omega_b x L)``. Course and speed over ground stand in
  for a velocity when none is given (vertical velocity then 0).
* Between fixes the position is propagated with the velocity.
* Without GNSS for ``gnss_timeout_s`` the tracker dead-reckons: with a speed log
  on ``R(heading) [u, w]`` (water-referenced: current shows up as drift), else on the
  last velocity, for at most ``dr_limit_s``; GGA quality is then 6 (estimated).
  After that the position is invalid (quality 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import earth
from .heave_delayed import SMALL_BLOCK
from .types import CourseOverGround, GnssFix, GnssVelocity, SpeedLog

Array = NDArray[np.float64]

QUALITY_NONE = 0
QUALITY_DR = 6


@dataclass
class NavBlock:
    lat: Array
    lon: Array
    h: Array
    vel_n: Array        # (N, 3)
    quality: Array      # (N,) int, GGA quality
    sigma_h: Array      # (N,) horizontal 1-sigma [m]


class PositionTracker:
    """GNSS pass-through with lever arm, propagation and dead reckoning (see module doc)."""

    def __init__(self, lever_imu_to_antenna_b: tuple[float, float, float], gnss_timeout_s: float = 3.0,
                 dr_limit_s: float = 600.0, dr_sigma_growth_m_s: float = 0.2) -> None:
        self.lever = np.asarray(lever_imu_to_antenna_b, dtype=float)
        self.gnss_timeout_s = gnss_timeout_s
        self.dr_limit_s = dr_limit_s
        self.dr_growth = dr_sigma_growth_m_s
        self.anchor: tuple[float, float, float, float] | None = None   # (t, lat, lon, h)
        self.vel_n = np.zeros(3)
        self.vel_known = False
        self.t_fix = -math.inf
        self.t_vel = -math.inf
        self.quality_fix = QUALITY_NONE
        self.sigma_fix = math.nan
        self.speedlog: SpeedLog | None = None
        self.geoid_sep_m = math.nan
        self.nsat, self.hdop = -1, math.nan
        self.t_external = -math.inf

    # ---------------------------------------------------------------- measurements
    def set_state(self, t: float, lat: float, lon: float, h: float, vel_n: Array, sigma_h: float) -> None:
        """Position and velocity at the IMU from an estimator (the GNSS smoother); GNSS fixes
        then only keep the quality and age bookkeeping."""
        self.anchor = (t, lat, lon, h)
        self.vel_n = np.asarray(vel_n, dtype=float)
        self.vel_known = True
        self.t_vel = t
        self.t_external = t
        if math.isfinite(sigma_h):
            self.sigma_fix = sigma_h

    def add_fix(self, fix: GnssFix, C_nb: Array | None) -> None:
        if not (math.isfinite(fix.lat) and math.isfinite(fix.lon) and math.isfinite(fix.h)) or fix.quality == 0:
            return
        if fix.t - self.t_external < self.gnss_timeout_s:
            self.t_fix, self.quality_fix = fix.t, fix.quality
            self.nsat, self.hdop = fix.nsat, fix.hdop
            if math.isfinite(fix.geoid_sep):
                self.geoid_sep_m = fix.geoid_sep
            return
        offset_n = C_nb @ self.lever if C_nb is not None else np.zeros(3)
        rm, rn = earth.radii(fix.lat)
        lat = fix.lat - offset_n[0] / (rm + fix.h)
        lon = fix.lon - offset_n[1] / ((rn + fix.h) * math.cos(fix.lat))
        self.anchor = (fix.t, lat, lon, fix.h + offset_n[2])
        self.t_fix = fix.t
        self.quality_fix = fix.quality
        self.nsat, self.hdop = fix.nsat, fix.hdop
        if math.isfinite(fix.geoid_sep):
            self.geoid_sep_m = fix.geoid_sep
        sig = math.hypot(fix.sigma_n, fix.sigma_e)
        self.sigma_fix = sig if math.isfinite(sig) else math.nan

    def add_velocity(self, v: GnssVelocity, C_nb: Array | None, rate_b: Array | None) -> None:
        if not np.all(np.isfinite(v.vel_n)) or v.t - self.t_external < self.gnss_timeout_s:
            return
        vel = np.array(v.vel_n)
        if C_nb is not None and rate_b is not None and np.all(np.isfinite(rate_b)):
            vel = vel - C_nb @ np.cross(rate_b, self.lever)
        self._set_velocity(v.t, vel)

    def add_course(self, c: CourseOverGround) -> None:
        if c.t - self.t_external < self.gnss_timeout_s:
            return
        if c.t - self.t_vel < 1.5 * self.gnss_timeout_s and self._velocity_from_gnss:
            return            # a true GNSS velocity is present; COG/SOG would only add noise
        if math.isfinite(c.speed) and math.isfinite(c.course):
            self._set_velocity(c.t, np.array([c.speed * math.cos(c.course), c.speed * math.sin(c.course), 0.0]),
                               from_gnss=False)

    def add_speedlog(self, s: SpeedLog) -> None:
        if math.isfinite(s.longitudinal):
            self.speedlog = s

    _velocity_from_gnss = False

    def _set_velocity(self, t: float, vel: Array, from_gnss: bool = True) -> None:
        self._reanchor(t)
        self.vel_n = vel
        self.vel_known = True
        self.t_vel = t
        self._velocity_from_gnss = from_gnss

    def _reanchor(self, t: float) -> None:
        if self.anchor is None:
            return
        lat, lon, h = self._position_at(np.array([t]))
        self.anchor = (t, float(lat[0]), float(lon[0]), float(h[0]))

    def _position_at(self, t: Array) -> tuple[Array, Array, Array]:
        t0, lat0, lon0, h0 = self.anchor  # type: ignore[misc]
        dt = t - t0
        rm, rn = earth.radii(lat0)
        v = self.vel_n
        lat = lat0 + v[0] * dt / (rm + h0)
        lon = lon0 + v[1] * dt / ((rn + h0) * math.cos(lat0))
        return lat, lon, h0 - v[2] * dt

    # ---------------------------------------------------------------- outputs
    def gnss_ok(self, t: float) -> bool:
        return t - self.t_fix <= self.gnss_timeout_s

    def dead_reckoning_velocity(self, heading: float) -> Array | None:
        s = self.speedlog
        if s is None or not math.isfinite(heading):
            return None
        w = s.transverse if math.isfinite(s.transverse) else 0.0
        ch, sh = math.cos(heading), math.sin(heading)
        return np.array([ch * s.longitudinal - sh * w, sh * s.longitudinal + ch * w, 0.0])

    def propagate(self, t: Array, heading_now: float) -> NavBlock:
        """Position, velocity and quality at the IMU epochs ``t`` (constant-velocity segment)."""
        n = t.size
        if self.anchor is None or n == 0:
            nan = np.full(n, math.nan)
            return NavBlock(nan, nan.copy(), nan.copy(), np.full((n, 3), math.nan), np.zeros(n, int), nan.copy())
        age = t[-1] - max(self.t_fix, self.t_external)
        if age > self.gnss_timeout_s:
            v_dr = self.dead_reckoning_velocity(heading_now)
            if v_dr is not None and np.any(v_dr != self.vel_n):
                self._set_velocity(float(t[0]), v_dr, from_gnss=False)
        if n <= SMALL_BLOCK:
            return self._propagate_small(t.tolist())
        lat, lon, h = self._position_at(t)
        ages = t - self.t_fix
        quality = np.where(ages <= self.gnss_timeout_s, self.quality_fix,
                           np.where(ages <= self.gnss_timeout_s + self.dr_limit_s, QUALITY_DR, QUALITY_NONE))
        sigma = np.where(ages <= self.gnss_timeout_s, self.sigma_fix,
                         np.hypot(self.sigma_fix if math.isfinite(self.sigma_fix) else 0.0,
                                  self.dr_growth * np.maximum(ages - self.gnss_timeout_s, 0.0)))
        bad = quality == QUALITY_NONE
        vel = np.tile(self.vel_n if self.vel_known else np.full(3, math.nan), (n, 1))
        if bad.any():
            lat, lon, h = (np.where(bad, math.nan, x) for x in (lat, lon, h))
            vel[bad] = math.nan
            sigma = np.where(bad, math.nan, sigma)
        return NavBlock(lat, lon, h, vel, quality.astype(int), sigma)

    def _propagate_small(self, t: list[float]) -> NavBlock:
        """:meth:`propagate` after the dead-reckoning switch, epoch by epoch: the same arithmetic on floats."""
        t0, lat0, lon0, h0 = self.anchor  # type: ignore[misc]
        rm, rn = (float(r) for r in earth.radii(lat0))
        v0, v1, v2 = self.vel_n.tolist()
        vel = (v0, v1, v2) if self.vel_known else (math.nan,) * 3
        sig0 = self.sigma_fix if math.isfinite(self.sigma_fix) else 0.0
        rows = []
        for ti in t:
            dt, age = ti - t0, ti - self.t_fix
            if age <= self.gnss_timeout_s:
                q, sigma = self.quality_fix, self.sigma_fix
            elif age <= self.gnss_timeout_s + self.dr_limit_s:
                q, sigma = QUALITY_DR, float(np.hypot(sig0, self.dr_growth * max(age - self.gnss_timeout_s, 0.0)))
            else:
                rows.append((math.nan,) * 7 + (QUALITY_NONE,))
                continue
            rows.append((lat0 + v0 * dt / (rm + h0), lon0 + v1 * dt / ((rn + h0) * math.cos(lat0)), h0 - v2 * dt,
                         *vel, sigma, q))
        a = np.array(rows, dtype=float).reshape(-1, 8)
        return NavBlock(a[:, 0], a[:, 1], a[:, 2], a[:, 3:6], a[:, 7].astype(int), a[:, 6])
