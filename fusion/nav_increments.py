"""Velocity and position increments from the MRU's navigation-frame acceleration.

Problem: the GNSS smoother gives position and velocity at its epoch (5 Hz), and its
answer reaches the output one or more batches later; held at a constant velocity
from that epoch, the output misses what the vessel did since (in a seaway the
vertical velocity changes by 0.3 m/s in 0.4 s). The MRU's specific force in the
navigation frame at every IMU epoch says what it did.

``V(t)`` integrates ``a_n = f_n + g`` and ``P(t)`` integrates ``V``, sample to sample
by trapezoids, kept over the last ``keep_s``. An estimate ``(p_e, v_e)`` at ``t_e``
gives, at a later ``t``::

    v(t) = v_e + V(t) - V(t_e)
    p(t) = p_e + v_e (t - t_e) + P(t) - P(t_e) - V(t_e) (t - t_e)

Assumptions: the horizons are seconds, so the Coriolis and transport-rate terms
(below 1e-3 m/s^2 at ship speeds) are left out, and the MRU's accelerometer bias
(the smoother's) and attitude error (0.02 deg: 3.4e-3 m/s^2) integrate to
millimetres. A non-finite sample, time going backwards or a gap over ``max_gap_s``
restarts the sums; an estimate older than what is kept gets no increments.

The block path (numpy, sequential ``cumsum`` from the previous sums) and the
one-sample path (floats) make the same operations in the same order: a replay in
blocks gives the daemon's bits.
"""
from __future__ import annotations

import bisect
import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Sums = tuple[float, float, float, float, float, float]     # V north, east, down; P north, east, down
BLOCK_MIN_SAMPLES = 8       # below this the float loop is faster than numpy's per-call cost


class InertialIncrements:
    """The sums ``V`` and ``P`` at the recent IMU epochs (see module doc)."""

    def __init__(self, keep_s: float = 10.0, max_gap_s: float = 0.1) -> None:
        self.keep_s = keep_s
        self.max_gap_s = max_gap_s
        self.t: list[float] = []
        self.sums: list[Sums] = []
        self._a_prev: tuple[float, float, float] | None = None
        self.restarts = 0
        self._block: tuple[list[float], Array] | None = None     # the last block's epochs and sums (6, N)

    def add(self, t: Array, f_n: Array, a_down: Array) -> None:
        """Append IMU epochs ``t`` (N,) with ``f_n`` (N, 3) and ``a_down = f_d + g`` (N,)."""
        n = t.size
        if n == 0:
            return
        if n >= BLOCK_MIN_SAMPLES and self._a_prev is not None and self._add_block(t, f_n, a_down):
            self._trim()
            return
        self._block = None
        for ti, (an, ae, _), ad in zip(t.tolist(), f_n.tolist(), a_down.tolist()):
            self._add_one(ti, an, ae, ad)
        self._trim()

    def at(self, t: float) -> Sums | None:
        """The sums at the kept epoch ``t`` (None if it is not kept)."""
        i = bisect.bisect_left(self.t, t - 1e-9)
        if i < len(self.t) and abs(self.t[i] - t) <= 1e-9:
            return self.sums[i]
        return None

    def _restart(self, t: float, a: tuple[float, float, float] | None) -> None:
        if self.t:
            self.restarts += 1
        self.t.clear()
        self.sums.clear()
        self._a_prev = a
        if a is not None:
            self.t.append(t)
            self.sums.append((0.0, 0.0, 0.0, 0.0, 0.0, 0.0))

    def _add_one(self, t: float, an: float, ae: float, ad: float) -> None:
        a0 = self._a_prev
        finite = math.isfinite(an) and math.isfinite(ae) and math.isfinite(ad)
        if a0 is None or not finite or not self.t or not 0.0 < t - self.t[-1] <= self.max_gap_s:
            self._restart(t, (an, ae, ad) if finite else None)
            return
        h = 0.5 * (t - self.t[-1])
        vn, ve, vd, pn, pe, pd = self.sums[-1]
        wn, we, wd = vn + (a0[0] + an) * h, ve + (a0[1] + ae) * h, vd + (a0[2] + ad) * h
        self.t.append(t)
        self.sums.append((wn, we, wd, pn + (vn + wn) * h, pe + (ve + we) * h, pd + (vd + wd) * h))
        self._a_prev = (an, ae, ad)

    def _add_block(self, t: Array, f_n: Array, a_down: Array) -> bool:
        """The block at once, if every sample is good (else False: the float loop decides).

        Axis by axis, (3, N + 1) with the previous epoch in column 0: numpy's cumulative sum is
        sequential, the same additions as :meth:`_add_one`'s."""
        n = t.size
        tt = np.empty(n + 1)
        tt[0], tt[1:] = self.t[-1], t
        d = tt[1:] - tt[:-1]
        a = np.empty((3, n + 1))
        a[:, 0] = self._a_prev
        a[0:2, 1:], a[2, 1:] = f_n[:, 0:2].T, a_down
        d_min = d.min()
        if not (d_min > 0.0 and d.max() <= self.max_gap_s and np.isfinite(a).all()):
            return False
        h = 0.5 * d
        s0 = self.sums[-1]
        v = np.empty((3, n + 1))
        v[:, 0] = s0[:3]
        np.multiply(a[:, :-1] + a[:, 1:], h, out=v[:, 1:])
        vp = np.empty((6, n + 1))
        np.cumsum(v, axis=1, out=vp[0:3])
        vp[3:, 0] = s0[3:]
        np.multiply(vp[0:3, :-1] + vp[0:3, 1:], h, out=vp[3:, 1:])
        np.cumsum(vp[3:], axis=1, out=vp[3:])
        t_l = t.tolist()
        self.t.extend(t_l)
        self.sums.extend(zip(*vp[:, 1:].tolist()))
        self._a_prev = tuple(a[:, -1].tolist())  # type: ignore[assignment]
        # at() of these epochs finds each one's own entry (no two kept epochs within its 1e-9)
        self._block = (t_l, vp[:, 1:]) if d_min > 2e-9 else None
        return True

    def block_sums(self, t: list[float]) -> Array | None:
        """``at`` of each epoch ``t`` as (6, N) when they are the epochs of the last :meth:`add`, else None."""
        b = self._block
        if b is None or b[0] != t or self.t[-len(t):] != t:
            return None
        return b[1]

    def _trim(self) -> None:
        if self.t and self.t[-1] - self.t[0] > 2.0 * self.keep_s:
            k = bisect.bisect_left(self.t, self.t[-1] - self.keep_s)
            del self.t[:k]
            del self.sums[:k]
