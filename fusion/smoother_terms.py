"""The smoother's terms made of the MRU's increments: start-axes velocity increments,
the antenna's lever-arm velocity, and the history of gyro rates it is fitted to.

Pure numpy on (N, 3) arrays, shared by :mod:`seapath.fusion.smoother` and its tests.
The cross products are written out as ``np.cross`` computes them (the same bits)
without its per-call set-up: they run at every state and every IMU run.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .strapdown import cross

Array = NDArray[np.float64]


def lever_velocity_b(w_ib_b: Array, R_n0b: Array, w_ie_n0: Array, lever_b: Array) -> Array:
    """Velocity of the antenna over ground relative to the IMU, in body axes [m/s] (3,).

    ``(w_ib - C_bn0 w_ie) x L``: the gyro senses the Earth rate as well, which does not move
    the antenna over the ground (7.3e-5 rad/s on an 18 m arm: 1.3 mm/s, turning with heading).
    """
    w = rate_over_ground_b(w_ib_b, R_n0b, w_ie_n0).tolist()
    return np.array(cross(w, np.asarray(lever_b, dtype=float).tolist()))     # np.cross's products, no set-up


def rate_over_ground_b(w_ib_b: Array, R_n0b: Array, w_ie_n0: Array) -> Array:
    """The body rate that moves a lever arm over the ground: the gyro's ``w_ib`` without the Earth rate (3,)."""
    return np.asarray(w_ib_b - R_n0b.T @ w_ie_n0, dtype=float)


def rotation_compensated(dtheta_b: Array, dv_b: Array) -> Array:
    """Velocity increments (N, 3) in the body axes at the start of each interval [m/s].

    gtsam's preintegration rotates each sample's specific force with the attitude at the
    start of the interval (``v += R_k a dt``), while an integrating accelerometer's ``dv``
    is summed in axes that turn by ``dtheta`` during it; the first-order rotation term of
    the sculling integral, ``dv + 1/2 dtheta x dv``, puts it in the start axes. Left out,
    the roll and pitch of a seaway appear as a tilt lagging by half a sample (0.0025 deg at
    1 deg/s of roll and 200 Hz: 0.04 mg of false wave-frequency horizontal acceleration;
    negligible at sea at 200 Hz, not at lower IMU rates or on a fast craft).
    """
    return dv_b + 0.5 * cross_rows(dtheta_b, dv_b)


def cross_rows(a: Array, b: Array) -> Array:
    """Row-wise ``a x b`` of (N, 3) arrays: the products and differences of ``np.cross``, without its set-up."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.subtract(a1 * b2, a2 * b1, out=out[:, 0])
    np.subtract(a2 * b0, a0 * b2, out=out[:, 1])
    np.subtract(a0 * b1, a1 * b0, out=out[:, 2])
    return out


class RateHistory:
    """The last ``keep`` interval-mean gyro rates and their mid-interval times, as arrays.

    Filled a run of samples at a time (:meth:`add`); ``extend`` takes ``(t, w)`` pairs.
    The times stay increasing (they are searched): rates from before the latest kept
    one (time went back) replace the history.
    """

    def __init__(self, keep: int) -> None:
        self.keep = keep
        self.t = np.empty(0)
        self.w = np.empty((0, 3))

    def add(self, t_mid: Array, w: Array) -> None:
        """Rates ``w`` (N, 3) [rad/s] centred at ``t_mid`` (N,) [s], appended in order."""
        if t_mid.size:
            back = np.flatnonzero(t_mid[1:] <= t_mid[:-1])
            if back.size:                               # time went back inside the run: its last part
                t_mid, w = t_mid[back[-1] + 1:], w[back[-1] + 1:]
            if back.size or (self.t.size and not t_mid[0] > self.t[-1]):
                self.t, self.w = self.t[:0], self.w[:0]
            self.t = np.concatenate((self.t, t_mid))[-self.keep:]
            self.w = np.concatenate((self.w, w))[-self.keep:]

    def extend(self, pairs: object) -> None:
        items = list(pairs)  # type: ignore[call-overload]
        if items:
            self.add(np.array([p[0] for p in items], dtype=float), np.array([p[1] for p in items], dtype=float))

    def __len__(self) -> int:
        return int(self.t.size)


def line_at_zero(tau: Array, y: Array) -> Array:
    """The least-squares line through the rows of ``y`` (N, 3) at abscissae ``tau`` (N,), at 0 (3,).

    Centred normal equations: ``d = tau - mean(tau)``, slope ``s = d^T y / d^T d``, value at 0
    ``mean(y) - s mean(tau)``; ``np.linalg.lstsq`` with columns (1, tau) to rounding, without its
    set-up (it runs at every state). All ``tau`` equal: the mean.
    """
    n = tau.size
    tau_mean = float(tau.sum()) / n                 # np.mean's sum and division, without its wrapper
    d = tau - tau_mean
    dd = float(d @ d)
    y_mean = y.sum(axis=0) / n
    if not dd > 0.0:
        return y_mean
    return y_mean - (d @ y) * (tau_mean / dd)


HULL_CUTOFF_HZ = 5.0       # the hull's motion is below 2 Hz; a mount's vibration above 10 Hz
HULL_KAISER_BETA = 8.0     # side lobes below -80 dB


def hull_lowpass_at_zero(tau: Array, y: Array, half_width: float) -> Array:
    """The rows of ``y`` (N, 3) at abscissae ``tau`` (N,) low-passed and taken at 0 (3,).

    A windowed sinc: cutoff ``HULL_CUTOFF_HZ``, Kaiser window (``HULL_KAISER_BETA``) of width
    ``2 half_width``, weights normalised to sum to one (a constant passes exactly, and a
    straight line too where the samples lie evenly about 0). At 0.6 s and 200 Hz it passes a
    ship's motion at 99.998 % (0.2 Hz), 99.995 % (0.5 Hz), 99.93 % (1 Hz), and at most 0.01 %
    of anything between 10 and 50 Hz. The Hann mean used before (0.38 s) passed 0.4 % of 10 Hz
    but only 99.6 % of a 5 s roll, which a lever arm fitted to the rates took up as 0.4 % of
    extra length (13 cm on 33 m of mast, beyond the disagreement test). Symmetric: no lag.
    No row inside: the nearest row.
    """
    x = tau / half_width
    inside = np.abs(x) < 1.0
    win = np.i0(HULL_KAISER_BETA * np.sqrt(np.clip(1.0 - x * x, 0.0, None))) * inside
    k = win * np.sinc(2.0 * HULL_CUTOFF_HZ * tau)
    s = float(k.sum())
    if not s > 0.0:
        return y[int(np.argmin(np.abs(tau)))] if tau.size else np.zeros(3)
    return (k @ y) / s


def first_true(mask: NDArray[np.bool_]) -> int:
    """Index of the first True of ``mask``, or its length."""
    if not mask.size:
        return 0
    k = int(mask.argmax())                          # the first maximum: the first True, if any
    return k if mask[k] else int(mask.size)
