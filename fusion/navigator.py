"""Position and velocity at the IMU point, before the GNSS smoother exists.

Problem: telegrams need a position and velocity at every IMU epoch, while GNSS
fixes arrive at 1-10 Hz at an antenna that sits metres away from the IMU and
moves with the ship's roll and pitch. Assumptions: the MRU attitude is good
(lever-arm terms use it), the velocity is constant between GNSS velocity epochs.

* A fix at the antenna is moved to the IMU: ``p_imu = p_ant - C_nb L``
  (``L = lever_imu_to_antenna_b``); a GNSS velocity likewise:
  ``v_imu = v_ant - C_nb (omega_b x L)``. Course and speed over ground stand in
  for a velocity when none is given (vertical velocity then 0).
* Between fixes the position is propagated with the velocity. From an estimate
  of the GNSS smoother (:meth:`PositionTracker.set_state`) it is propagated with the
  MRU's navigation-frame acceleration as well (:mod:`seapath.fusion.nav_increments`),
  for at most ``INERTIAL_HORIZON_S``; the increments are then held (a smoother
  that stopped answering does not turn into free inertial navigation).
* Without GNSS for ``gnss_timeout_s`` the tracker dead-reckons: with a speed log
  on ``R(heading) [u, w]`` (water-referenced: current shows up as drift), else on the
  last velocity, for at most ``dr_limit_s``; GGA quality is then 6 (estimated).
  After that the position is invalid (quality 0).
* When the position is aided again after coasting (the first fix after dead
  reckoning, the smoother's first estimate with a fix after an outage) and it lies
  more than the fix's horizontal 1-sigma ``s`` from the output, the output does not
  jump: it keeps the horizontal offset ``x = p_out - p_aided`` (north, east, metres)
  and lets it decay critically damped, ``x'' + 2 w x' + w^2 x = 0``
  (:class:`PositionBlend`), from rest, ``w = 1 / blend_tau_s`` (1 s: the smoother's own
  estimate still settles over the first seconds back, and the blend takes that in
  too). The output is within ``s`` of the aided position after ``u tau``,
  ``(1 + u) e^-u = s / |x0|``: it grows with the log of the offset, 2.8 s for 3 m at
  0.7 m, 4.6 s for 12 m, 7.7 s for 5 m at an RTK fix's 2 cm. The peak correction speed
  ``w |x0| / e`` is held to one sigma per output interval (``w`` is lowered for offsets
  beyond ~500 sigma at 200 Hz), so no output-to-output step exceeds ``s``. (One sigma
  per GNSS epoch was tried: with RTK sigmas it took minutes.) While the offset is
  beyond ``s`` every step joins the blend (``w`` only slows); later steps pass as they
  come, so it decays to 1 cm and ends. A step within ``s`` after a gap is taken as it
  comes. Normal operation is untouched: its re-anchoring steps (a few cm, more than
  an RTK sigma on a car) start no blend, nor do the first fix, the first smoother
  estimate, steps while coasting, or a fix after the position was invalid (nothing
  to jump from). Meanwhile the quality is the fix's (the position is
  aided again), the sigma is ``hypot(sigma, |x|)`` (it covers the offset still to go),
  the velocity is the aided one and the height takes the aided value at once. Steps
  are measured at the last output made, so the output itself is continuous.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import earth
from .heave_delayed import SMALL_BLOCK
from .nav_increments import InertialIncrements, Sums
from .types import CourseOverGround, GnssFix, GnssVelocity, SpeedLog

Array = NDArray[np.float64]

QUALITY_NONE = 0
QUALITY_DR = 6
E = math.e
BLEND_DONE_M = 0.01     # a blend ends when its offset (and what its rate still carries) is below this
INERTIAL_HORIZON_S = 3.0   # acceleration increments from an estimate's epoch for this long (then held)
Offsets = tuple[float, float, float, float, float, float]   # dv north, east, down [m/s]; dp [m]
_ZERO: Offsets = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PositionBlend:
    """Output-minus-aided position offset decaying critically damped from ``t0``.

    ``x(s) = (x0 + (v0 + w x0) s) e^{-w s}``, ``x'(s) = (v0 - w (v0 + w x0) s) e^{-w s}``,
    ``s = t - t0`` (``x0``, ``v0``: north, east (2,) [m], [m/s]; ``w`` [1/s]).
    """

    t0: float
    x0_n: Array
    v0_n: Array
    omega: float

    def at(self, t: Array) -> tuple[Array, Array]:
        """Offset and its rate at epochs ``t`` (N,): two (N, 2) arrays."""
        s = np.maximum(np.asarray(t, dtype=float) - self.t0, 0.0)[:, None]
        w, b = self.omega, self.v0_n + self.omega * self.x0_n
        decay = np.exp(-w * s)
        return (self.x0_n + b * s) * decay, (self.v0_n - w * b * s) * decay

    def done(self, t: float, tol_m: float) -> bool:
        """Offset and the distance its rate still carries both below ``tol_m``."""
        x, v = (a[0] for a in self.at(np.array([t])))
        return float(np.linalg.norm(x)) < tol_m and float(np.linalg.norm(v)) / self.omega < tol_m


def fold_jump(blend: PositionBlend | None, t: float, jump_n: Array, sigma_h: float, output_dt_s: float,
              tau_s: float, start: bool = True, tol_m: float = BLEND_DONE_M) -> PositionBlend | None:
    """The blend after the aided position moved by ``-jump_n`` at ``t`` (north, east [m]; module doc).

    ``jump_n`` is the output just before minus the aided position just after, with the
    running blend's offset left out. While the running blend is beyond ``sigma_h`` every
    step joins it; otherwise a step beyond ``sigma_h`` starts (or joins) one if ``start``
    (back from coasting), and any other step is taken as it is (the blend decays on).
    Joining, the offset and its rate carry on and ``w`` only ever slows down. ``w = 1 /
    tau_s``, lowered so that the peak speed ``w |x| / e`` moves the output at most
    ``sigma_h`` per ``output_dt_s``.
    """
    x, v = (a[0] for a in blend.at(np.array([t]))) if blend is not None else (np.zeros(2), np.zeros(2))
    if not (math.hypot(x[0], x[1]) > sigma_h or (start and math.hypot(jump_n[0], jump_n[1]) > sigma_h)):
        return blend
    x = x + np.asarray(jump_n, dtype=float)
    omega = min(1.0 / tau_s, E * sigma_h / (max(math.hypot(x[0], x[1]), sigma_h) * output_dt_s))
    new = PositionBlend(t, x, v, omega if blend is None else min(omega, blend.omega))
    return None if new.done(t, tol_m) else new


@dataclass
class BlendEpisode:
    """One convergence onto the aided position: when, from how far, against which sigma, how long."""

    t_start: float
    offset_m: float             # horizontal offset at the start [m]
    sigma_m: float              # the fix's horizontal 1-sigma [m]
    t_within_sigma: float = math.nan    # first output epoch within sigma_m of the aided position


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
                 dr_limit_s: float = 600.0, dr_sigma_growth_m_s: float = 0.2,
                 blend_tau_s: float = 1.0, dr_accel_sigma_mps2: float = 0.0) -> None:
        self.lever = np.asarray(lever_imu_to_antenna_b, dtype=float)
        self.gnss_timeout_s = gnss_timeout_s
        self.dr_limit_s = dr_limit_s
        self.dr_growth = dr_sigma_growth_m_s
        self.dr_accel_sigma = dr_accel_sigma_mps2     # the processor keeps it current (MRU tilt sigma)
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
        self.blend_tau_s = blend_tau_s
        self.blend: PositionBlend | None = None
        self.blends: deque[BlendEpisode] = deque(maxlen=16)      # the latest, for health and benchmarks
        self.sigma_gnss = math.nan          # horizontal 1-sigma of the latest fix with one [m]
        self.output_dt_s = 0.005            # the output interval (IMU epochs), measured
        self._t_out = math.nan              # the last output epoch made
        self._output_valid = False          # the last output had a position
        self._snap_next = False             # no position was out at the last fix: take the next as it is
        self._coasting = False              # the anchor is dead reckoning or an estimate without fixes
        self.inertial = InertialIncrements()
        self._ref: tuple[float, Sums] | None = None      # the anchor's epoch and sums (a smoother estimate)
        self._ref_last: tuple[float, Offsets] | None = None   # the latest offsets within the horizon
        self._radii_at = (math.nan, math.nan, math.nan)    # (lat, R_M, R_N) of the anchor (_anchor_radii)

    # ---------------------------------------------------------------- measurements
    def set_state(self, t: float, lat: float, lon: float, h: float, vel_n: Array, sigma_h: float,
                  gnss_age_s: float = 0.0) -> None:
        """Position and velocity at the IMU from an estimator (the GNSS smoother); GNSS fixes
        then only keep the quality and age bookkeeping. ``gnss_age_s``: time since the
        estimator last took a fix (beyond ``gnss_timeout_s`` it is coasting)."""
        if math.isfinite(sigma_h):
            self.sigma_fix = sigma_h
        coasting = gnss_age_s > self.gnss_timeout_s
        sums = self.inertial.at(t)
        self._move_anchor((t, lat, lon, h), np.asarray(vel_n, dtype=float), self._coasting and not coasting,
                          None if sums is None else (t, sums))
        self._coasting = coasting
        self.vel_known = True
        self.t_vel = t
        self.t_external = t

    def add_fix(self, fix: GnssFix, C_nb: Array | None) -> None:
        if not (math.isfinite(fix.lat) and math.isfinite(fix.lon) and math.isfinite(fix.h)) or fix.quality == 0:
            return
        if not self._output_valid:
            self._snap_next = True          # no position out before this fix: nothing to blend from
        after_gap = fix.t - self.t_fix > self.gnss_timeout_s
        sig = math.hypot(fix.sigma_n, fix.sigma_e)
        if math.isfinite(sig):
            self.sigma_gnss = sig           # the first fix after a gap has no GST yet: the last one stands
        self.t_fix, self.quality_fix = fix.t, fix.quality
        self.nsat, self.hdop = fix.nsat, fix.hdop
        if math.isfinite(fix.geoid_sep):
            self.geoid_sep_m = fix.geoid_sep
        if fix.t - self.t_external < self.gnss_timeout_s:
            return
        offset_n = C_nb @ self.lever if C_nb is not None else np.zeros(3)
        rm, rn = earth.radii(fix.lat)
        lat = fix.lat - offset_n[0] / (rm + fix.h)
        lon = fix.lon - offset_n[1] / ((rn + fix.h) * math.cos(fix.lat))
        self.sigma_fix = sig if math.isfinite(sig) else math.nan
        self._move_anchor((fix.t, lat, lon, fix.h + offset_n[2]), self.vel_n, after_gap)
        self._coasting = False

    def _move_anchor(self, anchor: tuple[float, float, float, float], vel_n: Array,
                     back_from_coasting: bool, ref: tuple[float, Sums] | None = None) -> None:
        """Re-anchor (``ref``: its acceleration sums); back from coasting, a step beyond the
        fix's sigma starts a blend (any joins one).

        The step is measured at the last output made (the anchor may be older: the smoother
        answers after the segment that made its state)."""
        t_ref = max(anchor[0], self._t_out) if math.isfinite(self._t_out) else anchor[0]
        if self.anchor is None or self._snap_next or not self._output_valid:
            self._end_blend(t_ref)
            self._snap_next = False
        elif self.blend is not None or back_from_coasting:
            old = _shifted(self.anchor, _advance(self.anchor, self.vel_n, t_ref), self._offsets([t_ref])[0])
            new = _shifted(anchor, _advance(anchor, vel_n, t_ref),
                           _offsets_from(ref, None, [t_ref], self.inertial)[0][0])
            rm, rn = (float(r) for r in earth.radii(new[0]))
            jump = np.array([(old[0] - new[0]) * (rm + new[2]), (old[1] - new[1]) * (rn + new[2]) * math.cos(new[0])])
            before, sigma = self.blend, self._blend_sigma()
            self.blend = fold_jump(before, t_ref, jump, sigma, self.output_dt_s, self.blend_tau_s,
                                   start=back_from_coasting)
            if self.blend is None and before is not None:
                self._end_blend(t_ref)
            elif self.blend is not None and self.blend is not before:          # started, or joined
                x_h = float(np.hypot(*self.blend.x0_n))
                if x_h > sigma and (not self.blends or math.isfinite(self.blends[-1].t_within_sigma)):
                    self.blends.append(BlendEpisode(t_ref, x_h, sigma))
        self.anchor = anchor
        self.vel_n = vel_n
        self._ref, self._ref_last = ref, None

    def _blend_sigma(self) -> float:
        """The fix's horizontal 1-sigma, else the estimator's, else 1 m (GGA without GST)."""
        for s in (self.sigma_gnss, self.sigma_fix):
            if math.isfinite(s) and s > 0.0:
                return s
        return 1.0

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
        self._ref = self._ref_last = None      # a velocity of its own: no increments on it
        self.vel_n = vel
        self.vel_known = True
        self.t_vel = t
        self._velocity_from_gnss = from_gnss

    def _reanchor(self, t: float) -> None:
        if self.anchor is None:
            return
        lat, lon, h = _shifted(self.anchor, _advance(self.anchor, self.vel_n, t), self._offsets([t])[0])
        self.anchor = (t, float(lat), float(lon), float(h))

    def add_acceleration(self, t: Array, f_n: Array, a_down: Array) -> None:
        """The MRU's navigation-frame specific force ``f_n`` and ``a_down = f_d + g`` at ``t``."""
        self.inertial.add(t, f_n, a_down)

    def _offsets(self, t: list[float]) -> list[Offsets]:
        """Velocity and position offsets at ``t`` from the acceleration since the anchor's epoch."""
        rows, self._ref_last = _offsets_from(self._ref, self._ref_last, t, self.inertial)
        return rows

    def _offsets_array(self, t: Array, t_l: list[float]) -> Array:
        """:meth:`_offsets` as (6, N): at once when ``t`` are the epochs the increments were given last
        and all lie within the horizon (the same operations as :func:`_offsets_from`), else through it."""
        t_e, s_e = self._ref  # type: ignore[misc]
        sums = self.inertial.block_sums(t_l)
        if sums is None or not t_l[-1] - t_e <= INERTIAL_HORIZON_S:
            return np.array(self._offsets(t_l), dtype=float).T
        v0, p0 = np.array(s_e[:3])[:, None], np.array(s_e[3:])[:, None]
        o = np.empty((6, t.size))
        np.subtract(sums[:3], v0, out=o[:3])
        np.subtract(sums[3:] - p0, v0 * (t - t_e), out=o[3:])
        self._ref_last = (t_l[-1], tuple(o[:, -1].tolist()))  # type: ignore[assignment]
        return o

    # ---------------------------------------------------------------- outputs
    def _anchor_radii(self, lat0: float) -> tuple[float, float]:
        """``earth.radii`` at the anchor's latitude (R_M, R_N), computed once per anchor."""
        if self._radii_at[0] != lat0:
            self._radii_at = (lat0, *(float(r) for r in earth.radii(lat0)))
        return self._radii_at[1], self._radii_at[2]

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
            self._output_valid = self._output_valid and n == 0
            return NavBlock(nan, nan.copy(), nan.copy(), np.full((n, 3), math.nan), np.zeros(n, int), nan.copy())
        age = t[-1] - max(self.t_fix, self.t_external)
        if age > self.gnss_timeout_s:
            v_dr = self.dead_reckoning_velocity(heading_now)
            if v_dr is not None and np.any(v_dr != self.vel_n):
                self._set_velocity(float(t[0]), v_dr, from_gnss=False)
        t_l = t.tolist()
        if n <= SMALL_BLOCK:
            nb = self._propagate_small(t_l, self._offsets(t_l) if self._ref is not None else None)
        else:
            nb = self._propagate_arrays(t, self._offsets_array(t, t_l) if self._ref is not None else None)
        self._output_valid = bool(nb.quality[-1] != QUALITY_NONE)
        dt = float(t[0]) - self._t_out
        if 0.0 < dt < 0.1:
            self.output_dt_s = dt
        self._t_out = float(t[-1])
        if self.blend is not None:
            self._apply_blend(self.blend, t, nb)
        return nb

    def _apply_blend(self, blend: PositionBlend, t: Array, nb: NavBlock) -> None:
        """Add the blend's offset to the block's positions (in place) and its size to the sigma."""
        if not self._output_valid:
            self.blend = None                 # the position is gone: nothing left to converge
            return
        x, _ = blend.at(t)
        _, lat0, _, h0 = self.anchor  # type: ignore[misc]
        rm, rn = earth.radii(lat0)
        nb.lat += x[:, 0] / (rm + h0)
        nb.lon += x[:, 1] / ((rn + h0) * math.cos(lat0))
        x_h = np.hypot(x[:, 0], x[:, 1])
        nb.sigma_h = np.hypot(nb.sigma_h, x_h)
        ep = self.blends[-1] if self.blends else None
        if ep is not None and math.isnan(ep.t_within_sigma) and np.any(x_h <= ep.sigma_m):
            ep.t_within_sigma = float(t[int(np.argmax(x_h <= ep.sigma_m))])
        if blend.done(float(t[-1]), BLEND_DONE_M):
            self._end_blend(float(t[-1]))

    def _end_blend(self, t: float) -> None:
        self.blend = None
        if self.blends and math.isnan(self.blends[-1].t_within_sigma):
            self.blends[-1].t_within_sigma = t

    def _propagate_arrays(self, t: Array, offs: Array | None) -> NavBlock:
        """:meth:`propagate` on arrays (blocks longer than ``SMALL_BLOCK``), before any blend; ``offs`` (6, N).

        :func:`_advance` and :func:`_shifted` on the anchor's radii, kept (the same values)."""
        n = t.size
        t0, lat0, lon0, h0 = self.anchor  # type: ignore[misc]
        rm, rn = self._anchor_radii(lat0)
        dt = t - t0
        v = self.vel_n
        lat = lat0 + v[0] * dt / (rm + h0)
        lon = lon0 + v[1] * dt / ((rn + h0) * math.cos(lat0))
        h = h0 - v[2] * dt
        ages = t - self.t_fix
        if self.quality_fix != QUALITY_NONE and ages.max() <= self.gnss_timeout_s:    # every epoch: the fix's
            quality, sigma, bad = np.full(n, self.quality_fix, dtype=int), np.full(n, self.sigma_fix), None
        else:
            quality = np.where(ages <= self.gnss_timeout_s, self.quality_fix,
                               np.where(ages <= self.gnss_timeout_s + self.dr_limit_s, QUALITY_DR, QUALITY_NONE))
            sigma = np.where(ages <= self.gnss_timeout_s, self.sigma_fix,
                             self._dr_sigma(self.sigma_fix if math.isfinite(self.sigma_fix) else 0.0,
                                            np.maximum(ages, 0.0)))
            bad = quality == QUALITY_NONE
        vel = np.empty((n, 3))
        if self.vel_known:
            vel[:] = v
        else:
            vel.fill(math.nan)
        if offs is not None:
            lat = lat + offs[3] / (rm + h0)
            lon = lon + offs[4] / ((rn + h0) * math.cos(lat0))
            h = h - offs[5]
            vel += offs[:3].T
        if bad is not None and bad.any():
            lat, lon, h = (np.where(bad, math.nan, x) for x in (lat, lon, h))
            vel[bad] = math.nan
            sigma = np.where(bad, math.nan, sigma)
        return NavBlock(lat, lon, h, vel, quality.astype(int), sigma)

    def _dr_sigma(self, sigma0: float, tau: Any) -> Any:
        """Horizontal 1-sigma ``tau`` seconds after the last fix, dead reckoning [m]: the last
        estimate's, a velocity error growing linearly (``dr_sigma_growth_m_s``) and an acceleration
        error growing with the square (``dr_accel_sigma_mps2``: the accelerometer bias and the tilt,
        g times its sigma; a car's 20 mg MEMS bias is 60 m after 25 s, which a linear growth put at
        5 m)."""
        linear = np.hypot(sigma0, self.dr_growth * tau)
        if not self.dr_accel_sigma > 0.0:
            return linear                      # (no zero times an infinite age: no fix yet)
        return np.hypot(linear, 0.5 * self.dr_accel_sigma * tau * tau)

    def _propagate_small(self, t: list[float], offs: list[Offsets] | None) -> NavBlock:
        """:meth:`propagate` after the dead-reckoning switch, epoch by epoch: the same arithmetic on floats."""
        t0, lat0, lon0, h0 = self.anchor  # type: ignore[misc]
        rm, rn = self._anchor_radii(lat0)
        v0, v1, v2 = self.vel_n.tolist()
        vel = (v0, v1, v2) if self.vel_known else (math.nan,) * 3
        sig0 = self.sigma_fix if math.isfinite(self.sigma_fix) else 0.0
        rows = []
        for i, ti in enumerate(t):
            dt, age = ti - t0, ti - self.t_fix
            if age <= self.gnss_timeout_s:
                q, sigma = self.quality_fix, self.sigma_fix
            elif age <= self.gnss_timeout_s + self.dr_limit_s:
                q, sigma = QUALITY_DR, float(self._dr_sigma(sig0, max(age, 0.0)))
            else:
                rows.append((math.nan,) * 7 + (QUALITY_NONE,))
                continue
            if offs is None:
                rows.append((lat0 + v0 * dt / (rm + h0), lon0 + v1 * dt / ((rn + h0) * math.cos(lat0)),
                             h0 - v2 * dt, *vel, sigma, q))
                continue
            dvn, dve, dvd, dpn, dpe, dpd = offs[i]
            rows.append((lat0 + v0 * dt / (rm + h0) + dpn / (rm + h0),
                         lon0 + v1 * dt / ((rn + h0) * math.cos(lat0)) + dpe / ((rn + h0) * math.cos(lat0)),
                         h0 - v2 * dt - dpd, vel[0] + dvn, vel[1] + dve, vel[2] + dvd, sigma, q))
        a = np.array(rows, dtype=float).reshape(-1, 8)
        return NavBlock(a[:, 0], a[:, 1], a[:, 2], a[:, 3:6], a[:, 7].astype(int), a[:, 6])


def _advance(anchor: tuple[float, float, float, float], vel_n: Array, t: Any) -> tuple[Any, Any, Any]:
    """Latitude, longitude, height at ``t`` (float or (N,)) from ``anchor`` at constant ``vel_n``."""
    t0, lat0, lon0, h0 = anchor
    dt = t - t0
    rm, rn = earth.radii(lat0)
    lat = lat0 + vel_n[0] * dt / (rm + h0)
    lon = lon0 + vel_n[1] * dt / ((rn + h0) * math.cos(lat0))
    return lat, lon, h0 - vel_n[2] * dt


def _shifted(anchor: tuple[float, float, float, float], pos: tuple[Any, Any, Any],
             offs: tuple[Any, ...]) -> tuple[Any, Any, Any]:
    """``pos`` (from :func:`_advance` on ``anchor``) moved by the offsets' north, east, down metres."""
    _, lat0, _, h0 = anchor
    rm, rn = (float(r) for r in earth.radii(lat0))
    lat, lon, h = pos
    return (lat + offs[3] / (rm + h0), lon + offs[4] / ((rn + h0) * math.cos(lat0)), h - offs[5])


def _offsets_from(ref: tuple[float, Sums] | None, last: tuple[float, Offsets] | None, t: list[float],
                  inertial: InertialIncrements) -> tuple[list[Offsets], tuple[float, Offsets] | None]:
    """Offsets at ``t`` from the sums at ``ref``'s epoch (zero without one), and the latest within the horizon.

    Beyond ``INERTIAL_HORIZON_S``, or where the sums were restarted, the velocity offset
    is held at the latest one within the horizon and the position offset goes on with it.
    """
    if ref is None:
        return [_ZERO] * len(t), last
    t_e, (vn0, ve0, vd0, pn0, pe0, pd0) = ref
    rows: list[Offsets] = []
    for ti in t:
        s = inertial.at(ti) if ti - t_e <= INERTIAL_HORIZON_S else None
        if s is not None:
            d = ti - t_e
            row = (s[0] - vn0, s[1] - ve0, s[2] - vd0, s[3] - pn0 - vn0 * d, s[4] - pe0 - ve0 * d, s[5] - pd0 - vd0 * d)
            last = (ti, row)
        elif last is not None:
            t_h, (dvn, dve, dvd, dpn, dpe, dpd) = last
            d = ti - t_h
            row = (dvn, dve, dvd, dpn + dvn * d, dpe + dve * d, dpd + dvd * d)
        else:
            row = _ZERO
        rows.append(row)
    return rows, last
