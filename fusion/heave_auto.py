"""Auto mode of the real-time heave: adapt to the measured sea, using the delayed heave.

Problem: any causal heave filter trades the distortion of long waves against
accelerometer noise and bias drift, which a double integration amplifies by
``1 / omega^4``. The best trade depends on the sea. With a MEMS accelerometer
(85 ug/sqrt(Hz), 0.05 mg bias instability) the fixed complementary filter of
:mod:`seapath.fusion.heave` cannot hold 5 cm in a long sea: at an 18 s heave
period its error is ~12 cm (the simulator's MEMS grade, any sea), mostly bias
drift amplified in its inversion zone below ``T_c``; at the best period for the
sea it is still 6-8 cm in a 14 s sea. Knowing the sea spectrum removes that limit: an estimator
that passes only what the sea contains rejects the rest. The delayed heave
(:mod:`seapath.fusion.heave_delayed`) measures that spectrum: it has no phase
error and ~4 mm of noise.

Assumptions: the sea is stationary over ``AUTO_WINDOW_S`` (10 min) and the
heave has no energy beyond the periods the delayed heave passes (about
``delay / 5.5``, 27 s at the default delay); the accelerometer white noise ``S_a``
is the datasheet value. A sea that changes (a new swell) is followed within
about ``delay + AUTO_WINDOW_S / 2`` and shows meanwhile as a divergence between
real-time and delayed heave.

What it computes, every ``AUTO_UPDATE_S`` of delayed heave:

1. ``P(f)``: the one-sided Welch spectrum [m^2/Hz] of the last ``AUTO_WINDOW_S``
   of delayed heave, decimated to 2 Hz (Hann segments of ``AUTO_SEGMENT_S``, 50 %
   overlap).
2. The heave period of the complementary filter of least predicted error,
   ``e^2(p) = sum P |G_p - 1|^2 df + S_a / (2 pi) K(zeta) / omega_c(p)^3``,
   reported (``period_s``, ``predicted_error_m``) as advice for a manual setting;
   the running filter keeps its configured period, so that a period change never
   depends on where a block of epochs ends.
3. The causal Wiener filter from the 0.1 s bin means ``a_k`` of the delayed heave
   (:class:`~seapath.fusion.heave_delayed.DelayedHeave` bins) to the heave at the
   end of each bin. Per bin, ``a_k = B(omega) x + n_k`` with
   ``B = -omega^2 sinc(omega dt / 2) exp(-j omega dt / 2)`` (the bin mean lags its
   end by half a bin), ``x`` of two-sided spectrum ``S_x = P / 2`` plus a floor of
   ``AUTO_FLOOR`` times its peak, flat up to 30 s and falling as ``f^-5`` above the
   peak (so that a component the estimate has missed is attenuated, not removed),
   and ``n`` of spectrum ``S_n = S_a / 2 (1 + (omega_b / omega)^2) (1 + (f /
   AUTO_SMOOTH_HZ)^4)`` (white noise; a random-walk bias, corner
   ``AUTO_BIAS_PERIOD_S``, which forces zero gain at DC; a weight that keeps the
   gain off the noise above 0.5 Hz, else the optimum lets through centimetres of
   bin-to-bin jitter for a negligible gain in RMS) plus, for surge and sway, a slow
   tilt error ``g^2 2 sigma^2 tau / (1 + (omega tau)^2)`` (``TILT_SIGMA_RAD``,
   ``TILT_TIME_S``: the MRU's attitude error as seen on the simulator). With the
   minimum-phase factor ``Phi_aa = |B|^2 S_x + S_n = Psi Psi*`` (cepstrum on an
   FFT grid) the optimal causal filter is

       H_x = [S_x B* / Psi*]_+ / Psi,        H_v = [j omega S_x B* / Psi*]_+ / Psi,

   ``[.]_+`` the causal part. The taps are truncated at ``AUTO_FIR_S`` (300 s, the
   impulse response has < 1e-3 of its energy beyond), tapered over the last 20 %,
   and shifted so that ``sum h = 0`` (a constant bias gives no heave).

The runtime (:meth:`AutoHeave.update`) applies the taps to each new bin (one
3000-tap dot product per 0.1 s), extrapolates to each IMU epoch inside the open
bin with ``x + v tau + a tau^2 / 2`` (``tau < 0.1 s``), and cross-fades over
``AUTO_FADE_S`` from the complementary filter at the first design and from the old
to the new taps at each redesign. A design made from the delayed value of bin
``k`` applies from bin ``k + m + 1`` (the first bin completed after that value
was known), so the output is the same however the epochs are split into blocks. Measured on the simulator's seas with the MEMS
grade: 0.3 cm (Hs 0.5 m, Tp 5 s) to 3 cm (Hs 3 m, Tp 14 s; swell Tp 18 s), where
the complementary filter at its best period gives 1-9 cm.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .heave import cutoff_ratio, error_spectrum, noise_factor
from .heave_delayed import SMALL_BLOCK

Array = NDArray[np.float64]

AUTO_DECIMATION = 5               # delayed heave bins per spectrum sample (2 Hz at 0.1 s bins)
AUTO_WINDOW_S = 600.0             # delayed heave kept for the spectrum
AUTO_SEGMENT_S = 256.0            # Welch segment (Hann, 50 % overlap)
AUTO_UPDATE_S = 60.0              # a new design every this much data
AUTO_PERIODS_S = (4.0, 30.0, 0.25)  # candidate heave periods of the complementary filter: first, last, step
AUTO_FLOOR = 1e-4                 # spectrum floor relative to the peak (:func:`floor_spectrum`)
AUTO_FLOOR_PERIOD_S = 30.0        # the floor falls off beyond this period
AUTO_BIAS_PERIOD_S = 200.0        # corner of the random-walk bias term in the noise model
AUTO_SMOOTH_HZ = 0.5              # noise weighted up by (f / this)^4 in the design (no bin-to-bin jitter)
AUTO_FIR_S = 300.0                # length of the causal taps
AUTO_FADE_S = 10.0                # cross-fade at a (re)design
TILT_SIGMA_RAD = math.radians(0.02)  # slow tilt error of the MRU, for surge and sway (module docstring)
TILT_TIME_S = 100.0               # its correlation time
G_TILT = 9.81
_NFFT = 2**15


def welch(x: Array, fs: float, segment: int) -> Array | None:
    """One-sided PSD at ``rfftfreq(segment)[1:]`` of the finite segments of ``x``; None without one."""
    win = np.hanning(segment)
    segs = [x[i:i + segment] for i in range(x.size - segment, -1, -(segment // 2))]   # newest first
    segs = [s - s.mean() for s in segs if np.all(np.isfinite(s))]
    if not segs:
        return None
    power = np.mean([np.abs(np.fft.rfft(s * win)[1:]) ** 2 for s in segs], axis=0)
    return 2.0 * power / (fs * np.sum(win**2))


def floor_spectrum(f: Array, s_x: Array) -> Array:
    """``AUTO_FLOOR`` of the peak of ``s_x``, flat from ``AUTO_FLOOR_PERIOD_S`` to the peak, then ``f^-5``.

    Smooth edges (eighth-order below ``1 / AUTO_FLOOR_PERIOD_S``, the tail of a
    wind sea above the peak): a step in the model spectrum would give the
    optimal filter a slowly decaying ripple that lets noise through.
    """
    k = int(np.argmax(s_x))
    f_p, f_lo = max(float(f[k]), 1.0 / AUTO_FLOOR_PERIOD_S), 1.0 / AUTO_FLOOR_PERIOD_S
    with np.errstate(divide="ignore"):
        shape = np.minimum(1.0, (f_p / f) ** 5) / (1.0 + (f_lo / f) ** 8)
    return AUTO_FLOOR * s_x[k] * np.where(f > 0.0, shape, 0.0)


def wiener_taps(freq_hz: Array, psd: Array, accel_psd: float, bin_s: float,
                tilt_sigma_rad: float = 0.0) -> tuple[Array, Array]:
    """Causal taps ``(h_x, h_v)`` (L,): ``x_k = sum_j h_j a_(k-j)`` at the end of bin ``k`` (module docstring).

    ``psd`` [m^2/Hz, one-sided] of the heave at ``freq_hz``; ``accel_psd`` the
    one-sided white noise density of the acceleration [m^2/s^4/Hz];
    ``tilt_sigma_rad`` a slow tilt error (for a horizontal axis) that adds
    ``g^2 2 sigma^2 tau / (1 + (omega tau)^2)``, ``tau = TILT_TIME_S``, to the noise.
    """
    omega = 2.0 * math.pi * np.fft.fftfreq(_NFFT, bin_s)
    f = np.abs(omega) / (2.0 * math.pi)
    s_x = 0.5 * np.interp(f, freq_hz, psd, left=0.0, right=0.0)
    s_x = s_x + floor_spectrum(f, s_x)
    w_b = 2.0 * math.pi / AUTO_BIAS_PERIOD_S
    s_n = 0.5 * accel_psd * (1.0 + (w_b / np.where(omega == 0.0, omega[1], omega)) ** 2)
    s_n = s_n * (1.0 + (f / AUTO_SMOOTH_HZ) ** 4)     # design weight: keep the gain off the noise above
    s_n = s_n + (G_TILT * tilt_sigma_rad) ** 2 * 2.0 * TILT_TIME_S / (1.0 + (omega * TILT_TIME_S) ** 2)
    b = -omega**2 * np.sinc(omega * bin_s / (2.0 * math.pi)) * np.exp(-0.5j * omega * bin_s)
    cep = np.fft.ifft(np.log(np.abs(b) ** 2 * s_x + s_n)).real
    cep[0] *= 0.5                                  # minimum-phase factor: the causal half of the cepstrum
    cep[_NFFT // 2:] = 0.0
    psi = np.exp(np.fft.fft(cep))
    n_taps = int(round(AUTO_FIR_S / bin_s))
    j = np.arange(n_taps)
    taper = np.where(j > 0.8 * n_taps, 0.5 * (1.0 + np.cos(math.pi * (j - 0.8 * n_taps) / (0.2 * n_taps))), 1.0)
    taps = []
    for target in (s_x * np.conj(b), 1j * omega * s_x * np.conj(b)):
        g = np.fft.ifft(target / np.conj(psi))
        g[_NFFT // 2:] = 0.0                       # causal part
        h = np.real(np.fft.ifft(np.fft.fft(g) / psi))[:n_taps] * taper
        taps.append(h - taper * h.sum() / taper.sum())
    return taps[0], taps[1]


class AutoHeave:
    """Sea spectrum, best complementary period and adaptive causal heave (module docstring).

    Feed :meth:`add_delayed` with each block's new delayed values and
    :meth:`update` with its new bin means and IMU epochs. Every change (a new
    design, a :meth:`restart`) takes effect from a bin index fixed by the data, so
    the output does not depend on how the epochs are split into blocks.
    ``period_s`` is NaN and :meth:`update` returns the fallback until the first design.
    """

    def __init__(self, damping: float, accel_psd: float, bin_s: float = 0.1, tilt_sigma_rad: float = 0.0,
                 design_phase_s: float = 0.0) -> None:
        if not (0.0 < accel_psd < math.inf and 0.0 < bin_s <= 0.25):
            raise ValueError(f"AutoHeave: expected accel_psd > 0 and 0 < bin_s <= 0.25, found {accel_psd!r}, {bin_s!r}")
        self.damping, self.accel_psd, self.bin_s = float(damping), float(accel_psd), float(bin_s)
        self.tilt_sigma_rad = float(tilt_sigma_rad)
        self.fs = 1.0 / (bin_s * AUTO_DECIMATION)
        # designs of several axes on one data stream would all fall on the same bin (each some 10 ms of
        # numpy): an axis's phase moves its first design, and so its schedule, that much later
        self._phase = int(round(design_phase_s * self.fs))
        self.periods = np.arange(AUTO_PERIODS_S[0], AUTO_PERIODS_S[1] + 1e-9, AUTO_PERIODS_S[2])
        omega_c = 2.0 * math.pi / (cutoff_ratio(self.damping) * self.periods)
        self.noise_var = self.accel_psd / (2.0 * math.pi) * noise_factor(self.damping) / omega_c**3
        self._seg = int(round(AUTO_SEGMENT_S * self.fs))
        self.freq = np.fft.rfftfreq(self._seg, 1.0 / self.fs)[1:]
        self._g_err = np.array([error_spectrum(self.freq, p, self.damping) for p in self.periods])
        self._fade_bins = int(round(AUTO_FADE_S / self.bin_s))
        self.period_s = self.predicted_error_m = math.nan
        self._schedule: list[tuple[int, tuple[Array, Array] | None]] = [(-(2**62), None)]   # (first bin, reversed taps)
        self._bins, self._k0 = np.zeros(0), 0                  # bin means from bin index _k0
        self._out = np.zeros((0, 3))                            # per bin end: x, v, weight of the adaptive value
        self._k_out0 = 0
        self._k_weighted = -(2**62)                             # no row after this bin has a weight (> 0)
        self._reset_spectrum(0)

    def _reset_spectrum(self, ignore_until_k: int) -> None:
        self._buf, self._pending = np.zeros(0), np.zeros(0)
        self._since_design = 0
        self._full_for = 0                    # spectrum samples since the window was first full (before a design)
        self.designs = 0
        self._ignore_until_k = ignore_until_k

    @property
    def active(self) -> bool:
        """True when the newest scheduled taps exist (designed and not restarted since)."""
        return self._schedule[-1][1] is not None

    def restart(self, from_k: int, delayed_half_width: int) -> None:
        """Forget the sea from bin ``from_k`` on (a manoeuvre changed it as seen in these axes).

        Bins from ``from_k`` get the fallback; delayed values whose window
        (``delayed_half_width`` bins either side) reaches ``from_k`` are not used.
        """
        self._schedule = [e for e in self._schedule if e[0] < from_k] or [(-(2**62), None)]
        if self._schedule[-1][1] is not None:
            self._schedule.append((from_k, None))
        self._reset_spectrum(from_k + delayed_half_width)

    # -- spectrum and design ---------------------------------------------------------------
    def add_delayed(self, values: Array, k_first: int, produced_lag: int) -> None:
        """Append delayed values at the bin rate, of bins ``k_first...`` (NaN allowed: skipped segments).

        The value of bin ``k`` is known once bin ``k + produced_lag`` is complete;
        a design made from it applies from the bin after that.
        """
        n_in = values.size
        if n_in == 0:                                               # nothing new (most IMU epochs)
            return
        skip = min(n_in, max(0, self._ignore_until_k + 1 - k_first))   # bins up to _ignore_until_k
        x = np.concatenate([self._pending, values[skip:]])
        n = x.size // AUTO_DECIMATION * AUTO_DECIMATION
        k_last = (k_first + n_in - 1 if skip < n_in else k_first) - (x.size - n)   # bin of the last value used now
        self._pending = x[n:]
        if n == 0:                                                  # no complete spectrum sample yet
            return
        samples = x[:n].reshape(-1, AUTO_DECIMATION).mean(axis=1)
        for i, sample in enumerate(samples.tolist()):
            self._buf = np.append(self._buf[-int(AUTO_WINDOW_S * self.fs) + 1:], sample)
            self._since_design += 1
            if self.designs == 0:
                full = np.isfinite(self._buf[-self._seg:]).sum() == self._seg
                self._full_for = self._full_for + 1 if full else 0
            first = self.designs == 0 and self._full_for > self._phase
            if first or self._since_design >= AUTO_UPDATE_S * self.fs:
                self._since_design = 0
                k_sample = k_last - AUTO_DECIMATION * (samples.size - 1 - i)
                self._design(k_sample + produced_lag + 1)

    def spectrum(self) -> Array | None:
        """Welch PSD [m^2/Hz] of the stored delayed heave at :attr:`freq`; None without a full segment."""
        return welch(self._buf, self.fs, self._seg)

    def _design(self, from_k: int) -> None:
        psd = self.spectrum()
        if psd is None:
            return
        err2 = self._g_err @ psd * (self.freq[1] - self.freq[0]) + self.noise_var
        best = float(self.periods[int(np.argmin(err2))])
        self.period_s = best if not math.isfinite(self.period_s) else 0.5 * (self.period_s + best)
        self.predicted_error_m = float(math.sqrt(np.min(err2)))
        h_x, h_v = wiener_taps(self.freq, psd, self.accel_psd, self.bin_s, self.tilt_sigma_rad)
        self._schedule = self._schedule[-2:] + [(from_k, (h_x[::-1].copy(), h_v[::-1].copy()))]   # for _fir
        self.designs += 1

    # -- runtime ---------------------------------------------------------------------------
    def update(self, t: Array, a_down: Array, bins: Array, bins_k0: int,
               fallback_x: Array, fallback_v: Array) -> tuple[Array, Array, Array]:
        """New bin means (from bin index ``bins_k0``) and a block of epochs -> ``(x, v, adaptive)`` per epoch.

        The adaptive value extrapolated from the last complete bin, faded in from
        ``fallback_*`` (the complementary filter) over ``AUTO_FADE_S`` after a
        design that follows no other; the fallback where there is none.
        """
        self._add_bins(bins, bins_k0)
        small = self._update_small(t.tolist(), a_down.tolist(), fallback_x.tolist(),
                                   fallback_v.tolist()) if t.size <= SMALL_BLOCK else None
        if small is not None:
            return small
        if t.size == 0:
            return fallback_x.copy(), fallback_v.copy(), np.zeros(0, dtype=bool)
        k = np.floor(t / self.bin_s).astype(int) - 1              # last complete bin of each epoch
        k_min = int(k.min())
        self._trim(k_min)
        if k_min > self._k_weighted and np.isfinite(t).all():      # no weight for any epoch: the fallback
            return np.array(fallback_x, dtype=float), np.array(fallback_v, dtype=float), np.zeros(t.size, dtype=bool)
        tau = t - (k + 1) * self.bin_s
        i = k - self._k_out0
        if k_min >= self._k_out0 and int(i.max()) < self._out.shape[0]:
            row = self._out[i]
        else:
            have = (i >= 0) & (i < self._out.shape[0])
            row = np.full((t.size, 3), math.nan)
            row[have] = self._out[i[have]]
        x0, v0, w = row[:, 0], row[:, 1], row[:, 2]
        a = np.where(np.isfinite(a_down), a_down, 0.0)
        x, v = x0 + v0 * tau + 0.5 * a * tau * tau, v0 + a * tau
        ok = np.isfinite(x) & (w > 0.0)
        w = np.where(ok, w, 0.0)
        w_fb = 1.0 - w
        out_x = np.where(ok, w * x + w_fb * np.where(np.isfinite(fallback_x), fallback_x, 0.0), fallback_x)
        out_v = np.where(ok, w * v + w_fb * np.where(np.isfinite(fallback_v), fallback_v, 0.0), fallback_v)
        return out_x, out_v, ok

    def _update_small(self, t: list[float], a_down: list[float], fallback_x: list[float],
                      fallback_v: list[float]) -> tuple[Array, Array, Array] | None:
        """:meth:`update` epoch by epoch after the bins are added: the same arithmetic without array overhead
        (None, nothing done, for a non-finite epoch)."""
        if not all(map(math.isfinite, t)):
            return None
        b, k0, rows, n_out, isfinite = self.bin_s, self._k_out0, self._out, self._out.shape[0], math.isfinite
        if t and math.floor(min(t) / b) - 1 > self._k_weighted:     # no weight for any epoch: the fallback
            self._trim(math.floor(min(t) / b) - 1)
            return np.array(fallback_x, dtype=float), np.array(fallback_v, dtype=float), np.zeros(len(t), dtype=bool)
        out = []
        for ti, ai, fx, fv in zip(t, a_down, fallback_x, fallback_v):
            k = math.floor(ti / b) - 1
            tau = ti - (k + 1) * b
            i = k - k0
            x0, v0, w = rows[i].tolist() if 0 <= i < n_out else (math.nan, math.nan, math.nan)
            a = ai if isfinite(ai) else 0.0
            x, v = x0 + v0 * tau + 0.5 * a * tau * tau, v0 + a * tau
            if isfinite(x) and w > 0.0:
                fx, fv = (w * x + (1.0 - w) * (fx if isfinite(fx) else 0.0),
                          w * v + (1.0 - w) * (fv if isfinite(fv) else 0.0))
                out.append((fx, fv, True))
            else:
                out.append((fx, fv, False))
        if t:
            self._trim(math.floor(min(t) / b) - 1)
        xs, vs, ok = zip(*out) if out else ((), (), ())
        return np.array(xs, dtype=float), np.array(vs, dtype=float), np.array(ok, dtype=bool)

    def _add_bins(self, bins: Array, k0: int) -> None:
        if bins.size == 0:
            return
        if self._bins.size == 0 or k0 != self._k0 + self._bins.size:   # first bins, or after a restart
            self._bins, self._k0 = np.zeros(0), k0
            self._out, self._k_out0 = np.zeros((0, 3)), k0
        n_old = self._bins.size
        self._bins = np.concatenate([self._bins, bins])
        gap = k0 - (self._k_out0 + self._out.shape[0])
        parts = [self._out, np.full((gap, 3), math.nan), self._outputs(n_old)] if gap > 0 else \
            [self._out, self._outputs(n_old)]
        self._out = np.concatenate(parts)
        keep = 2 * int(round(AUTO_FIR_S / self.bin_s)) + 16
        if self._bins.size > 2 * keep:
            cut = self._bins.size - keep
            self._bins, self._k0 = self._bins[cut:], self._k0 + cut

    def _outputs(self, n_old: int) -> Array:
        """(x, v, weight) at the ends of the bins added since ``n_old``, each with its scheduled taps."""
        k_first, k_end = self._k0 + n_old, self._k0 + self._bins.size      # the new bins: k_first ... k_end - 1
        out = np.full((k_end - k_first, 3), math.nan)
        for j, (k_from, taps) in enumerate(self._schedule):
            k_to = self._schedule[j + 1][0] if j + 1 < len(self._schedule) else k_end
            lo, hi = max(k_from, k_first), min(k_to, k_end)
            if lo >= hi or taps is None:
                continue
            sel = slice(lo - k_first, hi - k_first)                         # the new bins in [k_from, k_to)
            xv = self._fir(taps, n_old, sel)
            ramp = np.clip((np.arange(lo, hi) - k_from + 1) / self._fade_bins, 0.0, 1.0)
            prev = self._schedule[j - 1][1] if j > 0 else None
            if prev is not None:                                # fade between two designs, per bin
                xv = ramp[:, None] * xv + (1.0 - ramp[:, None]) * self._fir(prev, n_old, sel)
                ramp = np.ones_like(ramp)
            out[sel, :2], out[sel, 2] = xv, ramp                # after none: fade from the fallback, per epoch
            self._k_weighted = max(self._k_weighted, hi - 1)
        return out

    def _fir(self, taps: tuple[Array, Array], n_old: int, sel: slice) -> Array:
        """FIR outputs (x, v) of ``taps`` for the new bins ``sel`` (NaN where the window is not full).

        The schedule keeps the taps reversed: ``np.correlate`` with them is ``np.convolve`` with the taps, the
        same arithmetic, without reversing 3000 taps twice per bin.
        """
        m = taps[0].size
        if n_old >= m - 1:
            seg = self._bins[n_old - m + 1:]
        else:
            seg = np.concatenate([np.full(m - 1 - n_old, math.nan), self._bins])
        n_new = self._bins.size - n_old
        x = np.correlate(seg, taps[0], mode="valid")[-n_new:]
        v = np.correlate(seg, taps[1], mode="valid")[-n_new:]
        return np.column_stack([x[sel], v[sel]])

    def _trim(self, k_min: int) -> None:
        cut = k_min - 4 - self._k_out0
        if cut > 256:
            self._out, self._k_out0 = self._out[cut:], self._k_out0 + cut
