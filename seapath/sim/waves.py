"""Sea-state spectrum and vessel wave response as a bank of analytic sinusoids.

Problem: the simulator needs vessel motion in a seaway whose angles, rates and
accelerations are known exactly. A sum of sinusoids has exact derivatives, so
the irregular sea is discretised into a few dozen random-phase components and
each component drives the six degrees of freedom through simple response
amplitude operators (RAOs).

Assumptions (plausible, not naval-architecture exact):

* JONSWAP spectrum (``gamma = 1`` gives Pierson-Moskowitz) with significant
  wave height ``Hs`` and peak period ``Tp``. The band ``[0.5, 3.0] * omega_p``
  is cut into equal bins, one component per bin at a random frequency inside
  it, amplitude ``sqrt(2 S(omega) d_omega)``, uniform random phase. The
  amplitudes are then scaled so that ``4 sqrt(sum a^2 / 2) == Hs`` exactly.
* The **absolute** wave frequency is used (no encounter-frequency shift) and
  the wave direction relative to the bow is a constant of the scenario: the
  response does not change in turns. This keeps every component a pure
  sinusoid in time.
* Elevation ``eta = Re(A exp(i omega t))`` at the CG, positive up, deep water,
  waves coming *from* ``mu`` relative to the bow (0 head sea, 90 from the
  starboard beam, 180 following sea). RAOs relative to ``A``:

  - heave (+ down): ``-H_L(omega)`` with the length roll-off
    ``H_L = 1 / sqrt(1 + (omega / omega_L)^4)``, ``omega_L^2 = 2 pi g / L``
    (waves shorter than the ship average out);
  - pitch (+ bow up) follows the surface slope along the ship:
    ``i k cos(mu) * pitch_gain * H_L``;
  - roll (+ starboard down) follows minus the slope across the ship through a
    damped resonance at the roll natural period and a beam roll-off:
    ``-i k sin(mu) * roll_gain * H_B / (1 - (omega/omega_r)^2 + 2 i zeta omega/omega_r)``;
  - surge/sway: the orbital displacement ``-i A`` along the propagation
    direction ``-(cos mu, sin mu)``, times ``surge_sway_gain * H_L``;
  - yaw: ``i k sin(2 mu) / 2 * yaw_gain * H_L``.

* Degrees of freedom are ordered ``DOF = (surge, sway, heave, roll, pitch, yaw)``,
  metres and radians; surge/sway are in the axes of the manoeuvring heading.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

G_WAVE = 9.81                      # gravity for the dispersion relation [m/s^2]
DOF = ("surge", "sway", "heave", "roll", "pitch", "yaw")
_ANGULAR = {"roll", "pitch", "yaw"}


@dataclass(frozen=True)
class SeaState:
    """Irregular long-crested sea: JONSWAP ``Hs``, ``Tp``, peak enhancement ``gamma``."""

    hs_m: float
    tp_s: float
    gamma: float = 3.3
    direction_deg: float = 30.0    # waves come from this angle relative to the bow, + starboard
    n_components: int = 32
    band_low: float = 0.5          # lowest frequency as a multiple of omega_p
    band_high: float = 3.0         # highest frequency as a multiple of omega_p


@dataclass(frozen=True)
class ShipResponse:
    """Parameters of the simple RAOs (see the module docstring)."""

    length_m: float = 80.0
    beam_m: float = 16.0
    roll_period_s: float = 11.0
    roll_damping: float = 0.08       # ratio of critical damping
    roll_gain: float = 0.6           # effective fraction of the wave slope felt in roll
    pitch_gain: float = 0.8
    yaw_gain: float = 0.2
    surge_sway_gain: float = 0.4


@dataclass(frozen=True)
class Harmonic:
    """One deterministic sinusoid on a degree of freedom (slow DP drift, yaw oscillation).

    ``x(t) = amplitude * cos(2 pi t / period_s + phase)``; amplitude in metres for
    surge/sway/heave and in **degrees** for roll/pitch/yaw.
    """

    dof: str
    amplitude: float
    period_s: float
    phase_deg: float = 0.0


@dataclass(frozen=True)
class Vibration:
    """Machinery vibration: angular coning and linear shaking.

    Angular: ``roll = a cos(w t)``, ``pitch = a sin(w t)`` (two axes in quadrature,
    i.e. coning), ``yaw = a_z cos(w t)``. Linear: acceleration amplitudes
    ``(surge, sway, heave)`` [m/s^2] at ``linear_freq_hz``.
    """

    angular_freq_hz: float = 10.0
    angular_amplitude_rad: float = 0.0
    yaw_amplitude_rad: float = 0.0
    linear_freq_hz: float = 17.0
    linear_accel_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class HarmonicBank:
    """``x_dof(t) = Re(sum_i coef[i, dof] exp(i omega[i] t))``: omega (M,) rad/s, coef (M, 6)."""

    omega: Array
    coef: CArray

    def evaluate(self, t: Array) -> tuple[Array, Array, Array]:
        """Values, first and second time derivatives, each (N, 6), at times ``t`` (N,) [s]."""
        t = np.asarray(t, dtype=float)
        if self.omega.size == 0:
            z = np.zeros((t.size, 6))
            return z, z.copy(), z.copy()
        phase = np.outer(t, self.omega)
        c, s = np.cos(phase), np.sin(phase)
        c1 = 1j * self.omega[:, None] * self.coef
        c2 = -(self.omega[:, None] ** 2) * self.coef
        out = []
        for k in (self.coef, c1, c2):
            out.append(c @ k.real - s @ k.imag)
        return out[0], out[1], out[2]

    def __add__(self, other: "HarmonicBank") -> "HarmonicBank":
        return HarmonicBank(np.concatenate([self.omega, other.omega]),
                            np.concatenate([self.coef, other.coef]))


def empty_bank() -> HarmonicBank:
    """A bank without components (calm water, no vibration)."""
    return HarmonicBank(np.zeros(0), np.zeros((0, 6), dtype=complex))


def jonswap(omega: Array, hs_m: float, tp_s: float, gamma: float = 3.3) -> Array:
    """JONSWAP spectral density S(omega) [m^2 s/rad], scaled so that its integral is Hs^2/16."""
    wp = 2.0 * np.pi / tp_s

    def shape(w: Array) -> Array:
        w = np.maximum(np.asarray(w, dtype=float), 1e-6)
        sigma = np.where(w <= wp, 0.07, 0.09)
        r = np.exp(-((w - wp) ** 2) / (2.0 * sigma**2 * wp**2))
        return w**-5 * np.exp(-1.25 * (wp / w) ** 4) * gamma**r

    grid = np.linspace(0.2 * wp, 12.0 * wp, 4000)
    y = shape(grid)
    m0 = float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(grid)))
    return shape(omega) * (hs_m**2 / 16.0) / m0


def wave_components(sea: SeaState, rng: np.random.Generator) -> tuple[Array, CArray]:
    """Random-phase discretisation: frequencies (M,) [rad/s] and complex amplitudes A (M,) [m]."""
    wp = 2.0 * np.pi / sea.tp_s
    edges = np.linspace(sea.band_low * wp, sea.band_high * wp, sea.n_components + 1)
    dw = np.diff(edges)
    omega = edges[:-1] + rng.random(sea.n_components) * dw
    phase = rng.random(sea.n_components) * 2.0 * np.pi
    amp = np.sqrt(2.0 * jonswap(omega, sea.hs_m, sea.tp_s, sea.gamma) * dw)
    amp *= (sea.hs_m / 4.0) / np.sqrt(np.sum(amp**2) / 2.0)
    return omega, amp * np.exp(1j * phase)


def rolloff(omega: Array, length_m: float) -> Array:
    """``1 / sqrt(1 + (omega/omega_L)^4)`` with ``omega_L^2 = 2 pi g / length``: short waves average out."""
    wl2 = 2.0 * np.pi * G_WAVE / length_m
    return 1.0 / np.sqrt(1.0 + (omega**2 / wl2) ** 2)


def response_coefficients(omega: Array, amp: CArray, sea: SeaState, ship: ShipResponse) -> CArray:
    """Complex DOF amplitudes (M, 6) of the wave components (RAOs of the module docstring)."""
    mu = np.radians(sea.direction_deg)
    k = omega**2 / G_WAVE
    h_l = rolloff(omega, ship.length_m)
    h_b = rolloff(omega, ship.beam_m)
    x = omega * ship.roll_period_s / (2.0 * np.pi)
    h_roll = 1.0 / (1.0 - x**2 + 2j * ship.roll_damping * x)
    coef = np.zeros((omega.size, 6), dtype=complex)
    coef[:, 0] = 1j * np.cos(mu) * ship.surge_sway_gain * h_l * amp
    coef[:, 1] = 1j * np.sin(mu) * ship.surge_sway_gain * h_l * amp
    coef[:, 2] = -h_l * amp
    coef[:, 3] = -1j * k * np.sin(mu) * ship.roll_gain * h_b * h_roll * amp
    coef[:, 4] = 1j * k * np.cos(mu) * ship.pitch_gain * h_l * amp
    coef[:, 5] = 1j * k * 0.5 * np.sin(2.0 * mu) * ship.yaw_gain * h_l * amp
    return coef


def wave_bank(sea: SeaState | None, ship: ShipResponse, rng: np.random.Generator) -> HarmonicBank:
    """The vessel's wave-induced motion as a :class:`HarmonicBank` (empty for ``sea=None``)."""
    if sea is None or sea.hs_m <= 0.0:
        return empty_bank()
    omega, amp = wave_components(sea, rng)
    return HarmonicBank(omega, response_coefficients(omega, amp, sea, ship))


def harmonics_bank(harmonics: tuple[Harmonic, ...]) -> HarmonicBank:
    """Deterministic sinusoids (angles given in degrees) as a bank."""
    if not harmonics:
        return empty_bank()
    omega = np.array([2.0 * np.pi / h.period_s for h in harmonics])
    coef = np.zeros((len(harmonics), 6), dtype=complex)
    for i, h in enumerate(harmonics):
        if h.dof not in DOF:
            raise ValueError(f"harmonic dof must be one of {DOF}, got {h.dof!r}")
        a = np.radians(h.amplitude) if h.dof in _ANGULAR else h.amplitude
        coef[i, DOF.index(h.dof)] = a * np.exp(1j * np.radians(h.phase_deg))
    return HarmonicBank(omega, coef)


def vibration_banks(vib: Vibration | None) -> tuple[HarmonicBank, HarmonicBank]:
    """Machinery vibration as two banks: (linear shaking, angular coning)."""
    if vib is None:
        return empty_bank(), empty_bank()
    wa = 2.0 * np.pi * vib.angular_freq_hz
    wl = 2.0 * np.pi * vib.linear_freq_hz
    ang = np.zeros((1, 6), dtype=complex)
    ang[0, 3] = vib.angular_amplitude_rad                 # roll = a cos(wt)
    ang[0, 4] = -1j * vib.angular_amplitude_rad           # pitch = a sin(wt)
    ang[0, 5] = vib.yaw_amplitude_rad
    lin = np.zeros((1, 6), dtype=complex)
    lin[0, :3] = -np.asarray(vib.linear_accel_mps2, dtype=float) / wl**2   # accel amplitude -> displacement
    return HarmonicBank(np.array([wl]), lin), HarmonicBank(np.array([wa]), ang)


def significant_height(coef: CArray) -> float:
    """``4 sqrt(m0)`` of one DOF's component amplitudes (M,): the design significant value."""
    return float(4.0 * np.sqrt(np.sum(np.abs(coef) ** 2) / 2.0))
