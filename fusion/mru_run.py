"""The strap-down core's plain path over a run of samples, on local floats.

:meth:`Mru._step <seapath.fusion.mru.Mru._step>` handles every kind of sample (levelling, gaps,
non-finite input, the magnetometer); most samples of a levelled core take its plain path, and
there the per-sample calls and tuples cost more than the arithmetic. :meth:`PlainRun._run` is
that path written out in one loop, the same operations in the same order (the same bits, pinned
in ``tests/test_speed_kernels.py`` and ``tests/test_replay_speed_mru.py``), for blocks of any
size: the replay's and the daemon's one-sample blocks alike. A mixin of
:class:`~seapath.fusion.mru.Mru`: it works on the core's state.
"""
from __future__ import annotations

import math
from typing import Any, Callable

from .mru_block import BlockBuilder
from .strapdown import Quat, Vec


class PlainRun:
    """:meth:`_run` (on :class:`~seapath.fusion.mru.Mru`'s state)."""

    cfg: Any
    counters: dict[str, int]
    status: str
    q: Quat
    t_prev: float | None
    bias_b: list[float]
    accel_bias_b: Any
    _levelled: bool
    _g: float
    _w_in: Vec
    _dtheta_prev: Vec
    _dtheta_prev2: Vec
    _dv_prev: Vec
    _acc_f: list[float]
    _acc_time: float
    _acc_n: int
    _kf_pending: Any
    _w_prev: Any
    _filter_step: Callable[[float, Vec], None]

    def _run(self, t: list[float], dth: list[list[float]], dv: list[list[float]], i: int, out: BlockBuilder) -> int:
        """:meth:`_step` for the samples from ``i`` on that take its plain path; returns the next sample.

        The plain path: levelled, no magnetometer, finite increments, ``0 < dt <= max_gap_s``. The
        run ends after a sample where a filter step falls due (it runs, or waits at the block's last
        sample, as in :meth:`_step`: the next samples use its corrections). The loop is :meth:`_step`,
        :func:`~seapath.fusion.strapdown.strapdown_step`, :meth:`_accumulate` and
        :func:`~seapath.fusion.strapdown.quat_to_euler` written out on local floats, the same
        operations in the same order, so the bits are the same (``tests/test_speed_kernels.py``);
        at 200 Hz their calls and tuples cost more than the arithmetic.
        """
        if not self._levelled or self.t_prev is None:
            return i
        n = len(t)
        max_gap, due_at, g, status = self.cfg.max_gap_s, self.cfg.kf_interval_s - 1e-9, self._g, self.status
        b0, b1, b2 = self.bias_b
        c0, c1, c2 = self.accel_bias_b
        o0, o1, o2 = self._w_in
        w, x, y, z = self.q
        p0, p1, p2 = self._dtheta_prev
        r0, r1, r2 = self._dtheta_prev2
        u0, u1, u2 = self._dv_prev
        s0, s1, s2 = self._acc_f
        acc_time, t_prev = self._acc_time, self.t_prev
        values, sqrt, atan2, asin, tau = out.values, math.sqrt, math.atan2, math.asin, 2.0 * math.pi
        k1, k2 = 7.0 / 60.0, 1.0 / 60.0
        wb0 = wb1 = wb2 = pb0 = pb1 = pb2 = 0.0
        k = i
        while k < n:
            tk = t[k]
            dt = tk - t_prev
            e0, e1, e2 = dth[k]
            v0, v1, v2 = dv[k]
            chk = e0 + e1 + e2 + v0 + v1 + v2
            if not (0.0 < dt <= max_gap and chk - chk == 0.0):
                break                       # not the plain path (or a sum that overflows): _step decides
            d0, d1, d2 = e0 - b0 * dt, e1 - b1 * dt, e2 - b2 * dt                 # block 7
            v0, v1, v2 = v0 - c0 * dt, v1 - c1 * dt, v2 - c2 * dt
            # eq. (8) and block 8 (_coning_sculling), the rotation to n with the attitude at the start
            f0 = d0 + k1 * (p1 * d2 - p2 * d1) - k2 * (r1 * d2 - r2 * d1)
            f1 = d1 + k1 * (p2 * d0 - p0 * d2) - k2 * (r2 * d0 - r0 * d2)
            f2 = d2 + k1 * (p0 * d1 - p1 * d0) - k2 * (r0 * d1 - r1 * d0)
            h0 = v0 + 0.5 * (d1 * v2 - d2 * v1) + ((p1 * v2 - p2 * v1) + (u1 * d2 - u2 * d1)) / 12.0
            h1 = v1 + 0.5 * (d2 * v0 - d0 * v2) + ((p2 * v0 - p0 * v2) + (u2 * d0 - u0 * d2)) / 12.0
            h2 = v2 + 0.5 * (d0 * v1 - d1 * v0) + ((p0 * v1 - p1 * v0) + (u0 * d1 - u1 * d0)) / 12.0
            tx = 2.0 * (y * h2 - z * h1)
            ty = 2.0 * (z * h0 - x * h2)
            tz = 2.0 * (x * h1 - y * h0)
            inv = 1.0 / dt
            fn0 = (h0 + w * tx + y * tz - z * ty) * inv
            fn1 = (h1 + w * ty + z * tx - x * tz) * inv
            fn2 = (h2 + w * tz + x * ty - y * tx) * inv
            # eq. (7): the body rotation, then the navigation frame's, normalised
            a2 = 0.25 * (f0 * f0 + f1 * f1 + f2 * f2)
            c = 1.0 - 0.5 * a2
            sa = 0.5 * (1.0 - a2 / 6.0)
            q1, q2, q3 = sa * f0, sa * f1, sa * f2
            qw = w * c - x * q1 - y * q2 - z * q3
            qx = w * q1 + x * c + y * q3 - z * q2
            qy = w * q2 - x * q3 + y * c + z * q1
            qz = w * q3 + x * q2 - y * q1 + z * c
            z0, z1, z2 = o0 * dt, o1 * dt, o2 * dt
            if z0 or z1 or z2:
                n0, n1, n2 = -z0, -z1, -z2
                a2 = 0.25 * (n0 * n0 + n1 * n1 + n2 * n2)
                c = 1.0 - 0.5 * a2
                sa = 0.5 * (1.0 - a2 / 6.0)
                q1, q2, q3 = sa * n0, sa * n1, sa * n2
                qw, qx, qy, qz = (c * qw - q1 * qx - q2 * qy - q3 * qz, c * qx + q1 * qw + q2 * qz - q3 * qy,
                                  c * qy - q1 * qz + q2 * qw + q3 * qx, c * qz + q1 * qy - q2 * qx + q3 * qw)
            nq = sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            if qw < 0.0:
                nq = -nq
            w, x, y, z = qw / nq, qx / nq, qy / nq, qz / nq
            s0 += fn0 * dt                                                          # _accumulate
            s1 += fn1 * dt
            s2 += fn2 * dt
            acc_time += dt
            pb0, pb1, pb2 = wb0, wb1, wb2
            wb0, wb1, wb2 = d0 * inv, d1 * inv, d2 * inv
            sp = -(2.0 * (x * z - w * y))                                           # quat_to_euler
            values += (atan2(2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)),
                       asin(sp if -1.0 <= sp <= 1.0 else max(-1.0, min(1.0, sp))),
                       atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z)) % tau,
                       wb0, wb1, wb2, fn0, fn1, fn2, fn2 + g)
            r0, r1, r2, p0, p1, p2, u0, u1, u2 = p0, p1, p2, d0, d1, d2, v0, v1, v2
            t_prev = tk
            k += 1
            if acc_time >= due_at:
                break
        m = k - i
        if m == 0:
            return i
        out.status += [status] * m
        self.counters["imu_samples"] += m
        self._acc_n += m
        self.q, self.t_prev, self._acc_time, self._acc_f = (w, x, y, z), t_prev, acc_time, [s0, s1, s2]
        self._dtheta_prev, self._dtheta_prev2, self._dv_prev = (p0, p1, p2), (r0, r1, r2), (u0, u1, u2)
        w_b = (wb0, wb1, wb2)
        if acc_time >= due_at:
            if k == n:                      # the block's last sample: the step waits (see _step)
                self._kf_pending = (t_prev, w_b)
            else:
                if m > 1:
                    self._w_prev = (pb0, pb1, pb2)
                self._filter_step(t_prev, w_b)
        self._w_prev = w_b
        return k
