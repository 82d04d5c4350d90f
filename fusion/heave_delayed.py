"""Delayed heave: a zero-phase, two-sided heave estimate with a fixed delay, and the divergence alarm.

Problem: the real-time heave (:mod:`seapath.fusion.heave`) must be causal, so its
high pass trades phase error against noise and settles for minutes after a
disturbance. Echo-sounder data is usually processed later, so a surveyor can
accept a heave that is ``delay_s`` (100-200 s) late in exchange for no phase
error and a much lower noise: each epoch is estimated from the acceleration
``delay_s`` before *and* after it. The estimate is output with its own time
stamp, the epoch it refers to (``t - delay_s``), and compared with the
real-time heave at that epoch to raise a divergence alarm.

Assumptions: ``a_d`` [m/s^2, + down, gravity removed] is the interval mean of
the vertical kinematic acceleration over ``(t_prev, t]`` (what the MRU gives);
sample intervals are at most ``max_gap_s``; longer gaps and non-finite samples
leave the bins they cover empty, and every output whose window touches an empty
bin is NaN (unknown, not zero). The first output appears ``2 delay_s`` after
the start: the window must be full.

Design
------
1. Integrate and dump into bins of ``bin_s`` (0.1 s) on the absolute time grid
   ``k bin_s``: each bin holds the mean acceleration over its covered time
   (exact, from the cumulative velocity, also for samples that straddle an
   edge). The bin mean has the response ``sinc(omega bin_s / 2)`` about the bin
   centre (zero phase); the FIR divides it out.
2. A symmetric FIR of ``2 M + 1`` taps, ``M bin_s <= delay_s - 3 bin_s``, with
   the target response

       H_x(omega) = -W(omega) / omega^2,    W = r^(2n) / (1 + r^(2n)),  r = omega T_lo / (2 pi)

   i.e. a double integrator (``x = -a / omega^2`` for a sinusoid) behind the
   squared magnitude of an ``n``-th order Butterworth high pass at the period
   ``T_lo``: real and even, so zero phase. ``n = 6`` (``ORDER``) and
   ``T_lo = delay_s / DELAY_PER_CUTOFF`` (3.75: the impulse response of the
   sharpest pole has decayed to < 1e-3 within the half-window). The taps are
   the inverse FFT of ``H_x`` on a fine grid, truncated with a cosine taper on
   the outer 30 %, then corrected so that ``sum h = sum j^2 h = 0``: a constant
   acceleration bias and a bias drifting linearly or quadratically give exactly
   zero heave (``sum j h = 0`` by symmetry). The heave rate uses
   ``H_v = j omega H_x`` (odd taps, corrected so that ``sum j h = sum j^3 h = 0``).
3. The output at the bin centres is interpolated to ``t - delay_s`` by a
   4-point Lagrange cubic (error ``~(omega bin_s)^4 / 24``: 2.5e-5 at 4 s).

Resulting response (``delay_s = 150``: ``T_lo = 40 s``; pinned in the tests):
``|x_hat / x - 1| <= 1 %`` for wave periods 2-27 s (phase 0 by construction: the
FIR is symmetric about the epoch), ``W`` halves the heave at 40 s and removes
everything beyond ~80 s. White acceleration noise of one-sided density ``S_a``
gives a heave noise of about ``sqrt(S_a / (2 pi) / (3 omega_lo^3))``: 4 mm for the
simulator's MEMS accelerometer (85 ug/sqrt(Hz)), against 7 cm for the real-time
filter at an 18 s heave period. ``delay_s = 100`` reproduces periods up to
about 18 s within 1 %, ``delay_s = 200`` up to about 37 s.

Divergence: :class:`DivergenceMonitor` keeps the exponentially weighted RMS (time
constant ``DIVERGENCE_TIME_S``) of real-time minus delayed heave at the delayed
epochs where both are valid, and raises the alarm when it exceeds the limit
(cleared below ``DIVERGENCE_CLEAR`` of it). Like the delayed heave, it refers to
the epoch ``t - delay_s``.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

ORDER = 6                       # Butterworth order of the zero-phase high pass W
DELAY_PER_CUTOFF = 3.75         # delay_s / T_lo
TAPER = 0.3                     # outer fraction of the half-window with a cosine taper
DELAY_RANGE_S = (20.0, 600.0)
DIVERGENCE_TIME_S = 60.0        # time constant of the RMS difference
DIVERGENCE_MIN_S = 10.0         # no alarm before this much compared data
DIVERGENCE_CLEAR = 0.8          # alarm clears below this fraction of the limit
_NFFT = 2**18
_EMPTY = np.zeros(0)
_EMPTY.flags.writeable = False


def target_response(omega: Array, cutoff_period_s: float) -> Array:
    """``W(omega)``: squared magnitude of the ``ORDER``-th order Butterworth high pass at ``cutoff_period_s``."""
    r2n = (np.abs(omega) * cutoff_period_s / (2.0 * math.pi)) ** (2 * ORDER)
    return r2n / (1.0 + r2n)


def _taper(j: Array, m: int) -> Array:
    x = np.abs(j) / m
    edge = 1.0 - TAPER
    return np.where(x < edge, 1.0, 0.5 * (1.0 + np.cos(math.pi * (x - edge) / TAPER)))


def _remove_moments(h: Array, j: Array, win: Array, powers: tuple[int, int]) -> Array:
    """``h - (c0 j^p0 + c1 j^p1) win`` with ``c`` such that ``sum j^p h = 0`` for both powers."""
    basis = [win * j.astype(float) ** p for p in powers]
    a = np.array([[np.sum(j.astype(float) ** p * b) for b in basis] for p in powers])
    rhs = np.array([np.sum(j.astype(float) ** p * h) for p in powers])
    c = np.linalg.solve(a, rhs)
    return h - c[0] * basis[0] - c[1] * basis[1]


def design_fir(delay_s: float, bin_s: float = 0.1) -> tuple[Array, Array]:
    """Taps ``(h_x, h_v)``, each (2M+1,) for ``j = -M..M``: ``x_k = sum_j h_j a_(k-j)`` [m per m/s^2].

    ``h_x`` gives the heave at bin ``k`` (+ down, like ``a``), ``h_v`` the heave
    rate; see the module docstring for the target response and corrections.
    """
    m = int(math.floor(delay_s / bin_s - 3.0 + 1e-9))
    omega = 2.0 * math.pi * np.fft.fftfreq(_NFFT, bin_s)
    safe = np.where(omega == 0.0, 1.0, omega)
    h_x_f = np.where(omega == 0.0, 0.0, -target_response(omega, delay_s / DELAY_PER_CUTOFF) / safe**2)
    h_x_f = h_x_f / np.sinc(omega * bin_s / (2.0 * math.pi))
    j = np.arange(-m, m + 1)
    win = _taper(j, m)
    h_x = np.real(np.fft.ifft(h_x_f))[j % _NFFT] * win
    h_v = np.real(np.fft.ifft(1j * omega * h_x_f))[j % _NFFT] * win
    return _remove_moments(h_x, j, win, (0, 2)), _remove_moments(h_v, j, win, (1, 3))


def fir_response(h: Array, wave_period_s: float, bin_s: float = 0.1) -> complex:
    """Complex response of taps ``h`` (from :func:`design_fir`) times the bin mean, per unit acceleration."""
    omega = 2.0 * math.pi / wave_period_s
    m = (h.size - 1) // 2
    j = np.arange(-m, m + 1)
    return complex(np.sum(h * np.exp(-1j * omega * j * bin_s)) * np.sinc(omega * bin_s / (2.0 * math.pi)))


def frequency_response(wave_period_s: float, delay_s: float = 150.0, bin_s: float = 0.1) -> complex:
    """``x_hat / x`` of the delayed heave for a sinusoidal heave (1 + 0j is perfect; phase 0 by design)."""
    h_x, _ = design_fir(delay_s, bin_s)
    omega = 2.0 * math.pi / wave_period_s
    return -omega * omega * fir_response(h_x, wave_period_s, bin_s)


def _weights(f):  # type: ignore[no-untyped-def]
    """Weights of the 4-point Lagrange cubic through the points at ``-1, 0, 1, 2``, at fraction ``f``.

    ``-f (f - 1) (f - 2) / 6``, ``(f + 1) (f - 1) (f - 2) / 2``, ``(f + 1) f (f - 2) / 2`` (subtracted) and
    ``(f + 1) f (f - 1) / 6``, each product from the left, the common factors once; floats or arrays alike,
    once for the heave and its rate.
    """
    f_p, f_m, f_m2 = f + 1.0, f - 1.0, f - 2.0
    f_pf = f_p * f
    return -f * f_m * f_m2 / 6.0, f_p * f_m * f_m2 / 2.0, f_pf * f_m2 / 2.0, f_pf * f_m / 6.0


def _lagrange4_pair(x: Array, v: Array, u: Array) -> tuple[Array, Array]:
    """Cubic Lagrange interpolation of two uniform series of one length at fractional indices ``u`` (NaN outside)."""
    i = np.floor(u).astype(int)
    ok = (i >= 1) & (i + 2 < x.size) & np.isfinite(u)
    if ok.all():
        return _cubic_pair(u - i, i, x, v)
    out_x, out_v = np.full(u.shape, math.nan), np.full(u.shape, math.nan)
    if ok.any():
        i = i[ok]
        out_x[ok], out_v[ok] = _cubic_pair(u[ok] - i, i, x, v)
    return out_x, out_v


def _cubic_pair(f: Array, i: Array, x: Array, v: Array) -> tuple[Array, Array]:
    """The cubic (:func:`_weights`) of ``x`` and of ``v`` through the samples ``i - 1 .. i + 2``, at fractions ``f``."""
    w0, w1, w2, w3 = _weights(f)
    i0, i2, i3 = i - 1, i + 1, i + 2
    return (w0 * x[i0] + w1 * x[i] - w2 * x[i2] + w3 * x[i3],
            w0 * v[i0] + w1 * v[i] - w2 * v[i2] + w3 * v[i3])


def interp_between(x: float, x0: float, x1: float, f0: float, f1: float) -> float:
    """``np.interp`` at ``x0 <= x < x1`` from the knots ``(x0, f0)``, ``(x1, f1)``: numpy's arithmetic, bit for bit."""
    if x0 == x:
        return f0
    slope = (f1 - f0) / (x1 - x0)
    y = slope * (x - x0) + f0
    if y != y:                                           # numpy's fallback from the other knot
        y = slope * (x - x1) + f1
        if y != y and f0 == f1:
            y = f0
    return y


SMALL_BLOCK = 32                 # blocks up to this many epochs take the per-sample (pure Python) paths
BINNING_BLOCKS = 4               # the binning's per-sample path up to this many SMALL_BLOCK (measured: half
                                 # the time of the array path at 40 epochs, even at about 200)


class DelayedHeave:
    """Two-sided heave and heave rate [m, m/s, + down] at ``t - delay_s`` (see the module docstring).

    ``update(t, a_down)`` takes a block of IMU epochs and returns, per epoch,
    ``(t - delay_s, heave, heave_rate)``; heave and rate are NaN until the window
    around ``t - delay_s`` is full of valid data.
    """

    def __init__(self, delay_s: float = 150.0, bin_s: float = 0.1, max_gap_s: float = 0.5) -> None:
        lo, hi = DELAY_RANGE_S
        if not lo <= delay_s <= hi:
            raise ValueError(f"DelayedHeave.delay_s: expected a number in [{lo}, {hi}], found {delay_s!r}")
        if not 0.0 < bin_s <= 0.25 or not 0.0 < max_gap_s <= 10.0:
            raise ValueError(f"DelayedHeave: expected 0 < bin_s <= 0.25 and 0 < max_gap_s <= 10, "
                             f"found {bin_s!r}, {max_gap_s!r}")
        self.delay_s, self.bin_s, self.max_gap_s = float(delay_s), float(bin_s), float(max_gap_s)
        self.h_x, self.h_v = design_fir(self.delay_s, self.bin_s)
        self.m = (self.h_x.size - 1) // 2
        # np.convolve(a, h) is np.correlate(a, h reversed), the same arithmetic: reversed once here, not per bin
        self._h_x_rev, self._h_v_rev = self.h_x[::-1].copy(), self.h_v[::-1].copy()
        self.reset()

    @property
    def cutoff_period_s(self) -> float:
        """``T_lo``: the period at which the delayed heave is halved [s]."""
        return self.delay_s / DELAY_PER_CUTOFF

    def reset(self) -> None:
        """Forget all data (the next output is ``2 delay_s`` away)."""
        self._t_last: float | None = None
        self._k_open = 0                       # index of the bin being filled
        self._open_v = self._open_c = 0.0      # its velocity increment and covered time so far
        self._acc = np.zeros(0)                # complete bin means, bins k_acc0 ...
        self._k_acc0 = 0
        self._x = np.zeros(0)                  # outputs at bin centres, bins k_out0 ...
        self._v = np.zeros(0)
        self._k_out0 = 0
        self.new_outputs = np.zeros(0)         # heave at the bins completed by the last update,
        self.new_outputs_k0 = 0                # from this bin index (known when bin k + m completes)
        self.new_bins = np.zeros(0)            # bin means completed by the last update, from bin index:
        self.new_bins_k0 = 0

    def update(self, t: Array, a_down: Array) -> tuple[Array, Array, Array]:
        """Push a block; return ``(t_delayed, heave, heave_rate)`` (N,) for the epochs ``t - delay_s``."""
        t = np.asarray(t, dtype=float)
        self.new_outputs, self.new_bins = _EMPTY, _EMPTY
        if t.size:
            self._push(t, np.asarray(a_down, dtype=float))
        t_del = t - self.delay_s
        x, v = self.at(t_del)
        if t.size:
            self._trim_outputs(float(t_del[-1]))
        return t_del, x, v

    def _trim_outputs(self, t_epoch: float) -> None:
        """Drop outputs more than a few bins before ``t_epoch`` (the next block starts after it)."""
        cut = int(math.floor(t_epoch / self.bin_s)) - 4 - self._k_out0
        if cut > 256:
            self._x, self._v, self._k_out0 = self._x[cut:], self._v[cut:], self._k_out0 + cut

    def at(self, t_epoch: Array) -> tuple[Array, Array]:
        """Delayed heave and rate at epochs already computed (NaN elsewhere)."""
        t_epoch = np.asarray(t_epoch, dtype=float)
        if t_epoch.size <= SMALL_BLOCK and t_epoch.ndim == 1:
            return self._at_small(t_epoch.tolist())
        return _lagrange4_pair(self._x, self._v, (t_epoch / self.bin_s - 0.5) - self._k_out0)

    def _at_small(self, t_epoch: list[float]) -> tuple[Array, Array]:
        """:meth:`at` epoch by epoch, the arithmetic of :func:`_lagrange4_pair` on floats (no array overhead)."""
        b, k0, xs, vs = self.bin_s, self._k_out0, self._x, self._v
        last = xs.size - 3
        out_x, out_v = [], []
        for te in t_epoch:
            u = (te / b - 0.5) - k0
            i = math.floor(u) if u - u == 0.0 else 0          # 0 (outside) for nan or inf
            if 1 <= i <= last:
                w0, w1, w2, w3 = _weights(u - i)
                x0, x1, x2, x3 = xs[i - 1:i + 3].tolist()
                v0, v1, v2, v3 = vs[i - 1:i + 3].tolist()
                out_x.append(w0 * x0 + w1 * x1 - w2 * x2 + w3 * x3)
                out_v.append(w0 * v0 + w1 * v1 - w2 * v2 + w3 * v3)
            else:
                out_x.append(math.nan)
                out_v.append(math.nan)
        return np.array(out_x), np.array(out_v)

    # -- binning ------------------------------------------------------------------------
    def _push(self, t: Array, a: Array) -> None:
        if self._t_last is None:
            self._t_last = float(t[0])
            self._k_open = int(math.floor(self._t_last / self.bin_s))
            self._k_acc0 = self._k_out0 = self._k_open
            t, a = t[1:], a[1:]
            if t.size == 0:
                return
        if t[0] - self._t_last > 2.0 * self.delay_s:      # a long outage: start over
            self.reset()
            return self._push(t, a)
        if t.size <= BINNING_BLOCKS * SMALL_BLOCK and self._push_small(t.tolist(), a.tolist()):
            return None
        t_prev = np.concatenate([[self._t_last], t[:-1]])
        dt = t - t_prev
        good = np.isfinite(a) & (dt > 0.0) & (dt <= self.max_gap_s)
        knots = np.concatenate([[self._t_last], t])
        cum_v = np.concatenate([[0.0], np.cumsum(np.where(good, a * dt, 0.0))])
        cum_c = np.concatenate([[0.0], np.cumsum(np.where(good, dt, 0.0))])
        k_end = int(math.floor(t[-1] / self.bin_s))       # bins before k_end are complete
        edges = np.arange(self._k_open + 1, k_end + 1) * self.bin_s
        v_e, c_e = np.interp(edges, knots, cum_v), np.interp(edges, knots, cum_c)
        dv = np.diff(np.concatenate([[-self._open_v], v_e]))
        dc = np.diff(np.concatenate([[-self._open_c], c_e]))
        if edges.size:
            self._open_v, self._open_c = cum_v[-1] - v_e[-1], cum_c[-1] - c_e[-1]
        else:
            self._open_v, self._open_c = self._open_v + cum_v[-1], self._open_c + cum_c[-1]
        self._k_open = k_end
        self._t_last = float(t[-1])
        with np.errstate(invalid="ignore", divide="ignore"):
            means = np.where(dc >= 0.5 * self.bin_s, dv / dc, math.nan)
        if means.size:
            self._filter(means)

    def _push_small(self, t: list[float], a: list[float]) -> bool:
        """:meth:`_push` sample by sample, the same arithmetic without array overhead; False (nothing done)
        unless the epochs strictly increase (np.interp's knots).

        Each bin edge is interpolated between the two knots around it as they pass (the edges and the
        knots both increase), which is where ``np.interp`` on all the knots would look.
        """
        b, gap, isfinite = self.bin_s, self.max_gap_s, math.isfinite
        if not isfinite(t[-1]):
            return False
        k, k_end = self._k_open + 1, math.floor(t[-1] / b)
        edge = k * b
        t0, t_first, sv, sc = self._t_last, self._t_last, 0.0, 0.0
        v_e, c_e = -self._open_v, -self._open_c           # the open bin's start on the cumulative scale
        means = []
        for ti, ai in zip(t, a):
            dt = ti - t0
            if not dt > 0.0:
                return False
            v0, c0 = sv, sc
            if dt <= gap and isfinite(ai):
                sv += ai * dt
                sc += dt
            while edge < ti and k <= k_end:                # each bin completed inside (t0, ti]
                if edge < t_first:                         # np.interp left of the first knot
                    v, c = v0, c0
                else:
                    v, c = interp_between(edge, t0, ti, v0, sv), interp_between(edge, t0, ti, c0, sc)
                means.append((v - v_e) / (c - c_e) if c - c_e >= 0.5 * b else math.nan)
                v_e, c_e, k = v, c, k + 1
                edge = k * b
            t0 = ti
        for _ in range(k, k_end + 1):                      # edges at or after the last knot: its values
            means.append((sv - v_e) / (sc - c_e) if sc - c_e >= 0.5 * b else math.nan)
            v_e, c_e = sv, sc
        if means:
            self._open_v, self._open_c = sv - v_e, sc - c_e
        else:
            self._open_v, self._open_c = self._open_v + sv, self._open_c + sc
        self._k_open, self._t_last = k_end, t[-1]
        if means:
            self._filter(np.array(means))
        return True

    # -- FIR ----------------------------------------------------------------------------
    def _filter(self, means: Array) -> None:
        """Append complete bins; compute every output whose window is now complete; trim buffers."""
        self.new_outputs = np.zeros(0)
        self.new_bins, self.new_bins_k0 = means, self._k_acc0 + self._acc.size
        self._acc = np.concatenate([self._acc, means])
        m = self.m
        k_first = self._k_out0 + self._x.size              # next output bin
        k_last = self._k_acc0 + self._acc.size - 1 - m     # last output bin with a full window
        if k_last >= k_first:
            i0 = k_first - m - self._k_acc0
            if i0 < 0:                                     # before the window is full: unknown
                pad = np.full(-i0, math.nan)
                self._acc, self._k_acc0, i0 = np.concatenate([pad, self._acc]), self._k_acc0 + i0, 0
            seg = self._acc[i0:i0 + (k_last - k_first) + 2 * m + 1]
            self.new_outputs, self.new_outputs_k0 = np.correlate(seg, self._h_x_rev, mode="valid"), k_first
            self._x = np.concatenate([self._x, self.new_outputs])
            self._v = np.concatenate([self._v, np.correlate(seg, self._h_v_rev, mode="valid")])
        keep_acc = 2 * m + 8
        if self._acc.size > 2 * keep_acc:
            cut = self._acc.size - keep_acc
            self._acc, self._k_acc0 = self._acc[cut:], self._k_acc0 + cut


class DivergenceMonitor:
    """Alarm when real-time and delayed heave disagree: RMS difference above ``limit_m``.

    ``update(rt, delayed)`` takes both at the same (delayed) epochs, with NaN
    where either is not valid (not settled), and returns per epoch the RMS
    difference [m] and the alarm flag.
    """

    def __init__(self, limit_m: float = 0.25, time_constant_s: float = DIVERGENCE_TIME_S) -> None:
        if not (0.0 < limit_m < math.inf and 0.0 < time_constant_s < math.inf):
            raise ValueError(f"DivergenceMonitor: expected limit_m > 0 and time_constant_s > 0, "
                             f"found {limit_m!r}, {time_constant_s!r}")
        self.limit_m, self.time_constant_s = float(limit_m), float(time_constant_s)
        self.reset()

    def reset(self) -> None:
        self._ms = 0.0
        self._seen_s = 0.0
        self._t_prev: float | None = None
        self.alarm = False

    @property
    def rms_m(self) -> float:
        """Current RMS difference [m]; NaN before any comparison."""
        return math.sqrt(self._ms) if self._seen_s > 0.0 else math.nan

    def update(self, t: Array, rt: Array, delayed: Array) -> tuple[Array, Array]:
        """Epochs ``t`` (N,), real-time and delayed heave (N,) at them -> (RMS difference, alarm) (N,).

        One loop over the epochs with the state in locals (it runs for every IMU epoch).
        """
        t_prev, seen, ms, alarm, tc, limit = self._t_prev, self._seen_s, self._ms, self.alarm, \
            self.time_constant_s, self.limit_m
        rms_out, alarm_out, isfinite, sqrt = [], [], math.isfinite, math.sqrt
        for ti, diff in zip(np.asarray(t).tolist(), (np.asarray(rt) - np.asarray(delayed)).tolist()):
            dt = 0.0 if t_prev is None else ti - t_prev
            t_prev = ti
            if isfinite(diff) and 0.0 < dt <= 1.0:
                seen += dt
                ms += dt / min(tc, seen) * (diff * diff - ms)
                if seen >= DIVERGENCE_MIN_S:
                    rms = sqrt(ms)
                    if rms > limit:
                        alarm = True
                    elif rms < DIVERGENCE_CLEAR * limit:
                        alarm = False
            rms_out.append(sqrt(ms) if seen > 0.0 else math.nan)
            alarm_out.append(alarm)
        self._t_prev, self._seen_s, self._ms, self.alarm = t_prev, seen, ms, alarm
        return np.array(rms_out, dtype=float), np.array(alarm_out, dtype=bool)

