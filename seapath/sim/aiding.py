"""Aiding-sensor error models: GNSS position/velocity, heading (dual antenna or gyrocompass), speed log.

Problem: the integrated navigation needs realistic, *reproducible* aiding with
the error structure that matters for the filters and smoothers: slowly
correlated GNSS position error, white velocity noise, outages and outliers,
heading noise and lag, a noisy speed log with a scale error.

Assumptions:

* GNSS position error per NED axis is a first-order Gauss-Markov process
  (``sigma_h_m``, ``sigma_v_m``, correlation ``corr_time_s``) plus white noise;
  the reported 1-sigma is the root-sum-square of both. Velocity error is white.
  Outages are time windows without any output (the processes keep running);
  an outlier is a fix displaced horizontally by ``outlier_m`` in a random
  direction, chosen independently with probability ``outlier_fraction``.
* Heading: white noise plus a constant bias and an optional Gauss-Markov
  drift; the gyrocompass lag is a pure delay ``delay_s`` (the simulator
  evaluates the true heading at ``t - delay_s``).
* Speed log: water-relative CG velocity in body axes (longitudinal + forward,
  transverse + starboard), times ``1 + scale_error``, plus white noise; the
  lever arm of the log transducer is ignored.
* Every process has its own random stream and draws a fixed number of values
  per epoch, so outputs do not depend on how the run is cut into blocks.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from seapath.sim.imu import offset_lla
from seapath.sim.sensors import GaussMarkov

Array = NDArray[np.float64]


@dataclass(frozen=True)
class GnssSpec:
    """GNSS receiver at the antenna: rates, error magnitudes, outages and outliers."""

    rate_hz: float = 5.0
    sigma_h_m: float = 0.5
    sigma_v_m: float = 1.0
    corr_time_s: float = 60.0
    white_h_m: float = 0.05
    white_v_m: float = 0.1
    vel_sigma_h_mps: float = 0.03
    vel_sigma_v_mps: float = 0.05
    outages_s: tuple[tuple[float, float], ...] = ()
    outlier_fraction: float = 0.0
    outlier_m: float = 20.0
    quality: int = 2
    nsat: int = 14
    hdop: float = 0.7
    talker: str = "GN"


@dataclass(frozen=True)
class HeadingSpec:
    """External true heading (talker GP: dual-antenna GNSS, HE: gyrocompass)."""

    rate_hz: float = 5.0
    sigma_deg: float = 0.05
    bias_deg: float = 0.0
    delay_s: float = 0.0
    drift_sigma_deg: float = 0.0
    drift_corr_time_s: float = 300.0
    talker: str = "GP"


@dataclass(frozen=True)
class SpeedLogSpec:
    """Doppler/EM speed log (VBW water speeds)."""

    rate_hz: float = 1.0
    sigma_mps: float = 0.05
    scale_error: float = 0.0
    talker: str = "VD"


@dataclass(frozen=True)
class GnssBlock:
    """GNSS output of one block, only epochs outside outages: (M,) or (M, 3), rad / m / m/s.

    ``sigma_ned`` and ``sigma_vel`` are the reported 1-sigma; ``outlier`` flags
    the fixes that were displaced (truth for the benchmarks).
    """

    t: Array
    lat: Array
    lon: Array
    h: Array
    sigma_ned: Array
    vel_n: Array
    sigma_vel: Array
    outlier: NDArray[np.bool_]


def in_windows(t: Array, windows: tuple[tuple[float, float], ...]) -> NDArray[np.bool_]:
    """True where ``t`` lies in any ``[start, end)`` window."""
    mask = np.zeros(t.shape, dtype=bool)
    for a, b in windows:
        mask |= (t >= a) & (t < b)
    return mask


class GnssModel:
    """Stateful GNSS error generator for one antenna."""

    def __init__(self, spec: GnssSpec, rngs: dict[str, np.random.Generator]):
        self.spec = spec
        dt = 1.0 / spec.rate_hz
        s = spec
        self.gm = GaussMarkov(np.array([s.sigma_h_m, s.sigma_h_m, s.sigma_v_m]), s.corr_time_s, dt, rngs["gnss_gm"])
        self.rng_white, self.rng_out = rngs["gnss_white"], rngs["gnss_outlier"]
        self.white = np.array([s.white_h_m, s.white_h_m, s.white_v_m])
        self.vel_sigma = np.array([s.vel_sigma_h_mps, s.vel_sigma_h_mps, s.vel_sigma_v_mps])

    def measure(self, t: Array, lat: Array, lon: Array, h: Array, vel_n: Array) -> GnssBlock:
        """Measurements from the true antenna position/velocity at epochs ``t`` (M,)."""
        n, s = t.size, self.spec
        noise = self.rng_white.standard_normal((n, 6))
        u = self.rng_out.random((n, 2))
        err = self.gm.next(n) + noise[:, :3] * self.white
        outlier = u[:, 0] < s.outlier_fraction
        ang = 2.0 * np.pi * u[:, 1]
        err[:, 0] += np.where(outlier, s.outlier_m * np.cos(ang), 0.0)
        err[:, 1] += np.where(outlier, s.outlier_m * np.sin(ang), 0.0)
        lat_m, lon_m, h_m = offset_lla(lat, lon, h, err)
        sig = np.sqrt(self.gm.sigma**2 + self.white**2)
        keep = ~in_windows(t, s.outages_s)
        return GnssBlock(t[keep], lat_m[keep], lon_m[keep], h_m[keep], np.tile(sig, (keep.sum(), 1)),
                         (vel_n + noise[:, 3:] * self.vel_sigma)[keep], np.tile(self.vel_sigma, (keep.sum(), 1)),
                         outlier[keep])


class HeadingModel:
    """Stateful heading error generator (noise, bias, Gauss-Markov drift)."""

    def __init__(self, spec: HeadingSpec, rng_noise: np.random.Generator, rng_drift: np.random.Generator):
        self.spec, self.rng = spec, rng_noise
        self.drift = GaussMarkov(np.array([np.radians(spec.drift_sigma_deg)]), spec.drift_corr_time_s,
                                 1.0 / spec.rate_hz, rng_drift)

    def measure(self, heading_true: Array) -> Array:
        """Measured heading [rad, 0..2 pi) from the (already delayed) true heading (M,)."""
        n = heading_true.size
        noise = np.radians(self.spec.sigma_deg) * self.rng.standard_normal(n)
        err = np.radians(self.spec.bias_deg) + self.drift.next(n)[:, 0] + noise
        return np.mod(heading_true + err, 2.0 * np.pi)


class SpeedLogModel:
    """Stateful speed-log error generator."""

    def __init__(self, spec: SpeedLogSpec, rng: np.random.Generator):
        self.spec, self.rng = spec, rng

    def measure(self, water_body: Array) -> Array:
        """Measured (longitudinal, transverse) [m/s] (M, 2) from the true water speeds (M, 2)."""
        noise = self.spec.sigma_mps * self.rng.standard_normal(water_body.shape)
        return water_body * (1.0 + self.spec.scale_error) + noise
