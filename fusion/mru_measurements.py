"""Block 12's measurements: the tilt from the direction of gravity and the heading.

:class:`~seapath.fusion.mru.Mru` forms the measurements (eqs. 9-12, ``_filter_step``);
this part gates and applies them to the gyro-error Kalman filter, and says when the
core is aligned. Kept apart from the strap-down core so each reads on its own; it
works on the core's state (a mixin of :class:`~seapath.fusion.mru.Mru`).
"""
from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .types import Status

Array = NDArray[np.float64]


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class TiltNoise:
    """Block 12's tilt measurement noise at the time scale the filter averages over.

    Each tilt measurement (eq. 9, a ``T`` = 1 s mean) carries the horizontal accelerations
    the speed log, the lever arm and Coriolis do not explain: in a seaway chiefly the
    waves', narrow-band at their periods (4-25 s), 0.5 deg RMS in a beam sea. Taken as
    white noise of that variance they make the filter's sigma two to three times the true
    error, because once aligned the filter averages tens of measurements, in which an
    oscillation cancels far better than white noise does. Taken as white noise of a
    lower variance they would make the filter follow each wave while it has a short
    memory (aligning). What a filter that averages ``n`` measurements sees of the noise
    is ``n`` times the variance of ``n``-measurement means: that is estimated per axis
    for n = 1, 3, 10 and 30 s (``block_s``, longer than the longest swell period; a longer
    swell, broadband seas or manoeuvres the speed log misses keep their full weight), over
    ``window_s``, and :meth:`update` returns the one for the filter's memory now,
    ``(P + R) / P`` measurements. Each is inflated by ``1 + 1/sqrt(m)`` for the ``m``
    independent means its estimate rests on. The measurements are referred to one
    attitude first (the corrections applied since are added back), so that the filter's
    own convergence does not count as noise. The core is not aligned before the noise has
    been measured for two of the longest means (:attr:`measured`).
    """

    def __init__(self, block_s: float, window_s: float, T: float) -> None:
        n_max = max(1, int(round(block_s / T)))
        self.scales = sorted({min(n, n_max) for n in (1, 3, 10, 30)} | {n_max})
        self.window_n = max(1.0, window_s / T)
        self._z: deque[Array] = deque(maxlen=n_max)
        self._ref = np.zeros(2)            # the tilt corrections applied since the start [rad]
        self._mean = np.zeros(2)           # long mean of the referred measurements
        self._n = 0
        self._var = {n: np.zeros(2) for n in self.scales}     # n times the variance of n-means [rad^2]
        self._count = dict.fromkeys(self.scales, 0)
        self.r = np.full(2, math.inf)      # the variance returned last [rad^2]
        self._measured_n = 2 * n_max       # two means of the longest scale: the noise is measured

    @property
    def measured(self) -> bool:
        """Seen for two of the longest means: the variance at every scale rests on data."""
        return self._n >= self._measured_n

    def corrected(self, eps_tilt: Array) -> None:
        """The attitude was corrected by ``eps_tilt`` (the N, E rotations of eps_n)."""
        self._ref += eps_tilt

    def update(self, z: Array, p: Array, r0: float) -> Array:
        """Take the tilt measurement ``z`` (N, E) with the filter's variance ``p`` before it; the
        measurement's variance per axis for the filter's memory [rad^2] (``r0`` before two)."""
        zf = z + self._ref
        self._z.append(zf)
        self._n += 1
        if self._n >= 2:
            recent = np.array(self._z)
            for n in self.scales:
                if len(recent) < n:
                    break
                d = recent[-n:].mean(axis=0) - self._mean
                self._count[n] += 1
                self._var[n] += max(1.0 / self.window_n, 1.0 / self._count[n]) * (n * d * d - self._var[n])
        self._mean += max(1.0 / self.window_n, 1.0 / self._n) * (zf - self._mean)
        if self._n < 2:
            self.r = np.full(2, r0)
            return self.r
        r = np.empty(2)
        for ax in (0, 1):
            memory = (p[ax] + self.r[ax]) / p[ax] if p[ax] > 0.0 and math.isfinite(self.r[ax]) else 1.0
            n = max([m for m in self.scales if m <= memory and self._count[m] > 0] or [1])
            means = min(self._count[n], self.window_n) / n
            r[ax] = self._var[n][ax] * (1.0 + 1.0 / math.sqrt(max(means, 1.0)))
        self.r = r
        return r


class Block12Measurements:
    """The tilt and heading updates of block 12 and the alignment check (on :class:`Mru`'s state)."""

    cfg: Any
    kf: Any
    status: str
    counters: dict[str, int]
    last_nis: Array
    heading_known: bool
    aligned_at: float | None
    tilt_noise: TiltNoise
    external_until: float
    _heading_sum: float
    _heading_n: int
    _heading_var: float
    _acc_mag_n: int
    _acc_b: list[float]
    _last_heading_meas: Any

    def _update_tilt(self, z: Array, T: float, unmodelled_rad: float = 0.0) -> None:
        """Eq. (9)'s tilt ``z`` over ``T`` seconds into the filter; ``unmodelled_rad``: the tilt a
        known but uncompensated acceleration may add (a turn without a speed log)."""
        p = np.diag(self.kf.P)[0:2]
        r = np.maximum(self.tilt_noise.update(z, p, self.cfg.tilt_sigma0_rad**2),
                       self.cfg.tilt_noise_floor_rad**2) + unmodelled_rad**2
        R = np.diag(r)
        if self.status == Status.NOMINAL:
            nis = (z - self.kf.x[0:2]) ** 2 / np.array([self.kf.innovation_variance(i, r[i]) for i in (0, 1)])
            if np.any(nis > self.cfg.gate_sigma**2):
                self.counters["tilt_rejected"] += 1
                return
        self.last_nis[0:2] = self.kf.update(z, np.array([0, 1]), R)

    def _update_heading(self) -> None:
        z, r = None, None
        if self._heading_n:
            z, r = self._heading_sum / self._heading_n, self._heading_var
        elif self._acc_mag_n and math.isfinite(self.cfg.magnetic_variation_rad) and self.heading_known:
            b = self._acc_b
            z = _wrap(self.cfg.magnetic_variation_rad - math.atan2(b[1], b[0]))    # eq. (10), derived sign
            r = self.cfg.magnetic_sigma_rad**2
        self._heading_sum, self._heading_n = 0.0, 0
        if z is None or r is None:
            return
        if self.status == Status.NOMINAL and z**2 > self.cfg.gate_sigma**2 * self.kf.innovation_variance(2, r):
            self.counters["heading_rejected"] += 1
            return
        self.last_nis[2] = self.kf.update(np.array([z]), np.array([2]), np.array([[r]]))[0]

    def _check_aligned(self, t: float) -> None:
        if self.status == Status.NOMINAL:
            return
        sig = self.kf.sigma_attitude
        heading_ok = (not self._heading_aided()) or sig[2] < self.cfg.aligned_heading_sigma_rad
        # the core's own sigma rests on the tilt noise measured at its time scale (TiltNoise);
        # the GNSS smoother's (external, block 12 reset to it) on the smoother's data
        measured = self.tilt_noise.measured or t <= self.external_until
        if max(sig[0], sig[1]) < self.cfg.aligned_tilt_sigma_rad and heading_ok and measured:
            self.status = Status.NOMINAL
            self.aligned_at = t

    def _heading_aided(self) -> bool:
        return self._last_heading_meas is not None or (
            self.cfg.use_magnetometer and math.isfinite(self.cfg.magnetic_variation_rad))
