"""Custom gtsam factors of the GNSS smoother, with analytic Jacobians.

gtsam 4.3 has no GNSS velocity factor and no heading factor for ``Pose3``; both
are ``CustomFactor`` callbacks. The Pose3 tangent is ``[dtheta, dt]`` with right
perturbation ``R' = R Exp(dtheta)``, so ``d(R u)/d dtheta = -R [u x]``.

* GNSS velocity at the antenna (lever arm ``L`` from IMU to antenna, body frame)::

      e = v + R (w_b x L) - z_vel          (w_b: bias-corrected gyro rate, fixed per epoch)

  H_pose = [-R [u x], 0] with ``u = w_b x L``; H_vel = I.

* With the lever arm as a variable ``L`` (estimated online, :mod:`seapath.fusion.smoother`)::

      e = t + R L - z_pos                  H_pose = [-R [L x], R], H_L = R
      e = v + R (w_b x L) - z_vel          H_pose = [-R [(w_b x L) x], 0], H_vel = I, H_L = R [w_b x]

  (the translation perturbation is ``t' = t + R dt``, as gtsam's ``Pose3`` retracts).

* External true heading (dual-antenna GNSS, gyrocompass)::

      e = wrap(atan2(R10, R00) - psi)

  With ``x = R00, y = R10``: R'00 = R00 + R01 dz - R02 dy and R'10 = R10 + R11 dz - R12 dy,
  so d(yaw)/d dtheta = [0, y R02 - x R12, x R11 - y R01] / (x^2 + y^2).

Both are pinned against numerical derivatives in ``tests/test_gnss_factors.py``.
"""
from __future__ import annotations

import math

import gtsam
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def _skew(v: Array) -> Array:
    x, y, z = np.asarray(v, dtype=float).tolist()
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def velocity_error(R: Array, v: Array, u_b: Array, z: Array, rows: int = 3) -> tuple[Array, Array, Array]:
    """Error and Jacobians (pose rows x 6, velocity rows x 3) of the lever-arm velocity factor.

    ``rows = 2`` uses the horizontal components only (course and speed over ground
    from RMC/VTG carry no vertical velocity).
    """
    e, H_pose = _velocity_terms(R, v, u_b, _skew(u_b), z, rows)
    return e, H_pose, np.eye(3)[:rows]


def _velocity_terms(R: Array, v: Array, u_b: Array, u_x: Array, z: Array, rows: int) -> tuple[Array, Array]:
    """Error and pose Jacobian of :func:`velocity_error`, with ``u_x = [u_b x]`` made once per factor."""
    e = (v + R @ u_b - z[:3])[:rows]
    H_pose = np.zeros((rows, 6))
    H_pose[:, :3] = (-R @ u_x)[:rows]
    return e, H_pose


def heading_error(R: Array, psi: float) -> tuple[Array, Array]:
    """Error (1,) and Jacobian (1x6) of the heading factor."""
    (x, r01, r02), (y, r11, r12) = R[:2].tolist()
    e = math.atan2(y, x) - psi
    e = (e + math.pi) % (2.0 * math.pi) - math.pi
    d = x * x + y * y
    H = np.zeros((1, 6))
    H[0, 1] = (y * r02 - x * r12) / d
    H[0, 2] = (x * r11 - y * r01) / d
    return np.array([e]), H


def velocity_factor(x_key: int, v_key: int, z_vel_n: Array, u_b: Array,
                    model: gtsam.noiseModel.Base) -> gtsam.CustomFactor:
    """GNSS velocity of the antenna: ``v + R (w x L) = z`` (model dimension 3, or 2 for horizontal)."""
    z = np.array(z_vel_n, dtype=float)                # copies
    u = np.array(u_b, dtype=float)
    rows = model.dim()
    u_x, H_vel = _skew(u), np.eye(3)[:rows]           # fixed per factor: only the state changes

    def err(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> Array:
        R = values.atPose3(x_key).rotation().matrix()
        e, Hp = _velocity_terms(R, values.atVector(v_key), u, u_x, z, rows)
        if H is not None:
            H[0] = Hp
            H[1] = H_vel
        return e

    return gtsam.CustomFactor(model, [x_key, v_key], err)


def position_lever_error(pose_R: Array, pose_t: Array, L: Array, z: Array) -> tuple[Array, Array, Array]:
    """Error (3,) and Jacobians (3x6 pose, 3x3 lever) of the antenna position with the lever arm a variable."""
    RL = pose_R @ L
    H_pose = np.empty((3, 6))
    H_pose[:, :3] = -pose_R @ _skew(L)
    H_pose[:, 3:] = pose_R
    return pose_t + RL - z, H_pose, pose_R


def velocity_lever_error(R: Array, v: Array, w_b: Array, L: Array, z: Array,
                         rows: int = 3) -> tuple[Array, Array, Array, Array]:
    """Error and Jacobians (pose, velocity, lever) of the antenna velocity with the lever arm a variable."""
    u = np.cross(w_b, L)
    e, H_pose = _velocity_terms(R, v, u, _skew(u), z, rows)
    return e, H_pose, np.eye(3)[:rows], (R @ _skew(w_b))[:rows]


def position_lever_factor(x_key: int, l_key: int, z_pos: Array, model: gtsam.noiseModel.Base) -> gtsam.CustomFactor:
    """GNSS antenna position ``t + R L = z`` with the lever arm ``L`` (Point3) a variable."""
    z = np.array(z_pos, dtype=float)

    def err(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> Array:
        pose = values.atPose3(x_key)
        e, Hp, Hl = position_lever_error(pose.rotation().matrix(), pose.translation(), values.atPoint3(l_key), z)
        if H is not None:
            H[0] = Hp
            H[1] = Hl
        return e

    return gtsam.CustomFactor(model, [x_key, l_key], err)


def velocity_lever_factor(x_key: int, v_key: int, l_key: int, z_vel_n: Array, w_b: Array,
                          model: gtsam.noiseModel.Base) -> gtsam.CustomFactor:
    """GNSS antenna velocity ``v + R (w x L) = z`` with the lever arm ``L`` a variable (dimension 3 or 2)."""
    z = np.array(z_vel_n, dtype=float)
    w = np.array(w_b, dtype=float)
    rows = model.dim()

    def err(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> Array:
        R = values.atPose3(x_key).rotation().matrix()
        e, Hp, Hv, Hl = velocity_lever_error(R, values.atVector(v_key), w, values.atPoint3(l_key), z, rows)
        if H is not None:
            H[0] = Hp
            H[1] = Hv
            H[2] = Hl
        return e

    return gtsam.CustomFactor(model, [x_key, v_key, l_key], err)


def heading_factor(x_key: int, heading_rad: float, model: gtsam.noiseModel.Base) -> gtsam.CustomFactor:
    """External true heading of the body x axis in the smoother frame."""
    psi = float(heading_rad)

    def err(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> Array:
        e, Hp = heading_error(values.atPose3(x_key).rotation().matrix(), psi)
        if H is not None:
            H[0] = Hp
        return e

    return gtsam.CustomFactor(model, [x_key], err)
