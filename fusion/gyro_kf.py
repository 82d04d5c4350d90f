"""Gyro error Kalman filter (Figure 1, block 12).

Error state, closed loop (estimates are fed back and the state reset to zero)::

    x = [eps_n (3), db_b (3)]

``eps_n`` is the attitude error in the navigation frame, defined by
``C_nb_true = (I + [eps_n x]) C_nb_est``, i.e. the small rotation that carries the
computed attitude onto the truth. ``db_b = b_true - b_est`` is the residual gyro
bias in the body frame. With the gyro output compensated by ``b_est``, the error
propagates as (see ARCHITECTURE.md for the derivation)::

    d eps_n / dt = -C_nb db_b + w_arw        d db_b / dt = w_bias

Earth rate is removed from the gyro output in the attitude integration (block 10),
so the bias state sees only the sensor's own error. The measurements are the
components of the instantaneous attitude error vector ``e_n`` of block 11: the tilt
errors from the direction of gravity (eq. 9) and, when available, the heading error
from an external heading or the magnetometer (eq. 10), with ``H = [I 0]`` rows.
When the vessel turns, ``C_nb`` changes and the horizontal bias components become
separately observable; the vertical bias is observable only through heading aiding.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class GyroKfNoise:
    """Process noise: gyro angle random walk [rad/sqrt(s)], bias random walk [rad/s/sqrt(s)]."""

    arw_rad_sqrt_s: float
    bias_rw_rad_s_sqrt_s: float


class GyroErrorKf:
    """Six-state closed-loop Kalman filter for attitude error and gyro bias."""

    def __init__(self, noise: GyroKfNoise, sigma_tilt0_rad: float, sigma_heading0_rad: float,
                 sigma_bias0_rad_s: float) -> None:
        self.noise = noise
        self.x = np.zeros(6)
        self.P = np.diag([sigma_tilt0_rad**2, sigma_tilt0_rad**2, sigma_heading0_rad**2]
                         + [sigma_bias0_rad_s**2] * 3)

    def predict(self, dt_s: float, C_nb: Array) -> None:
        """Propagate over ``dt_s`` with the mean attitude ``C_nb`` of the interval."""
        Phi = np.eye(6)
        Phi[0:3, 3:6] = -C_nb * dt_s
        q_a = self.noise.arw_rad_sqrt_s**2 * dt_s
        q_b = self.noise.bias_rw_rad_s_sqrt_s**2 * dt_s
        Q = np.diag([q_a] * 3 + [q_b] * 3)
        # bias random walk integrates into attitude: cross terms of the exact discretisation
        Q[0:3, 0:3] += C_nb @ C_nb.T * (q_b * dt_s**2 / 3.0)
        Q[0:3, 3:6] = -C_nb * (q_b * dt_s / 2.0)
        Q[3:6, 0:3] = Q[0:3, 3:6].T
        self.x = Phi @ self.x
        self.P = Phi @ self.P @ Phi.T + Q
        self._symmetrize()

    def update(self, z: Array, axes: Array, R: Array) -> Array:
        """Measurement update of the attitude-error components ``axes`` (subset of 0, 1, 2).

        z: measured errors [rad] (m,); R: (m, m) noise covariance. Returns the
        normalised innovation squared per component (for gating and health).
        """
        axes = np.asarray(axes, dtype=int)
        H = np.zeros((axes.size, 6))
        H[np.arange(axes.size), axes] = 1.0
        y = np.asarray(z, dtype=float) - H @ self.x
        S = H @ self.P @ H.T + R
        K = self.P @ H.T @ np.linalg.inv(S)
        IKH = np.eye(6) - K @ H
        self.x = self.x + K @ y
        self.P = IKH @ self.P @ IKH.T + K @ R @ K.T      # Joseph form keeps P positive definite
        self._symmetrize()
        return y**2 / np.diag(S)

    def innovation_variance(self, axis: int, r: float) -> float:
        return float(self.P[axis, axis] + r)

    def take_correction(self) -> tuple[Array, Array]:
        """Return (eps_n, db_b) for feedback and reset the error state to zero."""
        eps, db = self.x[0:3].copy(), self.x[3:6].copy()
        self.x[:] = 0.0
        return eps, db

    def _symmetrize(self) -> None:
        self.P = 0.5 * (self.P + self.P.T)

    @property
    def sigma_attitude(self) -> Array:
        return np.sqrt(np.diag(self.P)[0:3])

    @property
    def sigma_bias(self) -> Array:
        return np.sqrt(np.diag(self.P)[3:6])
