"""GNSS/INS fixed-lag smoother on gtsam: the Seapath extension of the seed paper.

Problem: the MRU's gravity erection cannot tell a tilt from a long manoeuvre
acceleration (section 7(b)), and MEMS gyros cannot find north. The paper's last
paragraph proposes GNSS position and velocity combined with the MRU's
navigation-frame acceleration, "the estimated vehicle acceleration bias will now
represent the attitude error in the MRU". This module is that estimator as a
factor graph: states at GNSS epochs, IMU preintegration between them, GNSS
position and velocity at the antenna through the lever arm (itself a variable,
estimated online: a missing or wrong one must not pass silently), external
heading, robust noise, in an ``IncrementalFixedLagSmoother``. Its cumulative
counts (accepted and rejected measurements, their normalised innovations,
restarts, the lever arm's verdict) travel with each estimate to
:mod:`seapath.fusion.integrity`. Its attitude, gyro and
accelerometer bias estimates are fed back to the MRU core by the processor.

Frame: ``n0`` is Earth-fixed Cartesian with NED axes at the first fix (the
antenna's). It does not rotate with the vessel's position, so each state
interval gets the plumb-line gravity of its own position expressed in ``n0``
(6 km of travel would otherwise tilt gravity by 0.05 deg, more than the
roll/pitch budget). Earth rate enters as the Coriolis term of the
preintegration; attitude is returned in the local NED frame of the state's
position: ``C_nb = C_n,n0 C_n0,b``.

Inputs (push): ``add_imu`` with the MRU's a-priori compensated increments (body
frame, before run-time bias correction), ``add_fix``, ``add_velocity``,
``add_heading``. A state is made at each GNSS epoch (or after
``max_state_interval_s`` without GNSS, so outages coast on the IMU and the last
bias estimates), at the last IMU sample at or before the epoch; measurements
are moved to that instant with the velocity (at most one IMU interval). Up to
``states_per_update`` states go into one update (``smoother_window``), whose
estimate of the latest is returned.
Outliers: each fix, velocity and heading is gated on its normalised innovation
against the IMU prediction and rejected (counted) beyond ``gate_sigma``; what
passes goes in with a Huber kernel. Pitfalls of gtsam 4.3 from Python that this
code avoids are cited as P1-P14: docs/ARCHITECTURE.md, "gtsam 4.3 from Python".
"""
from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, L, V, X
from numpy.typing import NDArray

from . import DEG, earth
from .gnss_factors import heading_factor, position_lever_factor, velocity_factor, velocity_lever_factor
from .earth import C_ne_point, ecef_to_lla_point, gravity_point, lla_to_ecef_point
from .smoother_terms import RateHistory, first_true, hull_lowpass_at_zero, line_at_zero, rate_over_ground_b, rotation_compensated
from .smoother_types import SmootherConfig, SmootherEstimate
from .smoother_window import WindowPolicy
from .types import GnssFix, GnssVelocity, Heading

Array = NDArray[np.float64]
UPDATE_TIMES_KEPT = 20000      # update durations kept for the percentiles (a day at 5 Hz would be 432 000)
RATES_KEPT = 400               # IMU rates kept for the lever-arm rate fit (2 s at 200 Hz)
MODELS_KEPT = 256              # robust noise models kept for reuse (sigmas repeat: defaults, floors)


def _nis(innov: list[float], sig: list[float], s2_pred: float) -> float:
    """Normalised innovation squared, ``sum(innov^2 / (sig^2 + s_pred^2))`` in that order, on floats."""
    return sum([e * e / (s * s + s2_pred) for e, s in zip(innov, sig)])


@dataclass
class _Epoch:
    t: float
    fix: GnssFix | None = None
    vel: GnssVelocity | None = None
    headings: list[Heading] = field(default_factory=list)


class GnssSmoother:
    """Push-based fixed-lag smoother; see the module docstring."""

    def __init__(self, cfg: SmootherConfig) -> None:
        self.cfg = cfg
        self.lever_configured = np.asarray(cfg.lever_imu_to_antenna_b, dtype=float)
        # (0, 0, 0) is taken as "not configured": an antenna exactly at the IMU does not exist
        self.lever_given = bool(np.any(self.lever_configured != 0.0))
        self.lever = self.lever_configured.copy()     # the best knowledge: configured, then estimated
        s_l = cfg.lever_prior_sigma_m if self.lever_given else cfg.lever_unknown_sigma_m
        self.lever_sigma = np.full(3, s_l if cfg.estimate_lever else 0.0)
        self._lever_prior = (self.lever.copy(), self.lever_sigma.copy())    # for the first state and restarts
        self._lever_prior0 = self._lever_prior
        self.keys_per_state = 4 if cfg.estimate_lever else 3                  # X, V, B (and L)
        self.origin: tuple[float, float, float] | None = None
        self.k = -1
        self.t_state = -math.inf
        self.t_imu = -math.inf
        self.w_b = np.zeros(3)
        self._rates = RateHistory(RATES_KEPT)       # (mid-interval time, rate) of the latest samples
        self._w_ie_n0 = np.zeros(3)                  # Earth rate in n0 (set at the first fix)
        self.pim: gtsam.PreintegratedImuMeasurements | None = None
        self.bias = gtsam.imuBias.ConstantBias()
        self.nav: gtsam.NavState | None = None
        self.pending: _Epoch | None = None
        self.times: dict[int, float] = {}
        self.update_ms: deque[float] = deque(maxlen=UPDATE_TIMES_KEPT)   # the latest, for the percentiles
        self.n_updates = 0
        self.max_update_ms = 0.0
        self.last_fix_t = -math.inf
        self.counters = {"fixes": 0, "fixes_rejected": 0, "velocities": 0, "velocities_rejected": 0,
                         "headings": 0, "headings_rejected": 0, "states": 0, "coast_states": 0,
                         "smoother_errors": 0, "nis_fixes": 0.0, "dof_fixes": 0, "nis_velocities": 0.0,
                         "dof_velocities": 0, "nis_headings": 0.0, "dof_headings": 0, "restarts": 0}
        self.last_restart = ""                       # why the latest restart happened
        # (C_nb, sigma tilt, sigma heading, its time): see set_initial_attitude
        self._initial_attitude: tuple[Array, float, float, float] | None = None
        self.life_states = 0                         # states since the latest (re)start: the warm-up counts these
        self._t_life0 = math.nan                     # the first state's time since the latest (re)start
        self.att_sigma = math.pi                     # the attitude's largest 1-sigma now [rad] (gates: lever terms)
        self.vel_sigma = cfg.prior_velocity_mps      # the velocity's largest 1-sigma now [m/s] (velocity gate)
        self._smoother = self._new_smoother()
        self._lagged: SmootherEstimate | None = None
        self.last_error = ""
        self._last_fix_epoch = -math.inf
        self.window = WindowPolicy(cfg)              # key stamps and which states share an update
        self.rejected_in_row = 0
        self._tilt: tuple[float, Array, float] | None = None
        self._cov_cache: dict[bool, tuple[Array | None, Array | None]] = {}
        c = cfg                                      # constant parts of the noise models, made once
        self._bias_rw = np.r_[[c.accel_bias_rw_mps2_sqrt_s] * 3, [c.gyro_bias_rw_rad_s_sqrt_s] * 3]
        self._gyro_cov = np.eye(3) * c.gyro_noise_rad_sqrt_s**2
        self._accel_cov = np.eye(3) * c.accel_noise_mps_sqrt_s**2
        self._integration_cov = np.eye(3) * c.integration_sigma**2
        self._huber = gtsam.noiseModel.mEstimator.Huber.Create(c.huber_k)
        self._models: dict[tuple[float, ...], gtsam.noiseModel.Base] = {}     # see _robust
        self._r0_e = np.zeros(3)                     # the origin in ECEF, and C_ne there (set with it)
        self._C_ne0 = np.eye(3)
        self._C_n0_n_est = np.eye(3)                 # C_n0,n at the latest online estimate, set by _estimate
        self._held: tuple[gtsam.NonlinearFactorGraph, gtsam.Values, dict] | None = None   # see WindowPolicy.hold
        self._lagged_slot = -1                       # j // lagged_every of the latest lagged estimate
        self._cov_slot = {False: -1, True: -1}       # j // covariance_every of the latest covariance
        self._vel_waiting: list[tuple] = []          # velocities waiting for the hull rate at their state (_hull_rate)

    # ------------------------------------------------------------------ set-up
    def _new_smoother(self) -> gtsam.IncrementalFixedLagSmoother:
        prm = gtsam.ISAM2Params()
        prm.findUnusedFactorSlots = True                 # P2
        prm.relinearizeSkip = 10
        # Relinearise where the factors are non-linear: the rotations (0.1 rad) and the bias (the
        # preintegration's first-order correction). Positions, velocities and the lever arm enter
        # linearly given the rotation (ImuFactor, t + R L, v + R (w x L)), so their linearisation
        # point may stay: a lever arm or position that moved by metres while it converged (a
        # lever arm not configured) relinearised every factor of the window (update 2 -> 10 ms).
        thresholds = gtsam.ISAM2ThresholdMap()
        for char, limits in (("x", [0.1] * 3 + [10.0] * 3), ("v", [1.0] * 3), ("b", [0.1] * 6), ("l", [1e6] * 3)):
            thresholds.insert((char, np.array(limits)))
        prm.setRelinearizeThreshold(thresholds)
        prm.enablePartialRelinearizationCheck = True
        prm.setFactorization("QR")                       # P1: Cholesky rejects the early, ill-conditioned system
        return gtsam.IncrementalFixedLagSmoother(self.cfg.lag_s, prm)

    def set_initial_attitude(self, C_nb: Array, sigma_tilt_rad: float, sigma_heading_rad: float,
                             t: float = math.nan) -> None:
        """Attitude prior for the first state and for restarts after a divergence (the MRU's
        attitude at sensor time ``t``; NaN: at the latest IMU sample given)."""
        self._initial_attitude = (np.asarray(C_nb, dtype=float), sigma_tilt_rad, sigma_heading_rad,
                                  float(t) if math.isfinite(t) else self.t_imu)

    def _initial_attitude_now(self) -> tuple[Array, float, float]:
        """The attitude prior carried from its time to the latest IMU sample with the gyro rates.

        It arrives about once a second and a restart may come at any time in between: in a
        seaway of 10 deg/s of roll rate an attitude 0.5 s old is 5 deg off, which the first
        fixes of a 40 m lever arm read as metres of position error (and reject)."""
        assert self._initial_attitude is not None
        C_nb, s_tilt, s_head, t0 = self._initial_attitude
        h = self._rates
        if math.isfinite(t0) and len(h) > 1 and t0 < self.t_imu:
            lo = int(h.t.searchsorted(t0, side="right"))
            if lo < len(h):
                if t0 < h.t[0] - 0.05:                           # older than the rates kept: cannot carry it
                    s_tilt, s_head = max(s_tilt, 5.0 * DEG), max(s_head, 5.0 * DEG)
                dt = np.diff(h.t[max(lo - 1, 0):])
                if dt.size < len(h) - lo:
                    dt = np.r_[dt[:1] if dt.size else [0.0], dt]
                R = gtsam.Rot3(C_nb)
                for phi in (h.w[lo:] - self.bias.gyroscope()) * dt[:, None]:
                    R = R.compose(gtsam.Rot3.Expmap(phi))
                C_nb = R.matrix()
        return C_nb, s_tilt, s_head

    @property
    def initialised(self) -> bool:
        return self.k >= 0

    def _params(self, lat: float, lon: float, h: float, C_n0_n: Array | None = None) -> gtsam.PreintegrationParams:
        """Preintegration at (lat, lon, h); ``C_n0_n`` there, when the caller has it."""
        C = self._C_n0_n(lat, lon) if C_n0_n is None else C_n0_n
        g_n0 = C[:, 2] * gravity_point(lat, h)                            # C_n0,n (0, 0, g)
        p = gtsam.PreintegrationParams(g_n0)
        p.setGyroscopeCovariance(self._gyro_cov)
        p.setAccelerometerCovariance(self._accel_cov)
        p.setIntegrationCovariance(self._integration_cov)
        p.setOmegaCoriolis(self._w_ie_n0)
        return p

    def _set_origin(self, lat: float, lon: float, h: float) -> None:
        """``n0`` at (lat, lon, h); its ECEF position and ``C_ne`` are kept for the conversions."""
        self.origin = (lat, lon, h)
        self._r0_e = earth.lla_to_ecef(lat, lon, h)
        self._C_ne0 = earth.C_ne(lat, lon)

    def _C_n0_n(self, lat: float, lon: float) -> Array:
        return self._C_ne0 @ C_ne_point(lat, lon).T

    def _to_n0(self, lat: float, lon: float, h: float) -> Array:
        """``earth.lla_to_ned`` about the origin (its ECEF position and ``C_ne`` kept)."""
        return (np.array(lla_to_ecef_point(lat, lon, h)) - self._r0_e) @ self._C_ne0.T

    def _to_lla(self, p_n0: Array) -> tuple[float, float, float]:
        """``earth.ned_to_lla`` about the origin (its ECEF position and ``C_ne`` kept)."""
        return ecef_to_lla_point(*(self._r0_e + np.asarray(p_n0, dtype=float) @ self._C_ne0).tolist())

    # ------------------------------------------------------------------ inputs
    def add_imu(self, t: Array, dtheta_b: Array, dv_b: Array) -> list[SmootherEstimate]:
        """Compensated increments (N, 3) over (t_prev, t]; returns the estimates made meanwhile."""
        out: list[SmootherEstimate] = []
        t_a = np.asarray(t, dtype=float)
        if t_a.size == 0:
            return out
        # per sample dt = t_i - t_imu (t_imu is the previous sample); the rates of the whole
        # block in two divisions, the same operations as row by row (rows with dt <= 0 unused)
        dts = np.empty(t_a.size)
        dts[0] = t_a[0] - self.t_imu
        np.subtract(t_a[1:], t_a[:-1], out=dts[1:])
        with np.errstate(divide="ignore", invalid="ignore"):
            w_all, f_all = dtheta_b / dts[:, None], rotation_compensated(dtheta_b, dv_b) / dts[:, None]
        t_l, n, i = t_a.tolist(), t_a.size, 0
        while i < n:
            k = self._next_state_sample(t_a, i)
            if k > i:                       # samples i..k-1 make no state: integrate them
                self._integrate(t_a, dts, w_all, f_all, i, k)
                self.t_imu = t_l[k - 1]
                i = k
            if i == n:
                break
            if self.initialised and not self.t_imu > self.t_state and (self.pending is None or not dts[i] <= self.cfg.max_imu_gap_s):
                # no usable sample since the latest state, and the next one is past the pending
                # epoch or max_state_interval_s after a gap over max_imu_gap_s (the IMU stopped,
                # or time jumped forward): preintegration cannot bridge it (without this the
                # loop made the same coasting state again forever). Start again at the next fix.
                self.counters["imu_gap_restarts"] = self.counters.get("imu_gap_restarts", 0) + 1
                self.last_error = f"IMU gap of {t_l[i] - self.t_imu:.3f} s after t={self.t_imu:.3f} s"
                self._restart(why=self.last_error)
                self.pending = None
                continue
            if self.pending is not None:    # sample i is past the pending epoch: its state first
                out.extend(self._close_epoch())
            else:                           # no GNSS for max_state_interval_s: a coasting state
                self.pending = _Epoch(self.t_imu)
        return out

    def _next_state_sample(self, t: Array, i: int) -> int:
        """The first sample from ``i`` on that must wait for a state (the pending epoch's, or a
        coasting one after ``max_state_interval_s``); ``t.size`` if none does."""
        if self.pending is not None:
            return i + first_true(t[i:] > self.pending.t)
        if self.initialised:
            return i + first_true(t[i:] - self.t_state > self.cfg.max_state_interval_s)
        return t.size

    def _integrate(self, t: Array, dts: Array, w_all: Array, f_all: Array, i: int, k: int) -> None:
        """Preintegrate samples ``i..k-1`` with a usable interval (0 < dt <= ``max_imu_gap_s``), and keep
        their rates. A longer interval lost the increments of the samples missing in it (the MRU
        core skips it as well, ``MruConfig.max_gap_s``). Before the first state only the rates
        are kept (the lever-arm velocity and the attitude prior need them)."""
        dt = dts[i:k]
        ok = (0.0 < dt) & (dt <= self.cfg.max_imu_gap_s)
        if ok.all():                                # views: the same rows as by index
            w_u, f_u, dt_u, t_u = w_all[i:k], f_all[i:k], dt, t[i:k]
        else:
            used = np.flatnonzero(ok) + i
            w_u, f_u, dt_u, t_u = w_all[used], f_all[used], dts[used], t[used]
        if self.pim is not None:
            integrate = self.pim.integrateMeasurement
            for f, w, d in zip(f_u, w_u, dt_u.tolist()):
                integrate(f, w, d)
        self._rates.add(t_u - 0.5 * dt_u, w_u)

    def _rate_at(self, t: float) -> Array:
        """Bias-corrected body rate at ``t`` from the samples up to ``t`` [rad/s] (3,): a straight line
        fitted to the interval-mean rates of the last 0.2 s (each centred half a sample before its
        time tag), evaluated at ``t``. Used where only the past is known (the yaw rate that moves a
        heading by a few milliseconds); the lever-arm velocity uses :meth:`_hull_rate`."""
        h = self._rates
        lo, hi = h.t.searchsorted((t - 0.2, t), side="right")            # t_min < t_k <= t
        tm, rates = (h.t[lo:hi], h.w[lo:hi]) if hi > lo else (h.t[-1:], h.w[-1:])
        if tm.size < 3:
            w = rates[-1] if tm.size else np.zeros(3)
        else:
            w = line_at_zero(tm - t, rates)
        return w - self.bias.gyroscope()

    def _hull_rate(self, t: float) -> Array:
        """Bias-corrected rate of the hull at ``t`` for the lever-arm velocity ``w x L`` [rad/s] (3,).

        The antenna moves with the hull; the gyro also senses the vibration of its mount
        (machinery, 10-50 Hz), which does not move the antenna: on a 14.5 m arm 0.03 deg of
        10 Hz vibration is 0.48 m/s of apparent antenna velocity, ten Doppler sigmas. The rates
        go through a symmetric low-pass of ``lever_rate_window_s`` (0.6 s) centred on ``t``
        (:func:`hull_lowpass_at_zero`): past 10 Hz it passes at most 0.01 %, a ship's motion
        below 1 Hz at 99.93 % or better, and it does not lag. (The Hann mean of 0.38 s used
        before passed a 5 s roll at 99.6 %: the lever-arm estimate took that up as 0.4 % of
        extra length, a false disagreement on a 40 m mast; the straight line through the last
        0.2 s before that kept half of a 10 Hz vibration.)
        Needs the samples up to ``t + lever_rate_window_s / 2``: the velocity factor of a state
        waits for them (:meth:`_flush_velocities`).
        """
        h = self._rates
        hw = 0.5 * self.cfg.lever_rate_window_s
        lo, hi = h.t.searchsorted((t - hw, t + hw), side="right")
        if hi > lo:
            w = hull_lowpass_at_zero(h.t[lo:hi] - t, h.w[lo:hi], hw)
        else:
            w = h.w[-1] if len(h) else np.zeros(3)
        return w - self.bias.gyroscope()

    def _flush_velocities(self, graph: gtsam.NonlinearFactorGraph) -> None:
        """Velocity factors of earlier states whose hull-rate window the IMU has passed."""
        if not self._vel_waiting:
            return
        t_ready = self.t_imu - 0.5 * self.cfg.lever_rate_window_s + 1e-6
        keep = []
        for item in self._vel_waiting:
            j, t_j, ep, pred_v, R, C = item
            if t_j <= t_ready:
                w_b = rate_over_ground_b(self._hull_rate(t_j), R, self._w_ie_n0)
                self._add_velocity_factor(graph, ep, j, pred_v, R, w_b, t_j, C)
            else:
                keep.append(item)
        self._vel_waiting = keep

    def _epoch(self, t: float) -> _Epoch:
        if self.pending is None or abs(self.pending.t - t) > 2e-3:
            if self.pending is not None:
                self._close_epoch()
            self.pending = _Epoch(t)
        return self.pending

    def add_fix(self, fix: GnssFix) -> None:
        if math.isfinite(fix.lat) and math.isfinite(fix.h) and fix.quality != 0:
            self._epoch(fix.t).fix = fix

    def add_velocity(self, v: GnssVelocity) -> None:
        if math.isfinite(v.vel_n[0]) and math.isfinite(v.vel_n[1]):
            self._epoch(v.t).vel = v

    def add_tilt(self, t: float, C_nb: Array, sigma_rad: float) -> None:
        """The MRU's gravity-erected attitude: a roll/pitch measurement for states that coast.

        Without GNSS the graph has only IMU factors and its tilt would drift with the
        gyro errors; the MRU's direction of gravity (eq. 9, averaged over minutes) stays
        bounded, so coasting states get it as an ``AttitudeFactorPose3``.
        """
        if np.all(np.isfinite(C_nb)) and math.isfinite(sigma_rad):
            self._tilt = (t, np.asarray(C_nb, dtype=float), max(sigma_rad, self.cfg.coast_tilt_sigma_floor_rad))

    def add_heading(self, m: Heading) -> None:
        if not math.isfinite(m.heading):
            return
        if self.pending is not None and abs(m.t - self.pending.t) < 0.5 / max(1.0, 1.0):
            self.pending.headings.append(m)
        elif self.initialised:
            self._epoch(m.t).headings.append(m)

    # ------------------------------------------------------------------ states
    def _close_epoch(self) -> list[SmootherEstimate]:
        ep, self.pending = self.pending, None
        if ep is None:
            return []
        if not self.initialised:
            return self._initialise(ep)
        return self._add_state(ep)

    def _initialise(self, ep: _Epoch) -> list[SmootherEstimate]:
        if ep.fix is None or self._initial_attitude is None:
            return []
        fix = ep.fix
        self._set_origin(fix.lat, fix.lon, fix.h)
        self._w_ie_n0 = earth.earth_rate_n(fix.lat)
        if not len(self._rates):
            return []                                   # no IMU yet: nothing to predict with, no lever-arm rate
        C_nb, s_tilt, s_head = self._initial_attitude_now()
        C_n0b = self._C_n0_n(fix.lat, fix.lon) @ C_nb
        p_imu = self._to_n0(fix.lat, fix.lon, fix.h) - C_n0b @ self.lever
        v0 = np.zeros(3) if ep.vel is None else np.array(ep.vel.vel_n, dtype=float)
        v0 = np.where(np.isfinite(v0), v0, 0.0)
        if ep.vel is not None:
            # the fix's velocity is the antenna's: the IMU's lacks the lever-arm velocity w x L, metres
            # per second on a tall mast in a seaway (3 m/s at 0.1 rad/s pitch rate on 40 m)
            w_b = rate_over_ground_b(self._rate_at(self.t_imu), C_n0b, self._w_ie_n0)
            v0 = v0 - C_n0b @ np.cross(w_b, self.lever)
        pose = gtsam.Pose3(gtsam.Rot3(C_n0b), p_imu)
        sig_p = self._pos_sigma(fix)
        c = self.cfg
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        rot_sig = np.array([s_tilt, s_tilt, min(s_head, 3.0)])
        self.att_sigma = float(np.max(rot_sig))
        self.vel_sigma = c.prior_velocity_mps
        # pose prior: rotation sigmas about body axes approximate nav axes for the tilt part (P6)
        sig_t = np.sqrt((sig_p * 3) ** 2 + float(np.max(self.lever_sigma)) ** 2)   # the IMU: antenna minus lever
        graph.add(gtsam.PriorFactorPose3(X(0), pose, gtsam.noiseModel.Diagonal.Sigmas(np.r_[rot_sig, sig_t])))
        graph.add(gtsam.PriorFactorVector(V(0), v0, gtsam.noiseModel.Isotropic.Sigma(3, c.prior_velocity_mps)))
        graph.add(gtsam.PriorFactorConstantBias(B(0), gtsam.imuBias.ConstantBias(), gtsam.noiseModel.Diagonal.Sigmas(
            np.r_[[c.prior_accel_bias_mps2] * 3, [c.prior_gyro_bias_rad_s] * 3])))
        values.insert(X(0), pose)
        values.insert(V(0), v0)
        values.insert(B(0), gtsam.imuBias.ConstantBias())
        if c.estimate_lever:
            mean, sig = self._lever_prior
            graph.add(gtsam.PriorFactorPoint3(L(0), gtsam.Point3(*mean), gtsam.noiseModel.Diagonal.Sigmas(sig)))
            values.insert(L(0), gtsam.Point3(*mean))
        self.k = 0
        self.t_state = self.t_imu if self.t_imu > -math.inf else ep.t
        self.times[0] = self.t_state
        self._t_life0 = self.t_state                 # the lever prior's time (its random walk since)
        s0 = self.window.stamp(self.t_state)
        stamps = {X(0): s0, V(0): s0, B(0): s0}
        if c.estimate_lever:
            stamps[L(0)] = s0
        self._update(graph, values, stamps)
        self.nav = gtsam.NavState(pose.rotation(), pose.translation(), v0)
        self.pim = gtsam.PreintegratedImuMeasurements(self._params(fix.lat, fix.lon, fix.h), self.bias)
        self.last_fix_t = ep.t
        self.counters["fixes"] += 1
        return [self._estimate(0)]

    def _add_state(self, ep: _Epoch) -> list[SmootherEstimate]:
        i, j = self.k, self.k + 1
        t_j = self.t_imu
        dt_ij = t_j - self.t_state
        if dt_ij <= 0.0 or self.pim is None:
            return []
        if self._held is None:
            graph, values, stamps = gtsam.NonlinearFactorGraph(), gtsam.Values(), {}
        else:                                           # the states waiting for an update, and this one
            graph, values, stamps = self._held
        graph.add(gtsam.ImuFactor(X(i), V(i), X(j), V(j), B(i), self.pim))
        graph.add(gtsam.BetweenFactorConstantBias(B(i), B(j), gtsam.imuBias.ConstantBias(),
                                                  gtsam.noiseModel.Diagonal.Sigmas(math.sqrt(dt_ij) * self._bias_rw)))
        pred = self.pim.predict(self.nav, self.bias)
        pose_j = pred.pose()
        # by keyword, pybind's search of insert's 46 overloads is shorter (the bias is the 44th: 24 -> 13 us)
        values.insert(X(j), pose3=pose_j)
        values.insert(V(j), pred.velocity())
        values.insert(B(j), constant_bias=self.bias)
        if self.cfg.estimate_lever:
            # the lever arm at every state, chained like the bias (a constant with a tiny random walk):
            # one variable shared by all factors would couple every state of the window (update 0.5 -> 10 ms)
            graph.add(gtsam.BetweenFactorPoint3(L(i), L(j), gtsam.Point3(0.0, 0.0, 0.0),
                                                gtsam.noiseModel.Isotropic.Sigma(3, math.sqrt(dt_ij) *
                                                                                 self.cfg.lever_rw_m_sqrt_s)))
            values.insert(L(j), gtsam.Point3(*self.lever))
        R = pose_j.rotation().matrix()
        self.w_b = self._rate_at(t_j)
        lat, lon, h = self._to_lla(pose_j.translation())
        C_n0_n = self._C_n0_n(lat, lon)                      # once per state: geodetic conversions cost
        self._add_fix_factor(graph, ep, j, pred, R, t_j)
        self._flush_velocities(graph)                        # earlier states' velocities, now their rate is known
        if ep.vel is not None:                               # this one's waits for the IMU past t_j (_hull_rate)
            self._vel_waiting.append((j, t_j, ep, np.asarray(pred.velocity()), R, C_n0_n))
        self._add_heading_factors(graph, ep, j, R, t_j, C_n0_n)
        if t_j - self.last_fix_t > 2.0:
            self.counters["coast_states"] += 1
            self.window.last_coast_t = t_j
            if self.cfg.coast_tilt_factor:
                self._add_tilt_factor(graph, j, pred, t_j)
        s_j = self.window.stamp(t_j)
        stamps[X(j)] = stamps[V(j)] = stamps[B(j)] = s_j
        if self.cfg.estimate_lever:
            stamps[L(j)] = s_j
        if self.rejected_in_row >= self.cfg.max_rejected_fixes:
            self.counters["divergence_restarts"] = self.counters.get("divergence_restarts", 0) + 1
            self._restart(keep_attitude=False, why=f"{self.rejected_in_row} fixes rejected in a row (diverged)")
            return []
        self.k, self.t_state = j, t_j
        self.times[j] = t_j
        self.counters["states"] += 1
        self.life_states += 1
        self._held = None
        if self.window.hold(t_j, dt_ij, len(stamps) // self.keys_per_state, self._fix_sigma_h(ep)):
            # the next state's update takes this one: that state predicts from this one's prediction
            self._held = (graph, values, stamps)
            self.nav = pred
            self.pim = gtsam.PreintegratedImuMeasurements(self._params(lat, lon, h, C_n0_n), self.bias)
            return []
        if not self._update(graph, values, stamps):
            self._restart(why=f"update failed: {self.last_error}")
            return []
        try:
            est = self._estimate(j)
        except RuntimeError as e:                       # P4: ISAM2 can find the system indeterminate here too
            self.counters["smoother_errors"] += 1
            self.last_error = f"{type(e).__name__}: {e}"
            self._restart(why=f"estimate failed: {self.last_error}")
            return []
        self.pim = gtsam.PreintegratedImuMeasurements(self._params(est.lat, est.lon, est.h, self._C_n0_n_est),
                                                      self.bias)       # P7: latest bias
        out = [est]
        if j // self.cfg.lagged_every > self._lagged_slot:            # about every lagged_every states
            self._lagged_slot = j // self.cfg.lagged_every
            lagged = self._lagged_estimate()
            if lagged is not None:
                out.append(lagged)
        return out

    def _restart(self, keep_attitude: bool = True, why: str = "restart") -> None:
        """A new smoother, initialised again at the next fix (counted).

        After a failed update the last attitude is kept; after a divergence (fixes
        rejected in a row) the latest attitude given by ``set_initial_attitude`` is used.
        """
        self.counters["restarts"] = self.counters.get("restarts", 0) + 1
        self.last_restart = why
        self.rejected_in_row = 0
        self.life_states = 0
        if keep_attitude and self.nav is not None and self.origin is not None:
            lat, lon, _ = self._to_lla(self.nav.pose().translation())
            C_nb = self._C_n0_n(lat, lon).T @ self.nav.pose().rotation().matrix()
            self._initial_attitude = (C_nb, 1.0 * DEG, 2.0 * DEG, self.t_imu)
        if self.cfg.estimate_lever and np.all(np.isfinite(self.lever)):
            # what was learnt of the lever arm carries over (widened: the restart may be its fault)
            # (no wider than the first prior: each restart would loosen a configured arm further)
            self._lever_prior = (self.lever.copy(), np.minimum(np.maximum(self.lever_sigma * 2.0, 0.01),
                                                               self._lever_prior0[1]))
        self._smoother = self._new_smoother()
        self.k, self.pim, self.nav, self.times, self._lagged = -1, None, None, {}, None
        self._held, self._lagged_slot, self._cov_slot = None, -1, {False: -1, True: -1}
        self._vel_waiting = []
        self.window.last_stamp = -math.inf
        self.t_state = -math.inf

    def _fix_sigma_h(self, ep: _Epoch) -> float:
        """Horizontal 1-sigma of the epoch's fix as reported (inf without one; RTK fixed without
        sigmas: 0)."""
        fix = ep.fix
        if fix is None:
            return math.inf
        s = math.hypot(fix.sigma_n, fix.sigma_e)
        if math.isfinite(s):
            return s
        return 0.0 if fix.quality == 4 else math.inf

    def _pos_sigma(self, fix: GnssFix) -> Array:
        c = self.cfg
        d, floor = c.position_sigma_default_m, c.position_sigma_floor_m
        return np.array([max(float(s) if math.isfinite(s) else d * k, floor)
                         for s, k in ((fix.sigma_n, 1.0), (fix.sigma_e, 1.0), (fix.sigma_d, 1.5))])

    def _correlation_factor(self, t: float) -> float:
        """Inflation of a fix sigma for time-correlated GNSS position error.

        A first-order Gauss-Markov error of variance s^2 and correlation time tau has
        the low-frequency spectral density 2 s^2 tau; white noise at the fix rate f has
        s_w^2 / f. Equal information about the long-term position needs
        ``s_w = s sqrt(2 tau f)`` (24 at 60 s and 5 Hz). Gating still uses ``s``.
        """
        interval = t - self._last_fix_epoch if math.isfinite(self._last_fix_epoch) else 1.0
        self._last_fix_epoch = t
        f = 1.0 / min(max(interval, 0.01), self.cfg.position_correlation_s)
        return max(1.0, math.sqrt(2.0 * self.cfg.position_correlation_s * f))

    def _robust(self, sigmas: Array | list[float]) -> gtsam.noiseModel.Base:
        """Huber-robust diagonal noise; models are immutable, so the same sigmas share one (cached)."""
        key = tuple(np.asarray(sigmas, dtype=float).tolist())
        model = self._models.get(key)
        if model is None:
            if len(self._models) >= MODELS_KEPT:
                self._models.clear()
            base = gtsam.noiseModel.Diagonal.Sigmas(np.array(key))
            model = self._models[key] = gtsam.noiseModel.Robust.Create(self._huber, base)   # one Huber: no state
        return model

    def _prediction_sigma_m(self, t: float) -> float:
        """How far the IMU prediction may have wandered since the last accepted fix (gate width)."""
        dt = max(0.0, t - self.last_fix_t)
        return math.sqrt(0.3**2 + (0.05 * dt) ** 2 + (0.5 * 5e-3 * dt * dt) ** 2)

    def _add_fix_factor(self, graph: gtsam.NonlinearFactorGraph, ep: _Epoch, j: int, pred: gtsam.NavState,
                        R: Array, t_j: float) -> None:
        if ep.fix is None:
            return
        fix = ep.fix
        self.counters["fixes"] += 1
        z = self._to_n0(fix.lat, fix.lon, fix.h) - pred.velocity() * (ep.t - t_j)
        sig = self._pos_sigma(fix)
        innov = (z - (pred.pose().translation() + R @ self.lever)).tolist()
        # the antenna is at R L: an attitude error moves it by att_sigma |L| (a heading still
        # unknown without a heading sensor: the lever arm's whole swing)
        s2_pred = self._prediction_sigma_m(ep.t) ** 2 + float(np.max(self.lever_sigma)) ** 2 \
            + (self.att_sigma * float(np.linalg.norm(self.lever))) ** 2
        nis = _nis(innov, sig.tolist(), s2_pred)
        if nis > self.cfg.gate_sigma**2:
            self.counters["fixes_rejected"] += 1
            self.rejected_in_row += 1
            return
        self.rejected_in_row = 0
        self.counters["nis_fixes"] += nis                # the consistency the integrity monitor watches
        self.counters["dof_fixes"] += 3
        model = self._robust(sig * self._correlation_factor(ep.t))
        if self.cfg.estimate_lever:
            graph.add(position_lever_factor(X(j), L(j), z, model))
        else:
            graph.add(gtsam.GPSFactorArm(X(j), z, self.lever, model))
        self.last_fix_t = ep.t

    def _add_velocity_factor(self, graph: gtsam.NonlinearFactorGraph, ep: _Epoch, j: int, pred_v: Array,
                             R: Array, w_b: Array, t_j: float, C: Array) -> None:
        """``w_b``: the hull's rate over ground (without the Earth rate) at the state [rad/s]."""
        if ep.vel is None:
            return
        v = ep.vel
        self.counters["velocities"] += 1
        c = self.cfg
        vel_n = np.asarray(v.vel_n, dtype=float).tolist()
        rows = 3 if math.isfinite(vel_n[2]) else 2
        z = C @ np.array([x if math.isfinite(x) else 0.0 for x in vel_n])
        sig = [max(s if math.isfinite(s) else c.velocity_sigma_default_mps, c.velocity_sigma_floor_mps)
               for s in np.asarray(v.sigma, dtype=float).tolist()[:rows]]
        u_b = np.cross(w_b, self.lever)
        innov = (z - (pred_v + R @ u_b)).tolist()[:rows]
        # the prediction's own uncertainty: a young smoother that has only fixes so far may
        # know its velocity to 1 m/s (DP, Hs 3, a 40 m mast: every velocity was rejected for
        # 15 s by a gate of 5 cm/s, each within one sigma of the smoother's own marginal).
        # Only in its first minute: back from a GNSS outage the coasted sigma let in the first
        # velocities at once and stepped the output (0.14 m) and the car's coasting (35 m)
        s_pred = math.hypot(0.05 + 0.01 * max(0.0, ep.t - self.last_fix_t), self.vel_sigma if self.young else 0.0,
                            float(np.linalg.norm(w_b)) * float(np.max(self.lever_sigma)),
                            self.att_sigma * float(np.linalg.norm(u_b)))    # R (w x L) with R uncertain
        nis = _nis(innov, sig, s_pred**2)
        if nis > c.gate_sigma**2:
            self.counters["velocities_rejected"] += 1
            return
        self.counters["nis_velocities"] += nis
        self.counters["dof_velocities"] += rows
        if self.cfg.estimate_lever:
            graph.add(velocity_lever_factor(X(j), V(j), L(j), z, w_b, self._robust(sig)))
        else:
            graph.add(velocity_factor(X(j), V(j), z, u_b, self._robust(sig)))

    def _add_heading_factors(self, graph: gtsam.NonlinearFactorGraph, ep: _Epoch, j: int, R: Array,
                             t_j: float, C_n0_n: Array) -> None:
        for m in ep.headings:
            self.counters["headings"] += 1
            # heading of body x in n0 from the measured true heading at the state's position
            yaw_rate = float((R @ self.w_b)[2])
            psi = m.heading + yaw_rate * (t_j - m.t) + math.atan2(C_n0_n[1, 0], C_n0_n[0, 0])   # meridian convergence
            sig = m.sigma if math.isfinite(m.sigma) and m.sigma > 0 else self.cfg.heading_sigma_default_rad
            sig = max(sig, self.cfg.heading_sigma_floor_rad)
            err = (math.atan2(R[1, 0], R[0, 0]) - psi + math.pi) % (2 * math.pi) - math.pi
            s_pred = 0.5 * DEG + 0.01 * DEG * max(0.0, t_j - self.last_fix_t)
            nis = err**2 / (sig**2 + s_pred**2)
            if nis > self.cfg.gate_sigma**2 and self.counters["states"] > 50:
                self.counters["headings_rejected"] += 1
                continue
            self.counters["nis_headings"] += nis
            self.counters["dof_headings"] += 1
            graph.add(heading_factor(X(j), psi, self._robust([sig])))

    def _add_tilt_factor(self, graph: gtsam.NonlinearFactorGraph, j: int, pred: gtsam.NavState, t_j: float) -> None:
        if self._tilt is None or abs(self._tilt[0] - t_j) > 2.0:
            return
        _, C_nb, sig = self._tilt
        lat, lon, _ = self._to_lla(pred.pose().translation())
        down_n0 = self._C_n0_n(lat, lon) @ np.array([0.0, 0.0, 1.0])
        down_b = C_nb.T @ np.array([0.0, 0.0, 1.0])
        graph.add(gtsam.AttitudeFactorPose3(X(j), gtsam.Unit3(down_n0), gtsam.noiseModel.Isotropic.Sigma(2, sig),
                                            gtsam.Unit3(down_b)))
        self.counters["tilt_factors"] = self.counters.get("tilt_factors", 0) + 1

    def _update(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, stamps: dict) -> bool:
        t0 = time.perf_counter()
        try:
            self._smoother.update(graph, values, stamps)                    # P3: every key stamped
        except (RuntimeError, IndexError) as e:                             # P4, P14: exceptions, not crashes
            self.counters["smoother_errors"] += 1
            self.last_error = f"{type(e).__name__}: {e}"
            return False
        finally:
            ms = (time.perf_counter() - t0) * 1e3
            self.update_ms.append(ms)
            self.n_updates += 1
            self.max_update_ms = max(self.max_update_ms, ms)
        return True

    # ------------------------------------------------------------------ outputs
    def _estimate(self, j: int, lagged: bool = False) -> SmootherEstimate:
        sm = self._smoother
        pose = sm.calculateEstimatePose3(X(j))
        vel = sm.calculateEstimateVector(V(j))
        bias = sm.calculateEstimateConstantBias(B(j))
        rot, p_n0 = pose.rotation(), pose.translation()
        if not lagged:
            self.nav = gtsam.NavState(rot, p_n0, vel)
            self.bias = bias
        lat, lon, h = self._to_lla(p_n0)
        C_n0_n = self._C_n0_n(lat, lon)
        C_n_n0 = C_n0_n.T
        if not lagged:
            self._C_n0_n_est = C_n0_n
        R = rot.matrix()
        cov_att = cov_pos = None
        if self.cfg.estimate_lever and not lagged:
            self.lever = np.asarray(sm.calculateEstimatePoint3(L(j)), dtype=float)
        if j // self.cfg.covariance_every > self._cov_slot[lagged]:     # about every covariance_every states
            self._cov_slot[lagged] = j // self.cfg.covariance_every
            try:
                P = sm.marginalCovariance(X(j))                           # body frame, [rot, trans] (P6)
                A = C_n_n0 @ R
                cov_att, cov_pos = A @ P[:3, :3] @ A.T, A @ P[3:, 3:] @ A.T
                if not lagged:
                    self.att_sigma = math.sqrt(max(float(np.max(np.diag(cov_att))), 0.0))
                if not lagged and self.young:                              # the velocity gate's (only then)
                    self.vel_sigma = math.sqrt(max(float(np.max(np.diag(sm.marginalCovariance(V(j))))), 0.0))
                if self.cfg.estimate_lever and not lagged:
                    self.lever_sigma = np.sqrt(np.diag(sm.marginalCovariance(L(j))))
            except (RuntimeError, IndexError):
                pass
        elif self.cfg.estimate_lever and not lagged and self.lever_given and self.young:
            # a configured arm's first minute: the prior-move test of _lever_counts wants the
            # lever's sigma of this state, not of 25 states ago (the data's share grows fast)
            try:
                self.lever_sigma = np.sqrt(np.diag(sm.marginalCovariance(L(j))))
            except (RuntimeError, IndexError):
                pass
        if cov_att is None:
            cov_att, cov_pos = self._cov_cache.get(lagged, (None, None))     # slowly varying: last computed
        else:
            self._cov_cache[lagged] = (cov_att, cov_pos)
        return SmootherEstimate(t=self.times[j], lat=lat, lon=lon, h=h, C_nb=C_n_n0 @ R, vel_n=C_n_n0 @ vel,
                                accel_bias_b=np.array(bias.accelerometer()), gyro_bias_b=np.array(bias.gyroscope()),
                                cov_att_n=cov_att, cov_pos_n=cov_pos, lagged=lagged, healthy=self.healthy,
                                warm=self.warm,
                                gnss_age_s=max(0.0, self.times[j] - self.last_fix_t),
                                counts=None if lagged else {**self.counters, **self._lever_counts(),
                                                            "last_restart": self.last_restart},
                                lever_b=self.lever.copy(), lever_sigma_m=self.lever_sigma.copy())

    def _lever_counts(self) -> dict[str, float]:
        """For the integrity monitor: whether the lever arm is known, and whether a configured one
        disagrees with the data. Two tests, either is enough:

        * the estimate against the configuration, in the estimate's sigma (beyond
          ``lever_disagreement_sigma`` and ``lever_disagreement_min_m`` on an axis): sure, but
          late, because a configured arm's prior is tight (5 cm) and holds the estimate;
        * how far the data have moved the estimate from its prior, in the sigma of that move:
          with prior variance P0 and posterior P, the move of a right prior has variance
          P0 - P, small while the data have added little, so a wrong arm shows in the first
          seconds of roll (2 m: in about 10 s, not 90). It never flags an arm less than
          ``lever_disagreement_sigma`` prior sigmas (20 cm) off, however long it runs. Its linear
          sigma holds only while the heading is observable: with the heading unknown (no heading
          sensor, DP) the fixes' antenna offset turns with the heading error and a right arm moves
          too, so it is counted apart (``lever_moved``) and the integrity monitor weighs it.
        """
        c = self.cfg
        if not c.estimate_lever:
            return {"lever_known": 1.0, "lever_disagrees": 0.0, "lever_moved": 0.0}
        d = np.abs(self.lever - self.lever_configured)
        disagrees = self.lever_given and bool(np.any((d > c.lever_disagreement_sigma * self.lever_sigma)
                                                     & (d > c.lever_disagreement_min_m)))
        moved = False
        if self.lever_given and math.isfinite(self._t_life0):
            mean, sig = self._lever_prior
            p0 = sig**2 + c.lever_rw_m_sqrt_s**2 * max(self.t_state - self._t_life0, 0.0)
            move = np.abs(self.lever - mean)
            moved = bool(np.any((move > c.lever_disagreement_sigma * np.sqrt(np.maximum(p0 - self.lever_sigma**2, 0.0)))
                                & (move > c.lever_move_min_m)))
        known = self.lever_given or float(np.max(self.lever_sigma)) < c.lever_known_sigma_m
        return {"lever_known": float(known), "lever_disagrees": float(disagrees), "lever_moved": float(moved),
                "lever_x": float(self.lever[0]), "lever_y": float(self.lever[1]), "lever_z": float(self.lever[2]),
                "lever_sigma": float(np.max(self.lever_sigma))}

    @property
    def healthy(self) -> bool:
        """Past the warm-up and not rejecting the current fixes."""
        return self.warm and self.rejected_in_row == 0

    @property
    def warm(self) -> bool:
        """Past the warm-up (``warmup_states``) since the latest (re)start."""
        return self.life_states >= self.cfg.warmup_states

    @property
    def young(self) -> bool:
        """Within ``young_s`` of the latest (re)start's first state."""
        return self.t_state - self._t_life0 < self.cfg.young_s

    def _lagged_estimate(self) -> SmootherEstimate | None:
        """The oldest state still in the window: smoothed over the whole lag (delayed output)."""
        t_min = self.t_state - self.cfg.lag_s
        old = [j for j, t in self.times.items() if t < t_min - 1.0]
        for j in old:
            del self.times[j]
        candidates = [j for j, t in self.times.items() if t >= t_min + 0.5]
        if not candidates:
            return None
        j = min(candidates)
        if self._lagged is not None and self._lagged.t >= self.times[j]:
            return None
        try:
            self._lagged = self._estimate(j, lagged=True)
        except (RuntimeError, IndexError):
            return None
        return self._lagged

    def stats(self) -> dict[str, float]:
        u = np.array(self.update_ms) if self.update_ms else np.array([math.nan])
        return {"updates": float(self.n_updates), "update_ms_median": float(np.median(u)),
                "update_ms_p99": float(np.percentile(u, 99)),
                "update_ms_max": self.max_update_ms if self.n_updates else math.nan,
                **{k: float(v) for k, v in self.counters.items()}}
