"""Inertial and magnetic sensor error models (gyro, accelerometer, magnetometer).

Problem: turn exact increments into what a real MRU sensor block outputs, with
the error structure of the seed paper (Handlykken, sections 4-5): a slightly
non-orthogonal sensor frame ``s`` and a per-axis measurement function with
2nd-order temperature and 3rd-order rate dependence, plus noise and drift.

Measurement model, per triad (gyro: ``x`` = rate [rad/s]; accelerometer:
``x`` = specific force [m/s^2]), applied to the interval mean
``x_b = increment / dt`` (the rate-domain model of the interval average):

* ``x_s = C_sb x_b``; the rows of ``C_sb`` are the sensor axes as unit vectors
  in body coordinates, each tilted by two small angles (6 per triad):
  ``e_x ~ (1, m0, m1)``, ``e_y ~ (m2, 1, m3)``, ``e_z ~ (m4, m5, 1)``, normalised.
* ``f_c(T, x) = b0 + b1 T' + b2 T'^2 + (1 + s0 + s1 T' + s2 T'^2) x + n2 x^2 + n3 x^3``
  with ``T' = T - 20 C``: the 8 parameters per axis (24 per triad) that the
  factory calibration inverts, ``poly[axis] = (b0, b1, b2, s0, s1, s2, n2, n3)``.
* plus a first-order Gauss-Markov bias (bias instability) and white noise
  (ARW / VRW: increment noise ``sigma = N sqrt(dt)``), times ``dt`` to
  increments, optionally quantised (residual carried to the next sample).
* Magnetometer: ``m = S (C_bn B_n) + h_hi + noise`` with soft iron ``S`` near
  identity and hard iron ``h_hi`` constant in body axes, tesla.

Grades (:data:`GRADES`): ``ideal`` (no error at all), ``factory_calibrated_mems``
(residuals after factory calibration; no temperature or nonlinearity residue)
and ``raw_mems`` (uncalibrated, for the calibration work). The true parameters
are drawn once per seed and exposed as :class:`SensorTruth`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from seapath.fusion import G0

Array = NDArray[np.float64]
T_REF_C = 20.0
_DEG = np.pi / 180.0


@dataclass(frozen=True)
class ImuGrade:
    """1-sigma magnitudes from which the true sensor errors are drawn (units in the names)."""

    name: str
    gyro_bias_deg_s: float = 0.0                  # turn-on bias b0
    gyro_bias_instability_deg_s: float = 0.0      # Gauss-Markov sigma
    gyro_bias_corr_time_s: float = 300.0
    gyro_arw_deg_sqrt_h: float = 0.0
    gyro_scale_ppm: float = 0.0
    gyro_misalignment_deg: float = 0.0
    gyro_temp_bias_deg_s_per_C: float = 0.0
    gyro_temp_bias_deg_s_per_C2: float = 0.0
    gyro_temp_scale_ppm_per_C: float = 0.0
    gyro_temp_scale_ppm_per_C2: float = 0.0
    gyro_nonlin2_s_per_rad: float = 0.0           # n2 of n2 * w^2
    gyro_nonlin3_s2_per_rad2: float = 0.0         # n3 of n3 * w^3
    gyro_quantisation_rad: float = 0.0
    accel_bias_mg: float = 0.0
    accel_bias_instability_mg: float = 0.0
    accel_bias_corr_time_s: float = 300.0
    accel_vrw_mps_sqrt_h: float = 0.0
    accel_scale_ppm: float = 0.0
    accel_misalignment_deg: float = 0.0
    accel_temp_bias_mg_per_C: float = 0.0
    accel_temp_bias_mg_per_C2: float = 0.0
    accel_temp_scale_ppm_per_C: float = 0.0
    accel_temp_scale_ppm_per_C2: float = 0.0
    accel_nonlin2_s2_per_m: float = 0.0           # n2 of n2 * f^2
    accel_nonlin3_s4_per_m2: float = 0.0          # n3 of n3 * f^3
    accel_quantisation_mps: float = 0.0
    mag_noise_nT: float = 0.0
    mag_hard_iron_uT: float = 0.0
    mag_soft_iron: float = 0.0                    # off-identity elements, dimensionless

    @property
    def is_ideal(self) -> bool:
        """True when every error magnitude is zero (outputs are then the exact increments)."""
        return not any(v for k, v in vars(self).items() if k != "name")


GRADES: dict[str, ImuGrade] = {
    "ideal": ImuGrade("ideal"),
    "factory_calibrated_mems": ImuGrade(
        "factory_calibrated_mems",
        gyro_bias_deg_s=0.005, gyro_bias_instability_deg_s=0.002, gyro_arw_deg_sqrt_h=0.15,
        gyro_scale_ppm=300.0, gyro_misalignment_deg=0.01,
        accel_bias_mg=0.3, accel_bias_instability_mg=0.05, accel_vrw_mps_sqrt_h=0.05,
        accel_scale_ppm=300.0, accel_misalignment_deg=0.01,
        mag_noise_nT=50.0, mag_hard_iron_uT=2.0, mag_soft_iron=0.02),
    "raw_mems": ImuGrade(
        "raw_mems",
        gyro_bias_deg_s=0.2, gyro_bias_instability_deg_s=0.002, gyro_arw_deg_sqrt_h=0.15,
        gyro_scale_ppm=1e4, gyro_misalignment_deg=0.5,
        gyro_temp_bias_deg_s_per_C=0.01, gyro_temp_bias_deg_s_per_C2=2e-4,
        gyro_temp_scale_ppm_per_C=100.0, gyro_temp_scale_ppm_per_C2=2.0,
        gyro_nonlin2_s_per_rad=2e-3, gyro_nonlin3_s2_per_rad2=5e-3,
        accel_bias_mg=10.0, accel_bias_instability_mg=0.05, accel_vrw_mps_sqrt_h=0.05,
        accel_scale_ppm=1e4, accel_misalignment_deg=0.5,
        accel_temp_bias_mg_per_C=0.1, accel_temp_bias_mg_per_C2=5e-3,
        accel_temp_scale_ppm_per_C=50.0, accel_temp_scale_ppm_per_C2=1.0,
        accel_nonlin2_s2_per_m=1e-4, accel_nonlin3_s4_per_m2=1e-5,
        mag_noise_nT=50.0, mag_hard_iron_uT=2.0, mag_soft_iron=0.02),
}


@dataclass(frozen=True)
class TemperatureProfile:
    """Sensor temperature: warm-up exponential plus a slow cycle [deg C]."""

    start_C: float = 12.0
    settled_C: float = 32.0
    warmup_time_s: float = 900.0
    cycle_amplitude_C: float = 1.0
    cycle_period_s: float = 3600.0

    def at(self, t: Array) -> Array:
        """Temperature at sensor times ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        warm = self.settled_C - (self.settled_C - self.start_C) * np.exp(-np.maximum(t, 0.0) / self.warmup_time_s)
        return warm + self.cycle_amplitude_C * np.sin(2.0 * np.pi * t / self.cycle_period_s)


@dataclass(frozen=True)
class MagneticField:
    """Earth field, constant over the area (default about 63.4 N 10.4 E, good to ~1 % within 100 km)."""

    horizontal_uT: float = 13.0
    declination_deg: float = 2.0       # + east of true north
    inclination_deg: float = 75.0      # + down

    def field_n_T(self) -> Array:
        """Field in NED [T]: ``H (cos D, sin D, tan I)``."""
        h = self.horizontal_uT * 1e-6
        d, i = np.radians(self.declination_deg), np.radians(self.inclination_deg)
        return np.array([h * np.cos(d), h * np.sin(d), h * np.tan(i)])


@dataclass(frozen=True)
class TriadTruth:
    """True errors of one triad: ``C_sb`` (3, 3), its 6 small angles (3, 2) [rad], ``poly`` (3, 8) SI."""

    C_sb: Array
    misalignment_rad: Array
    poly: Array

    def to_dict(self) -> dict[str, list]:
        """JSON-friendly form."""
        return {"C_sb": self.C_sb.tolist(), "misalignment_rad": self.misalignment_rad.tolist(),
                "poly_b0_b1_b2_s0_s1_s2_n2_n3": self.poly.tolist()}


@dataclass(frozen=True)
class SensorTruth:
    """The drawn true sensor errors of one simulated MRU (what calibration should recover)."""

    gyro: TriadTruth
    accel: TriadTruth
    mag_hard_iron_T: Array
    mag_soft_iron: Array

    def to_dict(self) -> dict[str, object]:
        """JSON-friendly form."""
        return {"gyro": self.gyro.to_dict(), "accel": self.accel.to_dict(),
                "mag_hard_iron_T": self.mag_hard_iron_T.tolist(), "mag_soft_iron": self.mag_soft_iron.tolist(),
                "temperature_reference_C": T_REF_C}


def sensor_axes(m: Array) -> Array:
    """``C_sb`` from the 6 small angles ``m`` (3, 2): rows are unit sensor axes in body axes."""
    rows = np.array([[1.0, m[0, 0], m[0, 1]], [m[1, 0], 1.0, m[1, 1]], [m[2, 0], m[2, 1], 1.0]])
    return rows / np.linalg.norm(rows, axis=1, keepdims=True)


def measurement_function(poly: Array, temp_C: Array, x_s: Array) -> Array:
    """``f_c(T, x)`` per axis: poly (3, 8), temperature (N,), x in sensor axes (N, 3) -> (N, 3)."""
    tp = (np.asarray(temp_C, dtype=float) - T_REF_C)[:, None]
    b0, b1, b2, s0, s1, s2, n2, n3 = poly.T
    return b0 + b1 * tp + b2 * tp**2 + (1.0 + s0 + s1 * tp + s2 * tp**2) * x_s + n2 * x_s**2 + n3 * x_s**3


def _draw_triad(rng: np.random.Generator, sig: tuple[float, ...], mis_rad: float) -> TriadTruth:
    mis = rng.standard_normal((3, 2)) * mis_rad
    poly = rng.standard_normal((3, 8)) * np.asarray(sig)[None, :]
    return TriadTruth(sensor_axes(mis), mis, poly)


def draw_sensor_truth(grade: ImuGrade, rng: np.random.Generator) -> SensorTruth:
    """Draw the constant sensor errors of ``grade`` (always the same number of draws)."""
    g, mg, ppm = grade, 1e-3 * G0, 1e-6
    gyro = _draw_triad(rng, (g.gyro_bias_deg_s * _DEG, g.gyro_temp_bias_deg_s_per_C * _DEG,
                             g.gyro_temp_bias_deg_s_per_C2 * _DEG, g.gyro_scale_ppm * ppm,
                             g.gyro_temp_scale_ppm_per_C * ppm, g.gyro_temp_scale_ppm_per_C2 * ppm,
                             g.gyro_nonlin2_s_per_rad, g.gyro_nonlin3_s2_per_rad2),
                       g.gyro_misalignment_deg * _DEG)
    accel = _draw_triad(rng, (g.accel_bias_mg * mg, g.accel_temp_bias_mg_per_C * mg,
                              g.accel_temp_bias_mg_per_C2 * mg, g.accel_scale_ppm * ppm,
                              g.accel_temp_scale_ppm_per_C * ppm, g.accel_temp_scale_ppm_per_C2 * ppm,
                              g.accel_nonlin2_s2_per_m, g.accel_nonlin3_s4_per_m2),
                        g.accel_misalignment_deg * _DEG)
    hard = rng.standard_normal(3) * g.mag_hard_iron_uT * 1e-6
    soft = np.eye(3) + rng.standard_normal((3, 3)) * g.mag_soft_iron
    return SensorTruth(gyro, accel, hard, soft)


def gauss_markov(x0: Array, phi: float, drive: Array) -> Array:
    """``x_k = phi x_{k-1} + drive_k`` for drive (N, m) from state x0 (m,) -> (N, m), vectorised in chunks."""
    n = drive.shape[0]
    out = np.empty_like(drive)
    step = n if phi >= 1.0 else max(1, min(n, int(1.0 / max(-np.log(phi), 1e-300))))
    x = np.asarray(x0, dtype=float)
    for i in range(0, n, step):
        d = drive[i:i + step]
        p = phi ** np.arange(1, d.shape[0] + 1)[:, None]
        out[i:i + step] = p * (x + np.cumsum(d / p, axis=0))
        x = out[i + d.shape[0] - 1]
    return out


class GaussMarkov:
    """Stateful first-order Gauss-Markov vector process sampled every ``dt``."""

    def __init__(self, sigma: Array, tau_s: float, dt: float, rng: np.random.Generator):
        self.sigma = np.asarray(sigma, dtype=float)
        self.phi = float(np.exp(-dt / tau_s))
        self.rng = rng
        self.x = self.sigma * rng.standard_normal(self.sigma.size)

    def next(self, n: int) -> Array:
        """The next ``n`` samples (n, m)."""
        if not np.any(self.sigma) or n == 0:
            return np.zeros((n, self.sigma.size))
        drive = self.rng.standard_normal((n, self.sigma.size)) * self.sigma * np.sqrt(1.0 - self.phi**2)
        out = gauss_markov(self.x, self.phi, drive)
        self.x = out[-1]
        return out


class Quantiser:
    """Quantise increments, carrying the residual so that the sum is preserved."""

    def __init__(self, step: float):
        self.step, self.total, self.emitted = step, np.zeros(3), np.zeros(3)

    def __call__(self, inc: Array) -> Array:
        if self.step <= 0.0 or inc.shape[0] == 0:
            return inc
        cum = self.total + np.cumsum(inc, axis=0)
        q = np.round(cum / self.step) * self.step
        out = np.diff(np.vstack([self.emitted, q]), axis=0)
        self.total, self.emitted = cum[-1], q[-1]
        return out


class _Triad:
    """One stateful sensor triad: axes, measurement function, drift and white noise."""

    def __init__(self, truth: TriadTruth, gm_sigma: float, gm_tau_s: float, white_sqrt_s: float,
                 quant: float, dt: float, rng_gm: np.random.Generator, rng_white: np.random.Generator):
        self.truth, self.dt, self.rng_white = truth, dt, rng_white
        self.white = white_sqrt_s * np.sqrt(dt)
        self.gm = GaussMarkov(np.full(3, gm_sigma), gm_tau_s, dt, rng_gm)
        self.quant = Quantiser(quant)

    def measure(self, inc_b: Array, temp_C: Array) -> tuple[Array, Array]:
        """Measured increments (N, 3) and the total additive bias in sensor axes (N, 3)."""
        n = inc_b.shape[0]
        x_s = (inc_b / self.dt) @ self.truth.C_sb.T
        drift = self.gm.next(n)
        meas = measurement_function(self.truth.poly, temp_C, x_s) + drift
        p = self.truth.poly
        tp = (np.asarray(temp_C) - T_REF_C)[:, None]
        bias = p[:, 0] + p[:, 1] * tp + p[:, 2] * tp**2 + drift
        inc = meas * self.dt
        if self.white > 0.0:
            inc = inc + self.white * self.rng_white.standard_normal((n, 3))
        return self.quant(inc), bias


class ImuErrorModel:
    """Applies a grade's errors to exact increments, block after block (state carries over)."""

    def __init__(self, grade: ImuGrade, truth: SensorTruth, rate_hz: float, field: MagneticField,
                 rngs: dict[str, np.random.Generator]):
        dt = 1.0 / rate_hz
        g = grade
        self.grade, self.truth, self.field_n = grade, truth, field.field_n_T()
        self.gyro = _Triad(truth.gyro, g.gyro_bias_instability_deg_s * _DEG, g.gyro_bias_corr_time_s,
                           g.gyro_arw_deg_sqrt_h * _DEG / 60.0, g.gyro_quantisation_rad, dt,
                           rngs["gyro_gm"], rngs["gyro_white"])
        self.accel = _Triad(truth.accel, g.accel_bias_instability_mg * 1e-3 * G0, g.accel_bias_corr_time_s,
                            g.accel_vrw_mps_sqrt_h / 60.0, g.accel_quantisation_mps, dt,
                            rngs["accel_gm"], rngs["accel_white"])
        self.rng_mag = rngs["mag"]

    def measure(self, dtheta: Array, dv: Array, temp_C: Array) -> tuple[Array, Array, Array, Array]:
        """(dtheta_m, dv_m, gyro bias (N, 3) [rad/s], accel bias (N, 3) [m/s^2])."""
        if self.grade.is_ideal:
            return dtheta, dv, np.zeros_like(dtheta), np.zeros_like(dv)
        dth_m, bg = self.gyro.measure(dtheta, temp_C)
        dv_m, ba = self.accel.measure(dv, temp_C)
        return dth_m, dv_m, bg, ba

    def magnetometer(self, C_nb: Array) -> Array:
        """Magnetometer output [T] (N, 3) for attitudes ``C_nb`` (N, 3, 3)."""
        b_b = np.einsum("nji,j->ni", C_nb, self.field_n)
        m = b_b @ self.truth.mag_soft_iron.T + self.truth.mag_hard_iron_T
        if self.grade.mag_noise_nT > 0.0:
            m = m + self.grade.mag_noise_nT * 1e-9 * self.rng_mag.standard_normal(b_b.shape)
        return m
