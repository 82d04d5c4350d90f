"""Auto mode of the real-time heave: adapt to the measured sea, using the delayed heave.

Problem: any causal heave filter trades the distortion of long waves against
accelerometer noise and bias drift, which a double integration amplifies by
``1 / omega^4``. The best trade depends on the sea. With a MEMS accelerometer
(85 ug/sqrt(Hz), 0.05 mg bias instability) the fixed complementary filter of
:mod:`seapath.fusion.heave` cannot hold 5 cm in a long sea: at an 18 s heave
period its noise alone is ~8 cm, mostly bias drift amplified in its inversion
zone below ``T_c``. Knowing the sea spectrum removes that limit: an estimator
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
   ``e^2(p) = sum P |G_p - 1|^2 df + S_a / (2 pi) K(zeta) / omega_c(p)^3``
   (used for surge/sway and while the adaptive filter is not available).
3. The causal Wiener filter from the 0.1 s bin means ``a_k`` of the delayed heave
   (:class:`~seapath.fusion.heave_delayed.DelayedHeave` bins) to the heave at the
   end of each bin. Per bin, ``a_k = B(omega) x + n_k`` with
   ``B = -omega^2 sinc(omega dt / 2) exp(-j omega dt / 2)`` (the bin mean lags its
   end by half a bin), ``x`` of two-sided spectrum ``S_x = P / 2`` plus a floor of
   ``AUTO_FLOOR`` times its peak, flat up to 30 s and falling as ``f^-5`` above the
   peak (so that a component the estimate has missed is attenuated, not removed), and ``n`` of spectrum
   ``S_n = S_a / 2 (1 + (omega_b / omega)^2)`` (white noise plus a random-walk
   bias, corner ``AUTO_BIAS_PERIOD_S``, which forces zero gain at DC). With the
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
to the new taps at each redesign. Measured on the simulator's seas with the MEMS
grade: 0.3 cm (Hs 0.5 m, Tp 5 s) to 3 cm (Hs 3 m, Tp 14 s; swell Tp 18 s), where
the complementary filter at its best period gives 1-9 cm.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .heave import cutoff_ratio, error_spectrum, noise_factor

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

    Feed :meth:`add_delayed` with each block's new delayed heave and
    :meth:`update` with its new bin means and IMU epochs; ``period_s`` is NaN and
    :meth:`update` returns NaN until the first design.
    """

    def __init__(self, damping: float, accel_psd: float, bin_s: float = 0.1, tilt_sigma_rad: float = 0.0) -> None:
        if not (0.0 < accel_psd < math.inf and 0.0 < bin_s <= 0.25):
            raise ValueError(f"AutoHeave: expected accel_psd > 0 and 0 < bin_s <= 0.25, found {accel_psd!r}, {bin_s!r}")
        self.damping, self.accel_psd, self.bin_s = float(damping), float(accel_psd), float(bin_s)
        self.tilt_sigma_rad = float(tilt_sigma_rad)
        self.fs = 1.0 / (bin_s * AUTO_DECIMATION)
        self.periods = np.arange(AUTO_PERIODS_S[0], AUTO_PERIODS_S[1] + 1e-9, AUTO_PERIODS_S[2])
        omega_c = 2.0 * math.pi / (cutoff_ratio(self.damping) * self.periods)
        self.noise_var = self.accel_psd / (2.0 * math.pi) * noise_factor(self.damping) / omega_c**3
        self._seg = int(round(AUTO_SEGMENT_S * self.fs))
        self.freq = np.fft.rfftfreq(self._seg, 1.0 / self.fs)[1:]
        self._g_err = np.array([error_spectrum(self.freq, p, self.damping) for p in self.periods])
        self._buf, self._pending = np.zeros(0), np.zeros(0)
        self._since_design = 0
        self.period_s = self.predicted_error_m = math.nan
        self.designs = 0
        self._ignore = 0
        self._taps: tuple[Array, Array] | None = None
        self._old_taps: tuple[Array, Array] | None = None
        self._fade_start = math.nan
        self._bins = np.zeros(0)
        self._k0 = 0                                   # bin index of _bins[0]
        self._out: dict[str, Array] = {}               # outputs at bin ends: "x", "v", "x_old", "v_old"
        self._k_out0 = 0

    @property
    def active(self) -> bool:
        """True once designed (until :meth:`restart`)."""
        return self._taps is not None

    def restart(self, ignore_s: float) -> None:
        """Forget the spectrum and the taps (a manoeuvre changed the sea as seen in these axes).

        The next ``ignore_s`` of delayed data is not used either (the delayed
        estimate of an epoch within ``delay`` of the manoeuvre still contains it).
        """
        self._buf, self._pending = np.zeros(0), np.zeros(0)
        self._taps = self._old_taps = None
        self._out = {}
        self._ignore = int(round(ignore_s / self.bin_s))
        self.designs = 0

    # -- spectrum and design ---------------------------------------------------------------
    def add_delayed(self, delayed_bins: Array) -> None:
        """Append delayed heave at the bin rate (NaN allowed: such segments are skipped)."""
        skip = min(self._ignore, delayed_bins.size)
        self._ignore -= skip
        x = np.concatenate([self._pending, delayed_bins[skip:]])
        n = x.size // AUTO_DECIMATION * AUTO_DECIMATION
        self._pending = x[n:]
        samples = x[:n].reshape(-1, AUTO_DECIMATION).mean(axis=1)
        self._buf = np.concatenate([self._buf, samples])[-int(AUTO_WINDOW_S * self.fs):]
        self._since_design += samples.size
        first = self.designs == 0 and np.isfinite(self._buf[-self._seg:]).sum() == self._seg
        if first or self._since_design >= AUTO_UPDATE_S * self.fs:
            self._since_design = 0
            self._design()

    def spectrum(self) -> Array | None:
        """Welch PSD [m^2/Hz] of the stored delayed heave at :attr:`freq`; None without a full segment."""
        return welch(self._buf, self.fs, self._seg)

    def _design(self) -> None:
        psd = self.spectrum()
        if psd is None:
            return
        err2 = self._g_err @ psd * (self.freq[1] - self.freq[0]) + self.noise_var
        best = float(self.periods[int(np.argmin(err2))])
        self.period_s = best if not math.isfinite(self.period_s) else 0.5 * (self.period_s + best)
        self.predicted_error_m = float(math.sqrt(np.min(err2)))
        self._old_taps, self._taps = self._taps, wiener_taps(self.freq, psd, self.accel_psd, self.bin_s,
                                                             self.tilt_sigma_rad)
        self._fade_start = math.nan                   # set at the first bin filtered with the new taps
        self.designs += 1

    # -- runtime ---------------------------------------------------------------------------
    def update(self, t: Array, a_down: Array, bins: Array, bins_k0: int,
               fallback_x: Array, fallback_v: Array) -> tuple[Array, Array, Array]:
        """New bin means (from bin index ``bins_k0``) and a block of epochs -> ``(x, v, adaptive)`` per epoch.

        ``fallback_*`` (the complementary filter) is returned where no adaptive
        value exists and faded out after the first design.
        """
        self._add_bins(bins, bins_k0)
        k = np.floor(t / self.bin_s).astype(int) - 1              # last complete bin of each epoch
        tau = t - (k + 1) * self.bin_s
        x, v = self._at(k, tau, a_down, "")
        if self._taps is None or not np.any(np.isfinite(x)):
            return fallback_x, fallback_v, np.zeros(t.size, dtype=bool)
        beta = np.clip((t - self._fade_start) / AUTO_FADE_S, 0.0, 1.0)
        if self._old_taps is None:
            old_x, old_v = fallback_x, fallback_v
        else:
            old_x, old_v = self._at(k, tau, a_down, "_old")
        old_x, old_v = np.where(np.isfinite(old_x), old_x, x), np.where(np.isfinite(old_v), old_v, v)
        ok = np.isfinite(x)
        out_x = np.where(ok, beta * x + (1.0 - beta) * old_x, fallback_x)
        out_v = np.where(ok, beta * v + (1.0 - beta) * old_v, fallback_v)
        if self._old_taps is not None and t.size and beta[0] >= 1.0:   # the fade is over
            self._old_taps = None
            self._out = {key: arr for key, arr in self._out.items() if not key.endswith("_old")}
        self._trim(int(k.min()) if k.size else self._k_out0)
        return out_x, out_v, ok

    def _at(self, k: Array, tau: Array, a_down: Array, which: str) -> tuple[Array, Array]:
        xs, vs = self._out.get("x" + which), self._out.get("v" + which)
        if xs is None:
            return np.full(k.size, math.nan), np.full(k.size, math.nan)
        i = k - self._k_out0
        ok = (i >= 0) & (i < xs.size)
        xb = np.where(ok, xs[np.clip(i, 0, max(xs.size - 1, 0))] if xs.size else math.nan, math.nan)
        vb = np.where(ok, vs[np.clip(i, 0, max(vs.size - 1, 0))] if vs.size else math.nan, math.nan)
        a = np.where(np.isfinite(a_down), a_down, 0.0)
        return xb + vb * tau + 0.5 * a * tau * tau, vb + a * tau

    def _add_bins(self, bins: Array, k0: int) -> None:
        if bins.size == 0:
            return
        if self._bins.size == 0 or k0 != self._k0 + self._bins.size:   # first bins, or after a restart
            self._bins, self._k0 = np.zeros(0), k0
            self._out, self._k_out0 = {}, k0
        n_old = self._bins.size
        self._bins = np.concatenate([self._bins, bins])
        if self._taps is not None and not math.isfinite(self._fade_start):
            self._fade_start = (k0 + 1) * self.bin_s
        for which, taps in (("", self._taps), ("_old", self._old_taps)):
            if taps is not None:
                self._filter(which, taps, n_old)
        keep = 2 * int(round(AUTO_FIR_S / self.bin_s)) + 16
        if self._bins.size > 2 * keep:
            cut = self._bins.size - keep
            self._bins, self._k0 = self._bins[cut:], self._k0 + cut

    def _filter(self, which: str, taps: tuple[Array, Array], n_old: int) -> None:
        """Outputs at the ends of the bins added since ``n_old`` (NaN where the window is not full)."""
        n_new, m = self._bins.size - n_old, taps[0].size
        seg = np.concatenate([np.full(max(0, m - 1 - n_old), math.nan), self._bins[max(0, n_old - m + 1):]])
        k_first = self._k0 + n_old
        for name, h in (("x", taps[0]), ("v", taps[1])):
            new = np.convolve(seg, h, mode="valid")[-n_new:]
            key = name + which
            have = self._out.get(key, np.zeros(0))
            missing = k_first - (self._k_out0 + have.size)       # bins filtered before these taps existed
            self._out[key] = np.concatenate([have, np.full(max(0, missing), math.nan), new])

    def _trim(self, k_min: int) -> None:
        cut = k_min - 4 - self._k_out0
        if cut > 256:
            self._out = {key: arr[cut:] for key, arr in self._out.items()}
            self._k_out0 += cut
