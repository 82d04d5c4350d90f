"""Block 12's measurements: the tilt from the direction of gravity and the heading.

:class:`~seapath.fusion.mru.Mru` forms the measurements (eqs. 9-12, ``_filter_step``);
this part gates and applies them to the gyro-error Kalman filter, and says when the
core is aligned. Kept apart from the strap-down core so each reads on its own; it
works on the core's state (a mixin of :class:`~seapath.fusion.mru.Mru`).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

ALIGNING = "ALIGNING"
NOMINAL = "NOMINAL"


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class Block12Measurements:
    """The tilt and heading updates of block 12 and the alignment check (on :class:`Mru`'s state)."""

    cfg: Any
    kf: Any
    status: str
    counters: dict[str, int]
    last_nis: Array
    heading_known: bool
    aligned_at: float | None
    _tilt_ms: float
    _heading_sum: float
    _heading_n: int
    _heading_var: float
    _acc_mag_n: int
    _acc_b: list[float]
    _last_heading_meas: Any

    def _update_tilt(self, z: Array, T: float) -> None:
        alpha = min(1.0, T / self.cfg.tilt_noise_window_s)
        self._tilt_ms += alpha * (float(np.mean(z**2)) - self._tilt_ms)
        r = max(self._tilt_ms, self.cfg.tilt_noise_floor_rad**2)
        R = np.eye(2) * r
        if self.status == NOMINAL:
            nis = (z - self.kf.x[0:2]) ** 2 / np.array([self.kf.innovation_variance(i, r) for i in (0, 1)])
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
        if self.status == NOMINAL and z**2 > self.cfg.gate_sigma**2 * self.kf.innovation_variance(2, r):
            self.counters["heading_rejected"] += 1
            return
        self.last_nis[2] = self.kf.update(np.array([z]), np.array([2]), np.array([[r]]))[0]

    def _check_aligned(self, t: float) -> None:
        if self.status == NOMINAL:
            return
        sig = self.kf.sigma_attitude
        heading_ok = (not self._heading_aided()) or sig[2] < self.cfg.aligned_heading_sigma_rad
        if max(sig[0], sig[1]) < self.cfg.aligned_tilt_sigma_rad and heading_ok:
            self.status = NOMINAL
            self.aligned_at = t

    def _heading_aided(self) -> bool:
        return self._last_heading_meas is not None or (
            self.cfg.use_magnetometer and math.isfinite(self.cfg.magnetic_variation_rad))
