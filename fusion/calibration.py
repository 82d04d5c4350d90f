"""A-priori sensor error compensation from a factory calibration (Figure 1, blocks 4, 5, 6).

The sensor model of the seed paper, section 5: a sensor triad measures in a
non-orthogonal sensor frame ``s``, related to the body frame by a near-orthonormal
matrix ``C_sb`` (the paper's ``C_b^s``: rows are the sensor axes' unit vectors in
body coordinates, 6 independent small angles), and each axis applies a measurement
function, 2nd order in temperature and 3rd order in the measured quantity::

    m_i = f_c,i(T, x_s,i) = b0 + b1 T' + b2 T'^2 + (1 + s0 + s1 T' + s2 T'^2) x + n2 x^2 + n3 x^3
    T' = T - T_ref,   x_s = C_sb @ x_b

8 parameters per axis, 24 per triad, plus the 6 angles of ``C_sb``: the paper's 30
parameters of the rate channel. The compensation inverts it, eq. (2)::

    x_b = C_sb^-1 f_c^-1(T, m_s)

``f_c`` is monotonic and close to a straight line, so two Newton steps from the
linear solution invert it to machine precision for any realistic rate.
The magnetometer adds the vessel's hard iron ``h_b`` [T] and soft iron ``S``::

    b_meas_b = S @ b_true_b + h_b   ->   b_true_b = S^-1 (b_meas_b - h_b)

Units: rate rad/s, specific force m/s^2, magnetic field T, temperature deg C.
An absent temperature (nan) is taken as ``T_ref``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def misalignment_matrix(angles_rad: Array) -> Array:
    """``C_sb`` from 6 small angles ``(a_xy, a_xz, a_yx, a_yz, a_zx, a_zy)`` [rad].

    Sensor axis x lies along ``normalize(1, a_xy, a_xz)`` in body coordinates, y along
    ``normalize(a_yx, 1, a_yz)`` and z along ``normalize(a_zx, a_zy, 1)``.
    """
    a = np.asarray(angles_rad, dtype=float).reshape(6)
    rows = np.array([[1.0, a[0], a[1]], [a[2], 1.0, a[3]], [a[4], a[5], 1.0]])
    return rows / np.linalg.norm(rows, axis=1, keepdims=True)


def misalignment_angles(C_sb: Array) -> Array:
    """Inverse of :func:`misalignment_matrix` (rows are rescaled to a unit diagonal)."""
    C = np.asarray(C_sb, dtype=float)
    r = C / np.diag(C)[:, None]
    return np.array([r[0, 1], r[0, 2], r[1, 0], r[1, 2], r[2, 0], r[2, 1]])


@dataclass(frozen=True)
class TriadCalibration:
    """Factory calibration of one sensor triad (gyro, accelerometer or magnetometer).

    bias:         (3, 3) per axis ``[b0, b1, b2]`` in unit, unit/K, unit/K^2
    scale:        (3, 3) per axis ``[s0, s1, s2]`` (dimensionless, /K, /K^2)
    nonlinearity: (3, 2) per axis ``[n2, n3]`` in 1/unit, 1/unit^2
    angles:       (6,) misalignment angles of ``C_sb`` [rad]
    """

    bias: Array = field(default_factory=lambda: np.zeros((3, 3)))
    scale: Array = field(default_factory=lambda: np.zeros((3, 3)))
    nonlinearity: Array = field(default_factory=lambda: np.zeros((3, 2)))
    angles: Array = field(default_factory=lambda: np.zeros(6))
    t_ref_c: float = 20.0

    def __post_init__(self) -> None:
        for name, shape in (("bias", (3, 3)), ("scale", (3, 3)), ("nonlinearity", (3, 2)), ("angles", (6,))):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != shape:
                raise ValueError(f"{name}: expected shape {shape}, found {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name}: non-finite calibration parameter")
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        C = misalignment_matrix(self.angles)
        object.__setattr__(self, "_C_bs", np.linalg.inv(C))
        object.__setattr__(self, "_identity", not (self.bias.any() or self.scale.any()
                                                   or self.nonlinearity.any() or self.angles.any()))

    @property
    def C_sb(self) -> Array:
        return misalignment_matrix(self.angles)

    @property
    def is_identity(self) -> bool:
        return self._identity  # type: ignore[attr-defined]

    def _poly(self, temperature_c: Array) -> tuple[Array, Array]:
        """Bias and scale (N, 3) at the temperatures (N,)."""
        tp = np.where(np.isfinite(temperature_c), temperature_c - self.t_ref_c, 0.0)[:, None, None]
        powers = np.concatenate([np.ones_like(tp), tp, tp**2], axis=2)      # (N, 1, 3)
        bias = np.sum(self.bias[None] * powers, axis=2)
        scale = 1.0 + np.sum(self.scale[None] * powers, axis=2)
        return bias, scale

    def forward(self, x_b: Array, temperature_c: Array) -> Array:
        """Measurement model: body-frame truth (N, 3) -> sensor-frame measurement (N, 3)."""
        x_b = np.atleast_2d(x_b)
        temp = np.broadcast_to(np.asarray(temperature_c, dtype=float), x_b.shape[:1])
        x_s = x_b @ self.C_sb.T
        bias, scale = self._poly(temp)
        n2, n3 = self.nonlinearity[:, 0], self.nonlinearity[:, 1]
        return bias + scale * x_s + n2 * x_s**2 + n3 * x_s**3

    def compensate(self, m_s: Array, temperature_c: Array) -> Array:
        """Eq. (2): sensor-frame measurement (N, 3) -> body-frame quantity (N, 3)."""
        m_s = np.atleast_2d(np.asarray(m_s, dtype=float))
        if self.is_identity:
            return m_s.copy()
        temp = np.broadcast_to(np.asarray(temperature_c, dtype=float), m_s.shape[:1])
        bias, scale = self._poly(temp)
        n2, n3 = self.nonlinearity[:, 0], self.nonlinearity[:, 1]
        x = (m_s - bias) / scale
        for _ in range(3):   # Newton on g(x) = bias + scale x + n2 x^2 + n3 x^3 - m
            g = bias + scale * x + n2 * x**2 + n3 * x**3 - m_s
            x = x - g / (scale + 2.0 * n2 * x + 3.0 * n3 * x**2)
        return x @ self._C_bs.T  # type: ignore[attr-defined]


@dataclass(frozen=True)
class MagCalibration:
    """Magnetometer: triad calibration plus vessel hard iron ``hard_iron_t`` [T] and soft iron ``soft_iron``."""

    triad: TriadCalibration = field(default_factory=TriadCalibration)
    hard_iron_t: Array = field(default_factory=lambda: np.zeros(3))
    soft_iron: Array = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        h = np.array(self.hard_iron_t, dtype=float).reshape(3)
        S = np.array(self.soft_iron, dtype=float).reshape(3, 3)
        if not (np.all(np.isfinite(h)) and np.all(np.isfinite(S))):
            raise ValueError("magnetometer hard/soft iron: non-finite parameter")
        if abs(np.linalg.det(S)) < 1e-3:
            raise ValueError("magnetometer soft iron matrix is singular")
        object.__setattr__(self, "hard_iron_t", h)
        object.__setattr__(self, "soft_iron", S)
        object.__setattr__(self, "_S_inv", np.linalg.inv(S))

    def compensate(self, m_s: Array, temperature_c: Array) -> Array:
        """Measured field (N, 3) [T] -> earth field in body frame (N, 3) [T]."""
        b = self.triad.compensate(m_s, temperature_c)
        return (b - self.hard_iron_t) @ self._S_inv.T  # type: ignore[attr-defined]


@dataclass(frozen=True)
class ImuCalibration:
    """The full factory calibration of an IMU: gyro, accelerometer and magnetometer."""

    serial: str = "identity"
    gyro: TriadCalibration = field(default_factory=TriadCalibration)
    accel: TriadCalibration = field(default_factory=TriadCalibration)
    mag: MagCalibration = field(default_factory=MagCalibration)

    @property
    def increments_identity(self) -> bool:
        """True when :meth:`compensate_increments` returns its input (gyro and accelerometer uncalibrated)."""
        return self.gyro.is_identity and self.accel.is_identity

    def compensate_increments(self, dtheta_s: Array, dv_s: Array, dt: Array,
                              temperature_c: Array) -> tuple[Array, Array]:
        """Apply eq. (2) to increments (N, 3) over intervals ``dt`` (N,): via the mean rate."""
        dt = np.asarray(dt, dtype=float).reshape(-1, 1)
        if self.increments_identity:
            return np.array(dtheta_s, dtype=float), np.array(dv_s, dtype=float)
        w = self.gyro.compensate(dtheta_s / dt, temperature_c) * dt
        a = self.accel.compensate(dv_s / dt, temperature_c) * dt
        return w, a
