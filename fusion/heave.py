"""Real-time heave and heave rate from the vertical kinematic acceleration.

Problem: an MRU must give heave (down displacement about the mean, m, + down)
and heave rate (m/s, + down) causally, sample by sample, from the navigation-frame
vertical acceleration ``a_d = f_d + g`` [m/s^2, + down, gravity removed]. Pure
double integration drifts without bound on any bias (0.3 mg gives 15 m after
100 s), so the integration is wrapped in a high-pass filter. The filter must keep
the gain *and phase* error small over the wave band (periods 2-25 s) while the
heave from a constant bias stays bounded and decays to zero.

Assumptions: ``a_d`` is already in the navigation frame with gravity removed
(tilt errors leak ``g * eps`` of horizontal acceleration into it: that is a
low-frequency error the filter rejects like bias); the sample interval comes
with each sample (any rate >= 10 Hz; 100-200 Hz typical).

Design (``omega_c = 2 pi / T_c``, ``zeta`` the damping)
-------------------------------------------------------
Three identical second-order sections form the denominator

    D(s) = (s^2 + 2 zeta omega_c s + omega_c^2)^3 = s^6 + d5 s^5 + ... + d1 s + d0

and the heave estimate relative to the true heave is the complementary
(phase-lead compensated) high pass

    G(s) = x_hat / x = 1 - (d2 s^2 + d1 s + d0) / D(s) = s^3 (s^3 + d5 s^2 + d4 s + d3) / D(s)

so that, from acceleration, ``H_x(s) = x_hat / a = G(s) / s^2`` and
``H_v(s) = v_hat / a = G(s) / s`` (the heave rate is the exact derivative of the
heave, ``v_hat = s x_hat``, with the same ``G``).

* ``G`` has three zeros at ``s = 0``: a constant bias ``b`` gives
  ``x_hat(s) = b (s^3 + d5 s^2 + d4 s + d3) / D(s)``, which is bounded and -> 0
  (final-value theorem), and the heave rate -> 0 too.
* ``G - 1 = O((omega_c / omega)^4)``: the error of the wave-band heave falls with
  the fourth power of ``T / T_c``. A plain sixth-order high pass
  ``s^6 / D(s)`` has a first-order phase lead ``6 zeta T / T_c`` instead and
  would need ``T_c = 108 T`` for 5 % (zeta 0.9); this design needs ``3.87 T``. The price
  is a gain peak of ~2.8 (zeta 0.9) near ``T_c`` and, below ``omega_c / 2``,
  inversion: long swell and low-frequency acceleration errors near ``T_c`` are
  amplified. That is why ``T_c`` sits well beyond the wave band.

``period_s`` is the *heave period*: the longest wave period for which
``|G - 1| <= 5 %`` (gain and phase error together, i.e. 5 % of RMS). The corner
is ``T_c = cutoff_ratio(zeta) * period_s`` (3.87 at zeta = 0.9). The default
25 s is the upper end of the 2-25 s band of the specification; wave periods of
20 s are then reproduced to 2 %. The cost of a long period is noise: white
acceleration noise of one-sided density ``S_a`` gives a heave noise variance
``S_a / (2 pi) * K(zeta) / omega_c^3`` (``K(0.9) = 17.6``), i.e. about 10 cm RMS
for 0.01 m/s^2 RMS at 200 Hz (700 ug/sqrt(Hz)) at 25 s and 3 cm at 11 s, and
settling lasts about 3 corner periods (auto mode picks the shorter period the sea
allows). Damping 0.9 is within 2 % of the minimum
noise for a given heave period (at 0.8) with 13 % less gain peak and faster decay.

Realisation: states ``x`` (heave), ``v`` (rate) and a chain ``b1..b4`` of
low-frequency acceleration-error estimates [m/s^2] fed back into the integrator:

    x' = v,  v' = a - b1,  b1' = k1 (b2 - b1),  b2' = k2 (b3 - b1) + g2 x,
    b3' = k3 (b4 - b1) + g3 x,  b4' = g4 x,
    k1 = d5, k2 = d4/d5, k3 = d3/d4, g2 = d2/d5, g3 = d1/d4, g4 = d0/d3.

A constant bias is the equilibrium ``b1 = b2 = b3 = b4 = b``, ``x = v = 0``
whatever ``omega_c``, so the corner can change on the fly without a bump. Each
sample is one step of Heun's method (explicit trapezoidal RK2) with the input
linear over the interval. The poles have ``|lambda| = omega_c`` (``omega_c dt
<= 0.02`` for any allowed period at >= 100 Hz), so the step is stable and the
only visible discretisation error is the trapezoidal integration of the input,
``(omega dt)^2 / 12``: below 1e-4 for 2 s waves at 100 Hz, at any (even
jittering) sample rate, with no re-discretisation.
:func:`frequency_response` gives both the continuous ``G`` and the exact response
of this recursion for a given ``dt``.

Settling: after start, ``reset()``, a gap longer than ``max_gap_s``, a sample
with ``|a_d| > accel_limit_mps2`` or a heave beyond ``HEAVE_LIMIT_M``, the
corner starts at ``T_c / 16`` and grows at ``RAMP_RATE`` (0.35 s/s) to ``T_c``
(gear shifting: the start-up transient and the bias are absorbed in the
short-corner gear; for 0.3 mg the start-up heave peaks at 1.2 cm instead of 2.3 m,
and a 1 m/s rate error at start 1.4 m instead of 21 m), and ``settled``
is False for ``settling_time_s`` = ramp + ``SETTLE_TIME_CONSTANTS`` time
constants (3.7 T_c, 362 s at the default 25 s), by which the start-up transient
of a 1 m wave of period <= ``period_s`` is < 1 cm for any damping in
``DAMPING_RANGE`` (at 0.9 it is after 2.6 time constants; 0.6 needs 5.8).

Auto mode (``auto=True``) sets the heave period to ``AUTO_PERIOD_FACTOR`` (1.5)
times the long-wave period ``T_-2 = 2 pi sqrt(m_-2 / m0)`` of the heave output,
from exponentially windowed moments (window ``AUTO_WINDOW_S``) of the heave
``m0 = <x^2>`` and of its (leaky) integral ``m_-2 = <y^2>``, both taken after a
second-order Butterworth high pass at ``AUTO_HP_FRACTION T_c`` (1.55 ``period_s``)
that keeps the heave noise near ``T_c`` out of ``m_-2`` (else it lengthens
``T_-2``, which lengthens ``T_c``, which adds noise: a runaway seen without it),
limited to
``AUTO_PERIOD_RANGE_S`` and followed through a first-order lag ``AUTO_LAG_S``.
``T_-2`` is ``T`` for a sinusoid and 0.89 ``T_p`` for a Pierson-Moskowitz sea,
so a 9 s sea gets 12 s; unlike the zero-crossing period ``T_z`` (Rice,
``2 pi sqrt(m0 / m2)``, 0.71 ``T_p``, also published) it is pulled toward a swell
under a wind sea, which is the component a too-short period would cut. In a calm
sea with a noisy sensor the noise dominates the moments and the period drifts
toward the upper limit: use a manual period there. The service does not use
this estimate: its auto mode (:mod:`seapath.fusion.heave_auto`) measures the sea
with the delayed heave, sets the period through :meth:`RealtimeHeave.set_period`
(which stops the internal estimate) and replaces the output by an adaptive one.

Surge and sway (:class:`seapath.fusion.lever.SurgeSway`): the same filter on the
north and east acceleration, rotated to the heading frame, held in its restart
gear (:meth:`RealtimeHeave.restart`) while a manoeuvre is detected.
"""
from __future__ import annotations

import cmath
import math
from functools import lru_cache

import numpy as np

DESIGN_ERROR = 0.05               # |G - 1| at the heave period (5 % of RMS)
HEAVE_LIMIT_M = 50.0              # |heave| beyond this is a fault: restart
RAMP_START = 1.0 / 16.0           # corner at a restart, as a fraction of T_c
RAMP_RATE = 0.35                  # growth of the corner period [s/s]; faster re-amplifies
SETTLE_TIME_CONSTANTS = 6.0       # settled this many time constants after the ramp ends
DAMPING_RANGE = (0.6, 1.2)        # where the ramp and settling time are validated
AUTO_PERIOD_FACTOR = 1.5          # heave period = factor * long-wave period T_-2
AUTO_PERIOD_RANGE_S = (5.0, 30.0)
AUTO_WINDOW_S = 180.0             # time constant of the moment estimates
AUTO_LAG_S = 60.0                 # time constant of the applied-period lag
AUTO_LEAK_S = 100.0               # leak of the heave integral behind m_-2
AUTO_HP_FRACTION = 0.4            # high pass ahead of the moments at this fraction of T_c
_TICK_S = 0.5                     # schedule of ramp / auto updates, data time


def denominator(omega_c: float, zeta: float) -> tuple[float, float, float, float, float, float]:
    """``(d0, ..., d5)`` of ``D(s) = (s^2 + 2 zeta omega_c s + omega_c^2)^3`` (monic, degree 6)."""
    p, w = 2.0 * zeta * omega_c, omega_c * omega_c
    return (w**3, 3.0 * p * w * w, 3.0 * p * p * w + 3.0 * w * w, p**3 + 6.0 * p * w,
            3.0 * p * p + 3.0 * w, 3.0 * p)


def _g_continuous(omega: float, omega_c: float, zeta: float) -> complex:
    d0, d1, d2, d3, d4, d5 = denominator(omega_c, zeta)
    s = 1j * omega
    den = (s * s + 2.0 * zeta * omega_c * s + omega_c * omega_c) ** 3
    return 1.0 - (d2 * s * s + d1 * s + d0) / den


@lru_cache(maxsize=64)
def cutoff_ratio(zeta: float) -> float:
    """``T_c / period_s``: the smallest ``r`` with ``|G - 1| <= DESIGN_ERROR`` for all ``T <= T_c / r``."""
    err = lambda r: abs(_g_continuous(r, 1.0, zeta) - 1.0)  # noqa: E731  (omega / omega_c = r)
    hi = 1000.0
    while err(hi / 1.02) <= DESIGN_ERROR and hi > 1e-3:
        hi /= 1.02
    lo = hi / 1.02
    for _ in range(60):                       # bisection in the last bracket
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if err(mid) <= DESIGN_ERROR else (mid, hi)
    return hi


@lru_cache(maxsize=64)
def noise_factor(zeta: float) -> float:
    """``K(zeta) = omega_c^3 int_0^inf |G|^2 / omega^4 d omega``: heave noise variance ``S_a / (2 pi) K / omega_c^3``."""
    w = np.logspace(-4.0, 4.0, 40001)
    g = _g_continuous(w, 1.0, zeta)               # type: ignore[arg-type]  (vectorised)
    return float(np.trapezoid(np.abs(g) ** 2 / w**4, w))


def error_spectrum(freq_hz: np.ndarray, period_s: float, damping: float) -> np.ndarray:
    """``|G - 1|^2`` at frequencies ``freq_hz`` [Hz] (> 0): the fraction of heave power the filter gets wrong."""
    omega_c = 2.0 * math.pi / (cutoff_ratio(damping) * period_s)
    return np.abs(_g_continuous(2.0 * math.pi * freq_hz, omega_c, damping) - 1.0) ** 2  # type: ignore[arg-type]


def frequency_response(wave_period_s: float, period_s: float = 25.0, damping: float = 0.9,
                       dt_s: float | None = None) -> complex:
    """Complex ``G = x_hat / x`` for a sinusoidal heave of ``wave_period_s`` (also ``v_hat / v``).

    ``abs(G) - 1`` is the gain error, ``cmath.phase(G)`` the phase error (+ lead)
    [rad], ``abs(G - 1)`` the RMS error as a fraction of the RMS heave. Without
    ``dt_s`` this is the continuous design; with ``dt_s`` it is the exact response
    of the implemented recursion (Heun step, see the module docstring) sampled at
    ``dt_s``: ``G = -omega^2 [(z I - M)^-1 (N0 + N1 z)]_x`` with ``z = exp(j omega dt)``.
    """
    omega = 2.0 * math.pi / wave_period_s
    omega_c = 2.0 * math.pi / (cutoff_ratio(damping) * period_s)
    if dt_s is None:
        return _g_continuous(omega, omega_c, damping)
    a_mat, b_vec = _state_matrices(omega_c, damping)
    eye = np.eye(6)
    m = eye + dt_s * a_mat + 0.5 * dt_s**2 * a_mat @ a_mat
    n0 = 0.5 * dt_s * (eye + dt_s * a_mat) @ b_vec
    n1 = 0.5 * dt_s * b_vec
    z = cmath.exp(1j * omega * dt_s)
    h_x = np.linalg.solve(z * eye - m, n0 + n1 * z)[0]
    return complex(-omega * omega * h_x)


def _gains(omega_c: float, zeta: float) -> tuple[float, float, float, float, float, float]:
    """``(k1, k2, k3, g2, g3, g4)`` of the realisation in the module docstring."""
    d0, d1, d2, d3, d4, d5 = denominator(omega_c, zeta)
    return d5, d4 / d5, d3 / d4, d2 / d5, d1 / d4, d0 / d3


def _state_matrices(omega_c: float, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    """``A`` (6x6), ``B`` (6,) of ``z' = A z + B a`` with ``z = (x, v, b1, b2, b3, b4)``."""
    k1, k2, k3, g2, g3, g4 = _gains(omega_c, zeta)
    a = np.zeros((6, 6))
    a[0, 1] = 1.0
    a[1, 2] = -1.0
    a[2, 2], a[2, 3] = -k1, k1
    a[3, 0], a[3, 2], a[3, 4] = g2, -k2, k2
    a[4, 0], a[4, 2], a[4, 5] = g3, -k3, k3
    a[5, 0] = g4
    return a, np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])


def time_constant(period_s: float, damping: float) -> float:
    """Time constant [s] of the slowest pole of ``D(s)`` for a heave period ``period_s``."""
    omega_c = 2.0 * math.pi / (cutoff_ratio(damping) * period_s)
    sigma = damping if damping <= 1.0 else damping - math.sqrt(damping * damping - 1.0)
    return 1.0 / (sigma * omega_c)


def _heun(x: float, v: float, b1: float, b2: float, b3: float, b4: float, k1: float, k2: float, k3: float,
          g2: float, g3: float, g4: float, a0: float, a: float, h: float) -> tuple[float, ...]:
    """One Heun step of the filter state over ``h`` with the input going from ``a0`` to ``a``:
    ``k1 = f(z, a0)``, predictor ``z~ = z + h k1``, ``k2 = f(z~, a)``, ``z += h (k1 + k2) / 2``."""
    fv = a0 - b1
    f1 = k1 * (b2 - b1)
    f2 = k2 * (b3 - b1) + g2 * x
    f3 = k3 * (b4 - b1) + g3 * x
    f4 = g4 * x
    xp, vp, b1p, b2p, b3p, b4p = x + h * v, v + h * fv, b1 + h * f1, b2 + h * f2, b3 + h * f3, b4 + h * f4
    hh = 0.5 * h
    return (x + hh * (v + vp), v + hh * (fv + a - b1p), b1 + hh * (f1 + k1 * (b2p - b1p)),
            b2 + hh * (f2 + k2 * (b3p - b1p) + g2 * xp), b3 + hh * (f3 + k3 * (b4p - b1p) + g3 * xp),
            b4 + hh * (f4 + g4 * xp))


class RealtimeHeave:
    """Causal heave and heave rate [m, m/s, + down] from ``a_d`` [m/s^2, + down].

    ``period_s`` is the heave period (longest wave period within 5 %, see the
    module docstring), ``damping`` the ``zeta`` of the three sections,
    ``auto`` adapts ``period_s`` to the sea. ``update(a, dt)`` returns
    ``(heave_m, heave_rate_mps)``; check ``settled`` before using them.

    The first sample only starts the clock and returns ``(0.0, 0.0)``.
    Bad input: ``dt_s`` must be finite and > 0 (else ``ValueError``). A non-finite
    ``a_down_mps2`` is skipped: the state is held, its interval is carried over
    to the next good sample and the last output is returned (``skipped`` counts
    these); once the carried interval exceeds ``max_gap_s`` the output is
    ``(nan, nan)``. An interval longer than ``max_gap_s`` restarts: heave and
    rate are zeroed, the bias estimate is kept, and the filter settles again.
    A sample with ``|a_d| > accel_limit_mps2`` (1 g: no ship motion survey can
    use) is integrated but starts the settling again from the current state; a
    heave beyond ``HEAVE_LIMIT_M`` is zeroed and settles again.
    """

    def __init__(self, period_s: float = 25.0, damping: float = 0.9, auto: bool = False,
                 max_gap_s: float = 0.1, accel_limit_mps2: float = 9.81) -> None:
        for name, value, lo, hi in (("period_s", period_s, 1.0, 200.0), ("damping", damping, *DAMPING_RANGE),
                                    ("max_gap_s", max_gap_s, 1e-4, 10.0),
                                    ("accel_limit_mps2", accel_limit_mps2, 0.1, 1e3)):
            if not (lo <= value <= hi):
                raise ValueError(f"RealtimeHeave.{name}: expected a number in [{lo}, {hi}], found {value!r}")
        self.damping = float(damping)
        self.auto = bool(auto)
        self.max_gap_s = float(max_gap_s)
        self.accel_limit_mps2 = float(accel_limit_mps2)
        self._user_period_s = float(period_s)
        self._ratio = cutoff_ratio(self.damping)
        self._external_period = False
        self.reset()

    # -- public state -------------------------------------------------------------------
    @property
    def period_s(self) -> float:
        """Heave period in use [s] (the user value, or the auto estimate)."""
        return self._period_s

    @property
    def cutoff_period_s(self) -> float:
        """Corner period ``T_c`` of the sections for ``period_s`` [s] (the ramp ends here)."""
        return self._ratio * self._period_s

    @property
    def time_constant_s(self) -> float:
        """Time constant of the slowest pole at ``period_s`` [s]."""
        return time_constant(self._period_s, self.damping)

    @property
    def settling_time_s(self) -> float:
        """Time from a (re)start after which ``settled`` is True [s]: ramp + 6 time constants."""
        t_c = self.cutoff_period_s
        return (1.0 - RAMP_START) * t_c / RAMP_RATE + SETTLE_TIME_CONSTANTS * self.time_constant_s

    @property
    def settled(self) -> bool:
        """True once the output meets the accuracy of the design (not during a (re)start)."""
        return self._latch_settled() and self._pending_s <= self.max_gap_s

    @property
    def time_since_restart_s(self) -> float:
        """Data time from the last (re)start to the last sample used [s] (``settled`` once >= ``settling_time_s``)."""
        return self._run_s

    @property
    def accel_bias_mps2(self) -> float:
        """Current estimate of the low-frequency acceleration error ``b1`` [m/s^2, + down]."""
        return self._z[2]

    @property
    def zero_crossing_period_s(self) -> float:
        """Mean zero-up-crossing period ``2 pi sqrt(m0 / m2)`` of the heave (Rice) [s]; nan if unknown.

        Estimated in auto mode only, like :attr:`long_period_s`.
        """
        return 2.0 * math.pi * math.sqrt(self._m0 / self._m2) if self._m2 > 0.0 else math.nan

    @property
    def long_period_s(self) -> float:
        """Long-wave period ``T_-2 = 2 pi sqrt(m_-2 / m0)`` of the heave [s]; nan if unknown.

        ``T`` for a sinusoid, 0.89 ``T_p`` for a Pierson-Moskowitz sea, and pulled
        toward a swell under a wind sea (which pulls ``T_z`` toward the wind sea).
        """
        return 2.0 * math.pi * math.sqrt(self._mm2 / self._m0) if self._m0 > 0.0 else math.nan

    # -- control ------------------------------------------------------------------------
    def set_period(self, period_s: float) -> None:
        """Use the heave period ``period_s`` [s] from now on; the corner follows within ``_TICK_S``.

        For an external period estimate (the delayed-heave auto mode of
        :class:`seapath.fusion.heave_delayed.AutoPeriod`): the internal auto estimate
        stops at the first call.
        """
        if not 1.0 <= period_s <= 200.0:
            raise ValueError(f"RealtimeHeave.set_period: expected a number in [1, 200], found {period_s!r}")
        self._period_s = float(period_s)
        self._external_period = True

    def restart(self) -> None:
        """Settle again from the current state (a manoeuvre): short corner, ramp, settling clock."""
        if self._run_s > _TICK_S:                         # not again while already restarting
            self._restart()

    def reset(self) -> None:
        """Forget everything (state, bias estimate, auto statistics) and settle again."""
        self._period_s = self._user_period_s
        self._z = [0.0] * 6
        self._a_prev: float | None = None
        self._out = (math.nan, math.nan)
        self._pending_s = 0.0
        self._m0 = self._m2 = self._mm2 = 0.0          # moments of x_hp, its rate and y ~ its integral
        self._y = self._lp = self._lp_rate = 0.0         # y and the low pass removed from x
        self._stat_s = 0.0
        self.skipped = 0
        self._restart()

    def _restart(self) -> None:
        """Start the gear ramp and the settling clock from the current state."""
        self._run_s = 0.0
        self._next_tick = 0.0
        self._settled = False
        self._set_corner(RAMP_START * self.cutoff_period_s)

    def _latch_settled(self) -> bool:
        if not self._settled and self._run_s >= self.settling_time_s:
            self._settled = True                          # latched until the next restart
        return self._settled

    def _set_corner(self, t_c: float) -> None:
        self._corner_s = t_c
        self._k = _gains(2.0 * math.pi / t_c, self.damping)
        self._w_hp = 2.0 * math.pi / (AUTO_HP_FRACTION * t_c)

    def _tick(self) -> None:
        """Every ``_TICK_S`` of data: auto period, ramp corner, settling time."""
        if self.auto and not self._external_period and self._stat_s >= 0.5 * AUTO_WINDOW_S and self._mm2 > 0.0:
            lo, hi = AUTO_PERIOD_RANGE_S
            target = min(hi, max(lo, AUTO_PERIOD_FACTOR * self.long_period_s))
            self._period_s += (target - self._period_s) * min(1.0, _TICK_S / AUTO_LAG_S)
        self._latch_settled()
        t_c = min(self.cutoff_period_s, RAMP_START * self.cutoff_period_s + RAMP_RATE * self._run_s)
        if abs(t_c - self._corner_s) > 1e-3 * self._corner_s:
            self._set_corner(t_c)
        self._next_tick = self._run_s + _TICK_S

    # -- the 200 Hz path ----------------------------------------------------------------
    def update(self, a_down_mps2: float, dt_s: float) -> tuple[float, float]:
        """Push one sample: ``a_d`` [m/s^2, + down] over the interval ``dt_s`` [s] since the last one.

        Returns ``(heave_m, heave_rate_mps)`` (+ down). See the class docstring for bad input.
        """
        if not 0.0 < dt_s < math.inf:
            raise ValueError(f"RealtimeHeave.update: expected a finite dt_s > 0, found {dt_s!r}")
        a = float(a_down_mps2)
        if a - a != 0.0:                                  # nan or inf: skip the sample
            self.skipped += 1
            self._pending_s += dt_s
            return self._out if self._pending_s <= self.max_gap_s else (math.nan, math.nan)
        h = dt_s + self._pending_s
        self._pending_s = 0.0
        a0 = self._a_prev
        self._a_prev = a
        if a0 is None or h > self.max_gap_s:              # first sample or gap: restart
            z = self._z
            z[0] = z[1] = 0.0
            self._restart()
            self._out = (0.0, 0.0)
            return self._out
        x, v, b1, b2, b3, b4 = _heun(*self._z, *self._k, a0, a, h)
        self._z = [x, v, b1, b2, b3, b4]
        self._run_s += h
        if self.auto:
            self._moments(x, v, h)
        self._out = (x, v)
        if self._run_s >= self._next_tick:
            self._tick()
        if abs(a) > self.accel_limit_mps2 or abs(x) > HEAVE_LIMIT_M:
            self._disturbed(abs(x) > HEAVE_LIMIT_M)
        return self._out

    def update_run(self, a_down_mps2: list[float], dt_s: list[float], restart: list[bool],
                   read_settled: list[bool]) -> tuple[list[float], list[float], list[bool]]:
        """:meth:`update` over a run of samples (floats), with the state in locals: ``(heave, rate, settled)`` lists.

        After sample ``i``, ``restart[i]`` calls :meth:`restart` and ``read_settled[i]``
        reads :attr:`settled` (which latches it; False is reported where it is not read),
        in that order, as a caller of :meth:`update` doing the same would. The
        arithmetic is :meth:`update`'s, operation for operation; any sample but a
        plain one (skipped, first, after a gap, with a tick due or beyond the
        limits) goes through :meth:`update` itself. For the replay's blocks, where
        the call per sample was most of the cost of surge and sway (two filters, 200 Hz).
        """
        xs, vs, flags, out = [], [], [], self._out
        x, v, b1, b2, b3, b4, k1, k2, k3, g2, g3, g4, a0, pending, run_s, tick, latched, st = self._run_state()
        gap, limit, auto, inf = self.max_gap_s, self.accel_limit_mps2, self.auto, math.inf
        for a, dt, again, read in zip(a_down_mps2, dt_s, restart, read_settled):
            h = dt + pending
            plain = 0.0 < dt < inf and a - a == 0.0 and a0 is not None and h <= gap and run_s + h < tick \
                and abs(a) <= limit
            if plain:                                     # update()'s Heun step
                x, v, b1, b2, b3, b4 = _heun(x, v, b1, b2, b3, b4, k1, k2, k3, g2, g3, g4, a0, a, h)
                run_s += h
                pending, a0, out = 0.0, a, (x, v)
                if auto:
                    self._moments(x, v, h)
            if not plain or abs(x) > HEAVE_LIMIT_M or (again and run_s > _TICK_S):
                self._put_run_state([x, v, b1, b2, b3, b4], a0, pending, run_s, latched, out)
                if not plain:
                    out = self.update(a, dt)
                elif abs(x) > HEAVE_LIMIT_M:
                    self._disturbed(True)
                    out = self._out
                if again:
                    self.restart()
                x, v, b1, b2, b3, b4, k1, k2, k3, g2, g3, g4, a0, pending, run_s, tick, latched, st = \
                    self._run_state()
            if read and not latched and run_s >= st:
                latched = True
            xs.append(out[0])
            vs.append(out[1])
            flags.append(read and latched and pending <= gap)
        self._put_run_state([x, v, b1, b2, b3, b4], a0, pending, run_s, latched, out)
        return xs, vs, flags

    def _run_state(self) -> tuple:
        """What :meth:`update_run` keeps in locals: ``z``, the gains, ``a_prev``, the carried interval, the
        run time, the next tick, the settled latch and the settling time."""
        return (*self._z, *self._k, self._a_prev, self._pending_s, self._run_s, self._next_tick, self._settled,
                self.settling_time_s)

    def _put_run_state(self, z: list[float], a_prev: float | None, pending_s: float, run_s: float, settled: bool,
                       out: tuple[float, float]) -> None:
        """Back from :meth:`update_run`'s locals (before a call that reads or changes the state, and at its end)."""
        self._z, self._a_prev, self._pending_s, self._run_s, self._settled, self._out = \
            z, a_prev, pending_s, run_s, settled, out

    def _moments(self, x: float, v: float, h: float) -> None:
        """Auto mode: windowed moments of the heave above ``AUTO_HP_FRACTION T_c`` (module docstring)."""
        w_hp = self._w_hp                                 # x_hp = x - LP(x), semi-implicit Euler
        self._lp_rate += h * (w_hp * w_hp * (x - self._lp) - math.sqrt(2.0) * w_hp * self._lp_rate)
        self._lp += h * self._lp_rate
        x_hp = x - self._lp
        y = self._y = self._y + h * (x_hp - self._y / AUTO_LEAK_S)
        w = h / min(AUTO_WINDOW_S, self._stat_s + h)
        self._m0 += w * (x_hp * x_hp - self._m0)
        v_hp = v - self._lp_rate
        self._m2 += w * (v_hp * v_hp - self._m2)
        self._mm2 += w * (y * y - self._mm2)
        self._stat_s += h

    def _disturbed(self, zero: bool) -> None:
        """Large disturbance: settle again from the current state (zeroed if the heave ran away)."""
        if zero:
            self._z = [0.0, 0.0] + self._z[2:]
            self._out = (0.0, 0.0)
        self.restart()

