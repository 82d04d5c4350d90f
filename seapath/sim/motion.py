"""Truth motion of a vessel in a seaway: manoeuvres, waves and vibration, analytically.

Problem: every test and benchmark needs a reference trajectory whose attitude,
body rates, velocity and acceleration are exact. Here all of them are sums of
sinusoids and smooth ramps with closed-form first and second derivatives;
only the horizontal position is integrated (in :mod:`seapath.sim.imu`).

Model (frames of :mod:`seapath.fusion`: NED, FRD, ZYX Euler):

* Manoeuvre. Speed over ground ``u(t) = u0 + sum of ramps``. Turn rate
  ``r(t)`` is built of ramps too, the manoeuvring heading is
  ``psi_m = psi0 + integral r``. Ramps are *cycloidal*,
  ``R(s) = s - sin(2 pi s) / (2 pi)`` on ``s in [0, 1]``, so the ramped quantity,
  its rate and its acceleration are continuous (speed, turn rate and angular
  acceleration have no jumps).
* Crab: course minus heading ``beta = crab0 + crab_gain * r`` (a constant
  drift angle plus the sideslip of a turning hull; for a displacement ship
  the CG velocity points outside the bow in a turn, ``crab_gain < 0``).
* Heel in turns: ``roll_turn = heel_gain * u * r`` [rad per m/s^2 of
  centripetal acceleration]. ``heel_gain < 0``: outward heel (displacement
  ship, starboard turn heels to port, roll < 0); ``> 0`` inward (planing craft).
* Waves, slow harmonics and linear machinery vibration: a
  :class:`~seapath.sim.waves.HarmonicBank` adding surge/sway displacement (in
  the manoeuvring axes), heave (+ down), roll, pitch and yaw of the hull.
* Angular machinery vibration (coning) is a vibration of the sensor mount
  about the IMU point: it is added to the attitude the IMU senses (and to the
  truth attitude), but not to the hull rotation that moves lever arms, so it
  causes no lever-arm acceleration (0.002 rad at 10 Hz on a 6 m arm would
  otherwise shake the IMU with 50 m/s^2).
* Attitude: ``roll = roll_turn + x_roll``, ``pitch = trim + x_pitch``,
  ``heading = psi_m + x_yaw``; ``C_nb = euler_to_dcm(roll, pitch, heading)``,
  attitude relative to NED at the navigation reference point (the IMU); the
  tilt between local-level frames at the CG and at the IMU (|L| / R ~ 1e-6 rad)
  is ignored.
* CG velocity over ground, horizontal: ``v_h = Rot(psi_m) w`` with
  ``w = (u cos beta + x_surge', u sin beta + x_sway')``; vertical ``v_d = heave'``.
  Acceleration ``a_h = Rot(psi_m) (w' + r J w)`` with ``J`` the 90 deg rotation.
* A point at lever arm ``L_b`` from the CG moves with
  ``v = v_cg + C_nb (omega_nb_b x L)`` and
  ``a = a_cg + C_nb (omega_dot x L + omega x (omega x L))``, where ``omega`` is
  the hull ``omega_nb_b`` (rotation relative to the local-level frame; the transport rate
  term ``omega_en x L`` ~ 1e-5 m/s is left out consistently everywhere).
* The water current (NED) only changes what the speed log sees:
  water-relative velocity ``= v_cg - current``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from seapath.fusion import rotation
from seapath.sim.waves import (Harmonic, HarmonicBank, SeaState, ShipResponse, Vibration,
                               harmonics_bank, vibration_banks, wave_bank)

Array = NDArray[np.float64]
_TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class Ramp:
    """Smooth (cycloidal) change of a quantity by ``delta`` from ``t_start_s`` over ``duration_s``."""

    t_start_s: float
    duration_s: float
    delta: float


@dataclass(frozen=True)
class Turn:
    """A turn of ``angle_deg`` (+ starboard) at steady rate ``rate_deg_s`` (> 0).

    The rate builds up over ``ramp_s`` and is taken off over ``ramp_s``; the hold
    time is chosen so that the heading changes by exactly ``angle_deg``.
    """

    t_start_s: float
    angle_deg: float
    rate_deg_s: float
    ramp_s: float = 10.0

    def ramps(self) -> tuple[Ramp, Ramp]:
        """The two turn-rate ramps [rad/s] (build-up and take-off)."""
        rate = np.radians(abs(self.rate_deg_s)) * np.sign(self.angle_deg)
        hold = abs(self.angle_deg) / abs(self.rate_deg_s) - self.ramp_s
        if hold < 0.0:
            raise ValueError(f"turn of {self.angle_deg} deg too short for rate {self.rate_deg_s} deg/s "
                             f"and ramp {self.ramp_s} s (needs angle >= rate * ramp)")
        t_off = self.t_start_s + self.ramp_s + hold
        return Ramp(self.t_start_s, self.ramp_s, float(rate)), Ramp(t_off, self.ramp_s, float(-rate))

    @property
    def end_s(self) -> float:
        """Time at which the turn rate is back to zero."""
        return self.t_start_s + abs(self.angle_deg) / abs(self.rate_deg_s) + self.ramp_s


@dataclass(frozen=True)
class MotionProfile:
    """Everything that defines the truth motion of the vessel CG (see the module docstring)."""

    speed_mps: float = 0.0
    speed_changes: tuple[Ramp, ...] = ()
    heading_deg: float = 0.0
    turns: tuple[Turn, ...] = ()
    crab_deg: float = 0.0
    crab_gain_s: float = -1.0
    heel_gain_rad_per_mps2: float = -0.08
    trim_deg: float = 0.0
    sea: SeaState | None = None
    response: ShipResponse = field(default_factory=ShipResponse)
    harmonics: tuple[Harmonic, ...] = ()
    vibration: Vibration | None = None
    current_n_mps: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class Kinematics:
    """Truth of the vessel at times ``t`` (N,); angles rad, CG velocity/acceleration NED.

    ``euler`` (N, 3) is (roll, pitch, heading) with heading *unwrapped*;
    ``euler_rate``/``euler_acc`` their derivatives; ``omega_nb_b``/``omega_dot_b``
    (N, 3) body rate relative to NED and its derivative; ``vel_n``/``acc_n`` (N, 3)
    CG velocity over ground and its rate of change of NED components; ``heave``
    (N,) CG heave [m, + down]; ``water_vel_n`` (N, 2) horizontal velocity
    relative to the water. ``C_nb_hull``/``omega_hull_b``/``omega_dot_hull_b``
    are the hull's rotation without the machinery coning (the coning is a
    vibration of the sensor mount about the IMU point); lever-arm terms use them.
    """

    t: Array
    euler: Array
    euler_rate: Array
    euler_acc: Array
    C_nb: Array
    omega_nb_b: Array
    omega_dot_b: Array
    vel_n: Array
    acc_n: Array
    heave: Array
    water_vel_n: Array
    C_nb_hull: Array
    omega_hull_b: Array
    omega_dot_hull_b: Array


def cycloid(s: Array) -> tuple[Array, Array, Array]:
    """Cycloidal ramp R(s) and its derivatives dR/ds, d2R/ds2; 0 before s=0, 1 after s=1."""
    s = np.clip(s, 0.0, 1.0)
    inside = (s > 0.0) & (s < 1.0)
    r = s - np.sin(_TWO_PI * s) / _TWO_PI
    r1 = np.where(inside, 1.0 - np.cos(_TWO_PI * s), 0.0)
    r2 = np.where(inside, _TWO_PI * np.sin(_TWO_PI * s), 0.0)
    return r, r1, r2


def ramp_sum(ramps: tuple[Ramp, ...], t: Array) -> tuple[Array, Array, Array]:
    """Sum of ramps: value, first and second time derivatives at ``t`` (N,)."""
    v, v1, v2 = (np.zeros_like(t) for _ in range(3))
    for rp in ramps:
        r, r1, r2 = cycloid((t - rp.t_start_s) / rp.duration_s)
        v += rp.delta * r
        v1 += rp.delta * r1 / rp.duration_s
        v2 += rp.delta * r2 / rp.duration_s**2
    return v, v1, v2


def ramp_integral(ramps: tuple[Ramp, ...], t: Array) -> Array:
    """Time integral from -inf to ``t`` of the sum of ramps (closed form)."""
    out = np.zeros_like(t)
    for rp in ramps:
        T = rp.duration_s
        s = np.clip((t - rp.t_start_s) / T, 0.0, 1.0)
        inner = T * (0.5 * s**2 + (np.cos(_TWO_PI * s) - 1.0) / _TWO_PI**2)
        out += rp.delta * (inner + np.maximum(t - rp.t_start_s - T, 0.0))
    return out


def body_rate_derivative(euler: Array, rate: Array, acc: Array) -> Array:
    """Time derivative of ``omega_nb_b`` (N, 3) from ZYX angles, their rates and accelerations."""
    phi, th = euler[:, 0], euler[:, 1]
    d_phi, d_th, d_psi = rate[:, 0], rate[:, 1], rate[:, 2]
    dd_phi, dd_th, dd_psi = acc[:, 0], acc[:, 1], acc[:, 2]
    cr, sr, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    p1 = dd_phi - dd_psi * sp - d_psi * cp * d_th
    q1 = (dd_th * cr - d_th * sr * d_phi + dd_psi * sr * cp
          + d_psi * cr * cp * d_phi - d_psi * sr * sp * d_th)
    r1 = (-dd_th * sr - d_th * cr * d_phi + dd_psi * cr * cp
          - d_psi * sr * cp * d_phi - d_psi * cr * sp * d_th)
    return np.stack([p1, q1, r1], axis=-1)


def _rotation_terms(euler: Array, rate: Array, acc: Array) -> tuple[Array, Array, Array]:
    """``C_nb``, ``omega_nb_b`` and its derivative from Euler angles and their derivatives."""
    C = rotation.euler_to_dcm(euler[:, 0], euler[:, 1], euler[:, 2])
    w = rotation.euler_rates_to_body_rate(euler[:, 0], euler[:, 1], rate[:, 0], rate[:, 1], rate[:, 2])
    return C, w, body_rate_derivative(euler, rate, acc)


def _rot2(psi: Array, w: Array) -> Array:
    """Rotate horizontal vectors (N, 2) from manoeuvring axes to (north, east) by heading ``psi``."""
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([c * w[:, 0] - s * w[:, 1], s * w[:, 0] + c * w[:, 1]], axis=-1)


class VesselMotion:
    """Analytic vessel CG motion for a :class:`MotionProfile`; the seed fixes the wave phases."""

    def __init__(self, profile: MotionProfile, rng: np.random.Generator):
        self.profile = profile
        self.waves: HarmonicBank = wave_bank(profile.sea, profile.response, rng)
        shaking, coning = vibration_banks(profile.vibration)
        self.bank: HarmonicBank = self.waves + harmonics_bank(profile.harmonics) + shaking
        self.coning: HarmonicBank = coning
        self._turn_ramps = tuple(r for turn in profile.turns for r in turn.ramps())

    def _manoeuvre(self, t: Array) -> dict[str, Array]:
        p = self.profile
        u, u1, u2 = ramp_sum(p.speed_changes, t)
        u = u + p.speed_mps
        r, r1, r2 = ramp_sum(self._turn_ramps, t)
        psi = np.radians(p.heading_deg) + ramp_integral(self._turn_ramps, t)
        return dict(u=u, u1=u1, u2=u2, r=r, r1=r1, r2=r2, psi=psi)

    def evaluate(self, t: ArrayLike) -> Kinematics:
        """Exact truth of the CG at times ``t`` [s] (any shape, flattened to (N,))."""
        t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
        p = self.profile
        m = self._manoeuvre(t)
        x, x1, x2 = self.bank.evaluate(t)
        hull = self._attitude(m, x, x1, x2)
        vel_n, acc_n = self._velocity(m, x1, x2)
        water = vel_n[:, :2] - np.asarray(p.current_n_mps, dtype=float)
        C_h, w_h, w1_h = _rotation_terms(*hull)
        if self.coning.omega.size == 0:
            return Kinematics(t, *hull, C_h, w_h, w1_h, vel_n, acc_n, x[:, 2].copy(), water, C_h, w_h, w1_h)
        v = self.coning.evaluate(t)
        euler, rate, acc = (a + b[:, 3:] for a, b in zip(hull, v))
        C, w, w1 = _rotation_terms(euler, rate, acc)
        return Kinematics(t, euler, rate, acc, C, w, w1, vel_n, acc_n, x[:, 2].copy(), water, C_h, w_h, w1_h)

    def _attitude(self, m: dict[str, Array], x: Array, x1: Array, x2: Array) -> tuple[Array, Array, Array]:
        p = self.profile
        g = p.heel_gain_rad_per_mps2
        u, u1, u2, r, r1, r2 = m["u"], m["u1"], m["u2"], m["r"], m["r1"], m["r2"]
        roll = g * u * r + x[:, 3]
        roll1 = g * (u1 * r + u * r1) + x1[:, 3]
        roll2 = g * (u2 * r + 2.0 * u1 * r1 + u * r2) + x2[:, 3]
        euler = np.stack([roll, np.radians(p.trim_deg) + x[:, 4], m["psi"] + x[:, 5]], axis=-1)
        rate = np.stack([roll1, x1[:, 4], r + x1[:, 5]], axis=-1)
        acc = np.stack([roll2, x2[:, 4], r1 + x2[:, 5]], axis=-1)
        return euler, rate, acc

    def _velocity(self, m: dict[str, Array], x1: Array, x2: Array) -> tuple[Array, Array]:
        p = self.profile
        u, u1, r, r1 = m["u"], m["u1"], m["r"], m["r1"]
        beta = np.radians(p.crab_deg) + p.crab_gain_s * r
        beta1 = p.crab_gain_s * r1
        cb, sb = np.cos(beta), np.sin(beta)
        w = np.stack([u * cb + x1[:, 0], u * sb + x1[:, 1]], axis=-1)
        w1 = np.stack([u1 * cb - u * sb * beta1 + x2[:, 0], u1 * sb + u * cb * beta1 + x2[:, 1]], axis=-1)
        jw = np.stack([-w[:, 1], w[:, 0]], axis=-1)
        v_h = _rot2(m["psi"], w)
        a_h = _rot2(m["psi"], w1 + r[:, None] * jw)
        vel_n = np.column_stack([v_h, x1[:, 2]])
        acc_n = np.column_stack([a_h, x2[:, 2]])
        return vel_n, acc_n


@dataclass(frozen=True)
class PointMotion:
    """Motion of a point rigidly attached at ``lever_b`` from the CG: NED offset, velocity, acceleration (N, 3)."""

    offset_n: Array
    vel_n: Array
    acc_n: Array


def point_motion(kin: Kinematics, lever_b: ArrayLike) -> PointMotion:
    """Lever-arm kinematics: ``v = v_cg + C_nb (w x L)``, ``a = a_cg + C_nb (w' x L + w x (w x L))``.

    Uses the hull rotation (without machinery coning), see :class:`Kinematics`.
    """
    L = np.asarray(lever_b, dtype=float)
    w, w1 = kin.omega_hull_b, kin.omega_dot_hull_b
    wxl = np.cross(w, L)
    acc_b = np.cross(w1, L) + np.cross(w, wxl)
    rot = lambda v: np.einsum("nij,nj->ni", kin.C_nb_hull, v)  # noqa: E731
    return PointMotion(kin.C_nb_hull @ L, kin.vel_n + rot(wxl), kin.acc_n + rot(acc_b))


def wrap_heading(heading: Array) -> Array:
    """Heading [rad] wrapped to [0, 2 pi)."""
    return np.mod(heading, _TWO_PI)
