"""The motion reference unit core: the strap-down design of the seed paper (Figure 1).

Push-based and pure: samples in, state out. ``seapath run`` and ``seapath replay``
drive the same object. Per IMU sample (rate taken from the data):

* block 4/5 (a-priori compensation, eq. 2) is applied to each block of samples by
  :class:`~seapath.fusion.calibration.ImuCalibration`;
* block 7 removes the run-time gyro bias estimate;
* block 10 integrates the coning-corrected increment (eqs. 7, 8) and removes the
  rotation of the navigation frame (Earth rate + transport rate);
* block 8 rotates the sculling-compensated velocity increment to ``n``;
* block 11 forms, once per filter interval, the mean specific force at the
  vessel CG (lever arm, eq. 11, in its integrated form) and the attitude error vector: the tilt error from the
  horizontal components of the averaged, manoeuvre-corrected specific force
  (eqs. 9 and 12; the averaging over the interval is the anti-alias filter ahead
  of decimation to the filter rate) and the heading error from an external
  heading or the magnetometer (eq. 10);
* block 12 (:class:`~seapath.fusion.gyro_kf.GyroErrorKf`) estimates attitude error
  and gyro bias; both are fed back.

Sign corrections to the scanned paper, derived in ``docs/ARCHITECTURE.md`` and
pinned by tests: with ``C_true = (I + [eps x]) C_est`` and ``f`` the specific force
(``(0, 0, -g)`` at rest), eq. (9) reads ``eps_N = -f_E / g``, ``eps_E = +f_N / g``;
eq. (10) reads ``eps_D = var - atan2(b_E, b_N)``; eq. (12) subtracts the manoeuvre
acceleration ``R(psi) [du/dt - r w, dw/dt + r u, 0]`` where ``r`` is the yaw rate
about the vertical (the paper's "Y axis" is the body down axis in FRD) and
``u``, ``w`` are the log's longitudinal and transverse speeds.

Alignment: for ``level_time_s`` the attitude is integrated relative to the first
body frame while the specific force is accumulated in that frame; its mean gives
the direction of gravity (levelling that tolerates the ship's motion). Heading
comes from an external heading, the magnetometer or a GNSS course, in that order.
The state is ``ALIGNING`` until the filter's tilt (and, if aided, heading)
standard deviations fall below the configured limits, then ``NOMINAL``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from . import DEG, earth
from .calibration import ImuCalibration
from .gyro_kf import GyroErrorKf, GyroKfNoise
from .mru_block import BlockBuilder, MruBlock
from .mru_measurements import Block12Measurements, TiltNoise, _wrap
from .mru_run import PlainRun
from .rotation import quat_to_dcm_point
from .speedlog import SpeedLogState
from .strapdown import (Quat, Vec, cross, euler_to_quat, exp_series, qmul, qnormalize, quat_to_euler, rotate,
                        strapdown_step)
from .types import CourseOverGround, Heading, SpeedLog, Status

Array = NDArray[np.float64]



@dataclass(frozen=True)
class MruConfig:
    """Everything the core needs, in SI units (converted from TOML in one place)."""

    calibration: ImuCalibration = field(default_factory=ImuCalibration)
    lever_imu_to_cg_b: tuple[float, float, float] = (0.0, 0.0, 0.0)
    latitude_rad: float = math.nan          # used until a position arrives; nan: no Earth-rate removal
    height_m: float = 0.0
    gyro_arw_rad_sqrt_s: float = 0.15 * DEG / 60.0
    gyro_bias_rw_rad_s_sqrt_s: float = 0.002 * DEG / math.sqrt(300.0)
    gyro_bias_sigma0_rad_s: float = 0.01 * DEG
    level_time_s: float = 10.0
    kf_interval_s: float = 1.0
    tilt_sigma0_rad: float = 2.0 * DEG
    tilt_noise_floor_rad: float = 0.2 * DEG
    tilt_noise_window_s: float = 120.0
    tilt_noise_block_s: float = 30.0
    unmodelled_speed_mps: float = 8.0
    speedlog_turn_error: float = 0.02
    heading_sigma_rad: float = 0.2 * DEG
    magnetic_sigma_rad: float = 1.0 * DEG
    magnetic_variation_rad: float = math.nan
    use_heading: bool = True
    use_magnetometer: bool = True
    use_speedlog: bool = True
    aligned_tilt_sigma_rad: float = 0.2 * DEG
    aligned_heading_sigma_rad: float = 1.0 * DEG
    gate_sigma: float = 5.0
    max_gap_s: float = 0.5
    heading_reset_rad: float = 10.0 * DEG
    speedlog_timeout_s: float = 5.0
    speedlog_derivative_tau_s: float = 5.0

    def __post_init__(self) -> None:
        positive = ("gyro_arw_rad_sqrt_s", "gyro_bias_rw_rad_s_sqrt_s", "gyro_bias_sigma0_rad_s", "level_time_s",
                    "kf_interval_s", "tilt_sigma0_rad", "tilt_noise_floor_rad", "tilt_noise_window_s",
                    "tilt_noise_block_s",
                    "heading_sigma_rad", "magnetic_sigma_rad", "aligned_tilt_sigma_rad", "gate_sigma", "max_gap_s")
        for name in positive:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"MruConfig.{name} must be a positive finite number, found {v!r}")


_FLOOR_COV = np.eye(3) * (0.001 * DEG) ** 2     # apply_external_attitude: block 12's attitude floor, bias covariance
_FLOOR_COV.flags.writeable = False


def _temperatures(temperature_c: Array | None, n: int) -> Array:
    """The block's sensor temperatures [deg C] (NaN: unknown)."""
    return np.full(n, math.nan) if temperature_c is None else np.asarray(temperature_c, dtype=float)


class Mru(PlainRun, Block12Measurements):
    """Strap-down attitude core with gravity erection and gyro error Kalman filter."""

    def __init__(self, cfg: MruConfig) -> None:
        self.cfg = cfg
        self.status = Status.ALIGNING
        self.aligned_at: float | None = None
        self.t0: float | None = None
        self.t_prev: float | None = None
        self.q: Quat = (1.0, 0.0, 0.0, 0.0)
        self.bias_b = [0.0, 0.0, 0.0]
        self.accel_bias_b = (0.0, 0.0, 0.0)     # from the GNSS smoother (the paper's "acceleration bias")
        self.external_until = -math.inf        # own tilt/heading measurements suspended until then
        self.kf = GyroErrorKf(GyroKfNoise(cfg.gyro_arw_rad_sqrt_s, cfg.gyro_bias_rw_rad_s_sqrt_s),
                              cfg.tilt_sigma0_rad, math.pi, cfg.gyro_bias_sigma0_rad_s)
        self.heading_known = False
        self.counters = {"imu_samples": 0, "time_gaps": 0, "time_backwards": 0, "nonfinite_samples": 0,
                         "tilt_rejected": 0, "heading_rejected": 0, "heading_resets": 0, "kf_updates": 0}
        self._dtheta_prev: Vec = (0.0, 0.0, 0.0)
        self._dtheta_prev2: Vec = (0.0, 0.0, 0.0)
        self._dv_prev: Vec = (0.0, 0.0, 0.0)
        self._w_prev: Vec | None = None
        self._lever_v_start: Vec = (0.0, 0.0, 0.0)
        self._lat = cfg.latitude_rad
        self._h = cfg.height_m
        self._vel_n: Vec | None = None
        self._g = earth.gravity_point(cfg.latitude_rad if math.isfinite(cfg.latitude_rad) else 0.0, cfg.height_m)
        self._w_in_n: Vec = (0.0, 0.0, 0.0)
        self._update_nav_rates()
        # levelling
        self._levelled = False
        self._level_sum = [0.0, 0.0, 0.0]
        self._level_time = 0.0
        # filter interval accumulators
        self._acc_f = [0.0, 0.0, 0.0]
        self._acc_b = [0.0, 0.0, 0.0]
        self._acc_n = 0
        self._acc_mag_n = 0
        self._acc_time = 0.0
        self._heading_at_kf: float | None = None
        self._heading_sum = 0.0
        self._heading_n = 0
        self._heading_var = cfg.heading_sigma_rad**2
        self.tilt_noise = TiltNoise(cfg.tilt_noise_block_s, cfg.tilt_noise_window_s, cfg.kf_interval_s)
        self._speedlog = SpeedLogState(cfg.speedlog_derivative_tau_s)
        self._course: CourseOverGround | None = None
        self._last_heading_meas: Heading | None = None
        self._last_mag_b: Vec | None = None
        self.last_nis = np.zeros(3)
        self._kf_can_wait = False                  # the block's last sample: its filter step may wait
        self._kf_pending: tuple[float, Vec] | None = None

    @property
    def filter_step_waiting(self) -> bool:
        """A block-12 filter step fell due at the last sample and waits for :meth:`finish_step`."""
        return self._kf_pending is not None

    def finish_step(self) -> None:
        """Run the block-12 filter step that fell due at the last sample of the block, if it waits.

        A filter step due at a block's last sample runs after the caller has read
        that sample's outputs (the daemon: after its telegrams), and before anything
        else changes the core: the next block, aiding, feedback. The sample's own
        outputs never depended on it, so only when it runs moves.
        """
        if self._kf_pending is not None:
            t, w_b = self._kf_pending
            self._kf_pending = None
            self._filter_step(t, w_b)

    # ------------------------------------------------------------------ aiding inputs
    def set_position(self, lat_rad: float, h_m: float) -> None:
        """Position for gravity, Earth rate and transport rate (from GNSS or config)."""
        self.finish_step()
        if math.isfinite(lat_rad) and math.isfinite(h_m):
            self._lat, self._h = lat_rad, h_m
            self._g = earth.gravity_point(lat_rad, h_m)        # a float: it meets every sample
            self._update_nav_rates()

    def set_velocity(self, vel_n: Vec | None) -> None:
        """Earth-relative velocity of the vessel in n [m/s] (None: unknown)."""
        self.finish_step()
        self._vel_n = None if vel_n is None else (float(vel_n[0]), float(vel_n[1]), float(vel_n[2]))
        self._update_nav_rates()

    def add_heading(self, m: Heading) -> None:
        """External true heading (HDT/THS): eq. (10) alternative."""
        self.finish_step()
        if not (self.cfg.use_heading and math.isfinite(m.heading)):
            return
        self._last_heading_meas = m
        if math.isfinite(m.sigma) and m.sigma > 0.0:
            self._heading_var = m.sigma**2
        if not self._levelled:
            return
        err = _wrap(m.heading - self.euler()[2])
        if not self.heading_known or abs(err) > self.cfg.heading_reset_rad and self.kf.sigma_attitude[2] > 5 * DEG:
            self._rotate_heading(err)
            return
        self._heading_sum += err
        self._heading_n += 1

    def add_speedlog(self, m: SpeedLog) -> None:
        self.finish_step()
        if self.cfg.use_speedlog and math.isfinite(m.longitudinal):
            self._speedlog.add(m)

    def add_course(self, m: CourseOverGround) -> None:
        """GNSS course over ground: used for coarse heading when nothing better exists."""
        self.finish_step()
        self._course = m
        if self._levelled and not self.heading_known and m.speed > 3.0 and math.isfinite(m.course):
            self._rotate_heading(_wrap(m.course - self.euler()[2]))
            self.kf.P[2, 2] = (10.0 * DEG) ** 2

    # ------------------------------------------------------------------ IMU
    def add_imu_block(self, t: Array, dtheta_s: Array, dv_s: Array, temperature_c: Array | None = None,
                      mag_s: Array | None = None) -> MruBlock:
        """Process N raw IMU samples (sensor frame) in time order; returns per-sample outputs.

        A filter step due at the last sample waits for :meth:`finish_step` (or the next call).
        """
        self.finish_step()
        t = np.asarray(t, dtype=float).reshape(-1)
        n = t.size
        cal = self.cfg.calibration
        if cal.increments_identity:          # eq. (2) is the identity: no intervals needed (the common case)
            dth, dv = np.array(dtheta_s, dtype=float), np.array(dv_s, dtype=float)
        else:
            prev = self.t_prev if self.t_prev is not None else (t[0] - (t[1] - t[0] if n > 1 else 0.01))
            dt = np.diff(np.concatenate([[prev], t]))
            dt = np.where(dt > 0.0, dt, 1.0)     # bad intervals are rejected in _step; avoid /0 here
            dth, dv = cal.compensate_increments(dtheta_s, dv_s, dt, _temperatures(temperature_c, n))
        mag_b = None
        if mag_s is not None and self.cfg.use_magnetometer and math.isfinite(self.cfg.magnetic_variation_rad):
            mag_s = np.asarray(mag_s, dtype=float)
            if np.isfinite(mag_s).any():
                mag_b = self.cfg.calibration.mag.compensate(mag_s, _temperatures(temperature_c, n)).tolist()
        out = BlockBuilder(n)
        t_l, dth_l, dv_l = t.tolist(), dth.tolist(), dv.tolist()
        i = 0
        while i < n:
            # the plain samples in one loop on floats (_run), the others one by one (the same bits)
            if mag_b is None and (m := self._run(t_l, dth_l, dv_l, i, out)) > i:
                i = m
                continue
            self._kf_can_wait = i == n - 1
            self._step(t_l[i], dth_l[i], dv_l[i], None if mag_b is None else mag_b[i], out)
            i += 1
        self._kf_can_wait = False
        block = out.build(t)
        block.dtheta_b, block.dv_b = dth, dv
        return block

    def _step(self, t: float, dth: list[float], dv: list[float], mag: list[float] | None,
              out: "BlockBuilder") -> None:
        self.counters["imu_samples"] += 1
        if self.t_prev is None:
            self.t0 = self.t_prev = t
            out.nan(self.status)
            return
        dt = t - self.t_prev
        if not (math.isfinite(dt) and all(map(math.isfinite, dth)) and all(map(math.isfinite, dv))):
            self.counters["nonfinite_samples"] += 1
            out.nan(self.status)
            return
        if dt <= 0.0:
            self.counters["time_backwards"] += 1
            out.nan(self.status)
            return
        self.t_prev = t
        if dt > self.cfg.max_gap_s:
            self.counters["time_gaps"] += 1
            self._dtheta_prev = self._dtheta_prev2 = self._dv_prev = (0.0, 0.0, 0.0)
            self._w_prev = None
            out.nan(self.status)
            return
        b = self.bias_b
        dth_c: Vec = (dth[0] - b[0] * dt, dth[1] - b[1] * dt, dth[2] - b[2] * dt)
        ba = self.accel_bias_b
        dv_t: Vec = (dv[0] - ba[0] * dt, dv[1] - ba[1] * dt, dv[2] - ba[2] * dt)
        w_in = self._w_in
        self.q, dv_n = strapdown_step(self.q, dth_c, dv_t, self._dtheta_prev, self._dtheta_prev2, self._dv_prev,
                                      (w_in[0] * dt, w_in[1] * dt, w_in[2] * dt))    # eqs. (7), (8), block 8
        self._dtheta_prev2 = self._dtheta_prev
        self._dtheta_prev, self._dv_prev = dth_c, dv_t
        inv = 1.0 / dt
        f_n = (dv_n[0] * inv, dv_n[1] * inv, dv_n[2] * inv)
        w_b = (dth_c[0] * inv, dth_c[1] * inv, dth_c[2] * inv)
        if not self._levelled:
            if mag is not None and all(map(math.isfinite, mag)):
                self._last_mag_b = (mag[0], mag[1], mag[2])
            self._level(dt, f_n, w_b)
            self._w_prev = w_b
            return out.nan(self.status, w_b, f_n)
        self._accumulate(f_n, dt, mag)
        roll, pitch, heading = quat_to_euler(self.q)
        out.add(roll, pitch, heading, w_b, f_n, f_n[2] + self._g, self.status)
        if self._acc_time >= self.cfg.kf_interval_s - 1e-9:
            if self._kf_can_wait:
                self._kf_pending = (t, w_b)
            else:
                self._filter_step(t, w_b)
        self._w_prev = w_b

    # ------------------------------------------------------------------ block 11
    def _lever_velocity_n(self, w_b: Vec) -> Vec:
        """Velocity of the CG relative to the IMU in n, ``C_nb (w x p)`` (eq. 11 integrated).

        ``w_b`` is extrapolated from the mean rates of the last two samples to the
        sample instant. The difference of this velocity across a filter interval,
        divided by its length, is the interval mean of ``C_nb (Omega^2 + dOmega/dt) p``
        of eq. (11); it needs no numerical derivative of the gyro rate, so vibration
        is not rectified into a false tilt.
        """
        p = self.cfg.lever_imu_to_cg_b
        if not (p[0] or p[1] or p[2]):
            return (0.0, 0.0, 0.0)
        w_prev = self._w_prev or w_b
        w = (1.5 * w_b[0] - 0.5 * w_prev[0], 1.5 * w_b[1] - 0.5 * w_prev[1], 1.5 * w_b[2] - 0.5 * w_prev[2])
        return rotate(self.q, cross(w, p))

    def _accumulate(self, f_n: Vec, dt: float, mag: list[float] | None) -> None:
        """Specific force at the CG and magnetic field in n, summed over the filter interval."""
        a = self._acc_f
        a[0] += f_n[0] * dt
        a[1] += f_n[1] * dt
        a[2] += f_n[2] * dt
        if mag is not None and all(map(math.isfinite, mag)):
            m = rotate(self.q, (mag[0], mag[1], mag[2]))
            self._acc_b[0] += m[0]
            self._acc_b[1] += m[1]
            self._acc_b[2] += m[2]
            self._acc_mag_n += 1
        self._acc_n += 1
        self._acc_time += dt

    def _unmodelled_acceleration(self, t: float, heading: float, yaw_rate: float) -> float:
        """The manoeuvre acceleration eq. (12) may have missed over the interval [m/s^2]; block 12
        adds it to the tilt's noise.

        With a speed log, eq. (12)'s centripetal term is the yaw rate times the log's speeds,
        whose error in a turn (scale, the sway's lag, a reading up to a second old) is taken as
        ``speedlog_turn_error`` of the speed: 0.3 deg of tilt at 8 deg/s and 20 m/s. Without one,
        the turn's centripetal acceleration is missed whole: the yaw rate times the speed (GNSS's
        if known, else ``unmodelled_speed_mps``), 1.2 deg of tilt in a 3 deg/s turn at 7 m/s.
        """
        v_log = self._speedlog.velocity_n(t, heading, self.cfg.speedlog_timeout_s) if self.cfg.use_speedlog else None
        if v_log is not None:
            return abs(yaw_rate) * self.cfg.speedlog_turn_error * math.hypot(v_log[0], v_log[1])
        v = self._vel_n
        speed = math.hypot(v[0], v[1]) if v is not None else self.cfg.unmodelled_speed_mps
        return abs(yaw_rate) * speed

    def _coriolis_n(self) -> Vec:
        """(2 w_ie + w_en) x v: the part of specific force that is not vessel acceleration."""
        v = self._velocity_estimate()
        if v is None or not math.isfinite(self._lat):
            return (0.0, 0.0, 0.0)
        w_ie = earth.earth_rate_n(self._lat)
        w = self._w_in
        return cross((w_ie[0] + w[0], w_ie[1] + w[1], w_ie[2] + w[2]), v)

    def _velocity_estimate(self) -> Vec | None:
        if self._vel_n is not None or self.t_prev is None:
            return self._vel_n
        return self._speedlog.velocity_n(self.t_prev, self.euler()[2], self.cfg.speedlog_timeout_s)

    # ------------------------------------------------------------------ block 12
    def _filter_step(self, t: float, w_b: Vec) -> None:
        T = self._acc_time
        roll, pitch, heading = quat_to_euler(self.q)
        prev_h = self._heading_at_kf if self._heading_at_kf is not None else heading
        yaw_rate = _wrap(heading - prev_h) / T
        self._heading_at_kf = heading
        lever_v = self._lever_velocity_n(w_b)
        lv0 = self._lever_v_start
        f = [(self._acc_f[i] + lever_v[i] - lv0[i]) / T for i in range(3)]      # eq. (11)
        # f is the interval's mean: the manoeuvre acceleration at its middle, where the turning
        # vessel pointed (at the end, a 2.8 m/s^2 turn at 8 deg/s is 4 deg off: 0.2 m/s^2, 1.2 deg)
        man = self._speedlog.acceleration_n(t, heading - 0.5 * yaw_rate * T, yaw_rate, self.cfg.speedlog_timeout_s) \
            if self.cfg.use_speedlog else (0.0, 0.0, 0.0)
        cor = self._coriolis_n()
        fN = f[0] - man[0] - cor[0]
        fE = f[1] - man[1] - cor[1]
        z_tilt = np.array([-fE / self._g, fN / self._g])              # eq. (9), derived signs
        C = quat_to_dcm_point(self.q)
        self.kf.predict(T, C)
        if t > self.external_until:
            self._update_tilt(z_tilt, T, self._unmodelled_acceleration(t, heading, yaw_rate) / self._g)
            self._update_heading()
        else:
            self._heading_sum, self._heading_n = 0.0, 0
        eps, db = self.kf.take_correction()
        self.tilt_noise.corrected(eps[0:2])
        # Python floats, not numpy scalars: the attitude recursion runs on them per sample (same bits)
        e0, e1, e2 = eps.tolist()
        self.q = qnormalize(qmul(exp_series((e0, e1, e2)), self.q))
        self.bias_b = [b + d for b, d in zip(self.bias_b, db.tolist())]
        self.counters["kf_updates"] += 1
        self._acc_f = [0.0, 0.0, 0.0]
        self._acc_b = [0.0, 0.0, 0.0]
        self._acc_n = self._acc_mag_n = 0
        self._acc_time = 0.0
        self._lever_v_start = self._lever_velocity_n(w_b)
        self._check_aligned(t)

    def apply_external_attitude(self, eps_n: Array, cov_n: Array, gyro_bias_b: Array, accel_bias_b: Array,
                                t: float, hold_s: float = 2.0) -> Array | None:
        """Attitude error measured by the GNSS smoother (the Seapath extension of block 11).

        ``eps_n`` is the rotation carrying this core's attitude at the smoother's epoch
        onto the smoother's. The smoother's estimate already contains everything this
        core knows and more, and successive estimates are strongly correlated, so they
        are not fused as independent measurements: the core takes the smoother's
        attitude, its covariance ``cov_n`` (block 12 is reset to it) and its gyro and
        accelerometer biases, and pauses its own gravity and heading measurements for
        ``hold_s``. When the smoother falls silent, block 12 carries on from there.

        Returns the rotation applied (a DCM, exactly orthonormal; ``None`` if nothing was
        applied): the caller's attitude history must compose this one, not ``eps_n``'s
        matrix, or the difference compounds from one late estimate to the next.
        """
        self.finish_step()
        e0, e1, e2 = (float(e) for e in eps_n)
        if not self._levelled or not (math.isfinite(e0) and math.isfinite(e1) and math.isfinite(e2)):
            return None
        dq = qnormalize(exp_series((e0, e1, e2)))
        self.q = qnormalize(qmul(dq, self.q))
        self.tilt_noise.corrected(np.array([e0, e1]))
        P = np.zeros((6, 6))
        P[0:3, 0:3] = 0.5 * (cov_n + cov_n.T) + _FLOOR_COV
        P[3:6, 3:6] = _FLOOR_COV
        self.kf.P = P
        self.kf.x[:] = 0.0
        self.bias_b = [float(x) for x in gyro_bias_b]
        self.accel_bias_b = (float(accel_bias_b[0]), float(accel_bias_b[1]), float(accel_bias_b[2]))
        self.external_until = t + hold_s
        self.heading_known = True
        self.counters["external_updates"] = self.counters.get("external_updates", 0) + 1
        return quat_to_dcm_point(dq)

    # ------------------------------------------------------------------ alignment
    def _level(self, dt: float, f_n: Vec, w_b: Vec) -> None:
        """Accumulate specific force in the first body frame (q starts at identity)."""
        s = self._level_sum
        if self._level_time == 0.0:
            self._lever_v_start = self._lever_velocity_n(w_b)
        s[0] += f_n[0] * dt
        s[1] += f_n[1] * dt
        s[2] += f_n[2] * dt
        self._level_time += dt
        if self._level_time < self.cfg.level_time_s:
            return
        # mean f at the CG (eq. 11) in the initial body frame b0 is -g "up" in b0: roll and pitch of b0
        lv, lv0 = self._lever_velocity_n(w_b), self._lever_v_start
        fx, fy, fz = ((s[i] + lv[i] - lv0[i]) / self._level_time for i in range(3))
        roll0 = math.atan2(-fy, -fz)
        pitch0 = math.atan2(fx, math.hypot(fy, fz))
        q_nb0 = euler_to_quat(roll0, pitch0, 0.0)
        q = qmul(q_nb0, self.q)                               # q_nb = q_nb0 * q_b0b
        r, p, h = quat_to_euler(q)
        heading0, known = self._initial_heading(euler_to_quat(r, p, 0.0))
        self.q = euler_to_quat(r, p, heading0 if known else h)
        self.heading_known = known
        if known:
            self.kf.P[2, 2] = self._initial_heading_var()
        self._levelled = True
        self._acc_f = [0.0, 0.0, 0.0]
        self._acc_time = 0.0
        self._lever_v_start = self._lever_velocity_n(w_b)
        self._heading_at_kf = None

    def _initial_heading(self, q_level: Quat) -> tuple[float, bool]:
        """Heading after levelling: external heading, magnetometer (eq. 10), GNSS course."""
        m = self._last_heading_meas
        if m is not None:
            return m.heading, True
        var = self.cfg.magnetic_variation_rad
        if self._last_mag_b is not None and self.cfg.use_magnetometer and math.isfinite(var):
            b = rotate(q_level, self._last_mag_b)             # field seen with heading 0
            return (var - math.atan2(b[1], b[0])) % (2.0 * math.pi), True
        c = self._course
        if c is not None and c.speed > 3.0 and math.isfinite(c.course):
            return c.course, True
        return 0.0, False

    def _initial_heading_var(self) -> float:
        if self._last_heading_meas is not None:
            return max(self._heading_var, (0.5 * DEG) ** 2)
        if self._last_mag_b is not None:
            return max(self.cfg.magnetic_sigma_rad**2, (2.0 * DEG) ** 2)
        return (10.0 * DEG) ** 2

    def _rotate_heading(self, err: float) -> None:
        self.q = qnormalize(qmul(exp_series((0.0, 0.0, float(err))), self.q))     # floats (see _filter_step)
        self.heading_known = True
        self.kf.P[2, 2] = self._initial_heading_var()
        self.kf.P[2, 0:2] = self.kf.P[0:2, 2] = 0.0
        self.counters["heading_resets"] += 1
        self._heading_at_kf = None

    # ------------------------------------------------------------------ outputs
    def euler(self) -> tuple[float, float, float]:
        return quat_to_euler(self.q)

    @property
    def levelled(self) -> bool:
        return self._levelled

    @property
    def alignment_time_s(self) -> float | None:
        if self.aligned_at is None or self.t0 is None:
            return None
        return self.aligned_at - self.t0

    @property
    def gravity(self) -> float:
        return self._g

    def attitude_covariance(self) -> Array:
        """3x3 covariance of the attitude error eps_n [rad^2] (N, E, D rotations)."""
        return self.kf.P[0:3, 0:3].copy()

    def _update_nav_rates(self) -> None:
        """Position or velocity changed: the navigation-frame rate is computed again at its next use.

        Records and smoother estimates set velocity and position several times between two
        IMU segments; only the last values are ever used.
        """
        self._w_in_due = True

    @property
    def _w_in(self) -> Vec:
        """Rotation rate of the navigation frame, Earth rate plus transport rate, in n [rad/s] (block 10)."""
        if self._w_in_due:
            self._w_in_due = False
            self._w_in_n = self._nav_rates()
        return self._w_in_n

    def _nav_rates(self) -> Vec:
        """:func:`~seapath.fusion.earth.earth_rate_n` plus :func:`~seapath.fusion.earth.transport_rate_n`:
        their operations on one point, with numpy's sin, cos and tan (the same bits, without the arrays)."""
        lat = self._lat
        if not math.isfinite(lat):
            return (0.0, 0.0, 0.0)
        w0, w1, w2 = earth.OMEGA_IE * np.cos(lat), 0.0 * lat, -earth.OMEGA_IE * np.sin(lat)
        v = self._vel_n
        if v is not None:
            rm, rn = earth.radii(lat)
            h, vn, ve = self._h, v[0], v[1]
            w0, w1, w2 = w0 + ve / (rn + h), w1 + -vn / (rm + h), w2 + -ve * np.tan(lat) / (rn + h)
        return (float(w0), float(w1), float(w2))
