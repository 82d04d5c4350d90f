"""Rotations: skew matrices, quaternions, direction cosine matrices, Euler angles.

Conventions are those of :mod:`seapath.fusion` (Hamilton quaternions, scalar
first; ``C_nb`` maps body to navigation; ZYX Euler angles). All functions accept
and return numpy arrays; ``*_many`` variants work on arrays of shape (N, ...).
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def skew(v: ArrayLike) -> Array:
    """Skew-symmetric matrix [v x] such that ``skew(v) @ u == cross(v, u)``."""
    x, y, z = np.asarray(v, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def quat_mul(p: ArrayLike, q: ArrayLike) -> Array:
    """Hamilton product ``p * q`` of scalar-first quaternions, shape (4,) or (N, 4)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def quat_conj(q: ArrayLike) -> Array:
    """Conjugate (inverse for a unit quaternion)."""
    q = np.array(q, dtype=float)
    q[..., 1:] *= -1.0
    return q


def quat_normalize(q: ArrayLike) -> Array:
    """Unit quaternion with non-negative scalar part."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def rotvec_to_quat(phi: ArrayLike) -> Array:
    """Quaternion of the rotation vector ``phi`` (rad), closed form, shape (..., 3) -> (..., 4)."""
    phi = np.asarray(phi, dtype=float)
    angle = np.linalg.norm(phi, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(x)/x with a series for tiny angles (no division by zero)
    small = angle < 1e-8
    k = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate([np.cos(half), k * phi], axis=-1)


def quat_to_rotvec(q: ArrayLike) -> Array:
    """Rotation vector (rad) of a unit quaternion, shape (..., 4) -> (..., 3)."""
    q = quat_normalize(q)
    w = q[..., :1]
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    k = np.where(s < 1e-12, 2.0, angle / np.where(s < 1e-12, 1.0, s))
    return k * v


def quat_to_dcm(q: ArrayLike) -> Array:
    """DCM ``C_nb`` of the quaternion ``q_nb``, shape (..., 4) -> (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    C = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return C.reshape(q.shape[:-1] + (3, 3))


def dcm_to_quat(C: ArrayLike) -> Array:
    """Quaternion ``q_nb`` of the DCM ``C_nb`` (Shepperd's method, single matrix)."""
    C = np.asarray(C, dtype=float)
    tr = np.trace(C)
    cands = np.array([tr, C[0, 0], C[1, 1], C[2, 2]])
    i = int(np.argmax(cands))
    if i == 0:
        w = 0.5 * np.sqrt(1.0 + tr)
        q = [w, (C[2, 1] - C[1, 2]) / (4 * w), (C[0, 2] - C[2, 0]) / (4 * w), (C[1, 0] - C[0, 1]) / (4 * w)]
    elif i == 1:
        x = 0.5 * np.sqrt(1.0 + 2 * C[0, 0] - tr)
        q = [(C[2, 1] - C[1, 2]) / (4 * x), x, (C[0, 1] + C[1, 0]) / (4 * x), (C[0, 2] + C[2, 0]) / (4 * x)]
    elif i == 2:
        y = 0.5 * np.sqrt(1.0 + 2 * C[1, 1] - tr)
        q = [(C[0, 2] - C[2, 0]) / (4 * y), (C[0, 1] + C[1, 0]) / (4 * y), y, (C[1, 2] + C[2, 1]) / (4 * y)]
    else:
        z = 0.5 * np.sqrt(1.0 + 2 * C[2, 2] - tr)
        q = [(C[1, 0] - C[0, 1]) / (4 * z), (C[0, 2] + C[2, 0]) / (4 * z), (C[1, 2] + C[2, 1]) / (4 * z), z]
    return quat_normalize(q)


def euler_to_dcm(roll: ArrayLike, pitch: ArrayLike, heading: ArrayLike) -> Array:
    """``C_nb = Rz(heading) Ry(pitch) Rx(roll)``; broadcasts over arrays -> (..., 3, 3)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    ch, sh = np.cos(heading), np.sin(heading)
    C = np.stack(
        np.broadcast_arrays(
            ch * cp, ch * sp * sr - sh * cr, ch * sp * cr + sh * sr,
            sh * cp, sh * sp * sr + ch * cr, sh * sp * cr - ch * sr,
            -sp, cp * sr, cp * cr,
        ),
        axis=-1,
    )
    return C.reshape(C.shape[:-1] + (3, 3))


def dcm_to_euler(C: ArrayLike) -> tuple[Array, Array, Array]:
    """(roll, pitch, heading) in rad of ``C_nb``, heading in [0, 2 pi); shape (..., 3, 3)."""
    C = np.asarray(C, dtype=float)
    roll = np.arctan2(C[..., 2, 1], C[..., 2, 2])
    pitch = np.arcsin(np.clip(-C[..., 2, 0], -1.0, 1.0))
    heading = np.mod(np.arctan2(C[..., 1, 0], C[..., 0, 0]), 2 * np.pi)
    return roll, pitch, heading


def euler_to_quat(roll: ArrayLike, pitch: ArrayLike, heading: ArrayLike) -> Array:
    """Quaternion ``q_nb`` for ZYX Euler angles (rad); broadcasts -> (..., 4)."""
    hr, hp, hh = 0.5 * np.asarray(roll), 0.5 * np.asarray(pitch), 0.5 * np.asarray(heading)
    cr, sr, cp, sp, ch, sh = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hh), np.sin(hh)
    q = np.stack(
        np.broadcast_arrays(
            ch * cp * cr + sh * sp * sr,
            ch * cp * sr - sh * sp * cr,
            ch * sp * cr + sh * cp * sr,
            sh * cp * cr - ch * sp * sr,
        ),
        axis=-1,
    )
    return quat_normalize(q)


def quat_to_euler(q: ArrayLike) -> tuple[Array, Array, Array]:
    """(roll, pitch, heading) of ``q_nb``; heading in [0, 2 pi)."""
    return dcm_to_euler(quat_to_dcm(q))


def wrap_pi(angle: ArrayLike) -> Array:
    """Wrap an angle (rad) into [-pi, pi)."""
    return np.mod(np.asarray(angle) + np.pi, 2 * np.pi) - np.pi


def euler_rates_to_body_rate(roll: ArrayLike, pitch: ArrayLike, droll: ArrayLike,
                             dpitch: ArrayLike, dheading: ArrayLike) -> Array:
    """Body rate ``omega_nb_b`` (rad/s, (..., 3)) from ZYX Euler angles and their time derivatives."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    p = droll - dheading * sp
    q = dpitch * cr + dheading * sr * cp
    r = -dpitch * sr + dheading * cr * cp
    return np.stack(np.broadcast_arrays(p, q, r), axis=-1)


# ---------------------------------------------------------------- one rotation, on floats
# For the GNSS aiding's every estimate: the functions above, operation for operation (the same bits).

def euler_to_dcm_point(roll: float, pitch: float, heading: float) -> Array:
    """:func:`euler_to_dcm` of one attitude: the same products, on floats (the same bits)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    ch, sh = math.cos(heading), math.sin(heading)
    return np.array([[ch * cp, ch * sp * sr - sh * cr, ch * sp * cr + sh * sr],
                     [sh * cp, sh * sp * sr + ch * cr, sh * sp * cr - ch * sr],
                     [-sp, cp * sr, cp * cr]])


def _unit_quat(q: list[float]) -> list[float]:
    """:func:`quat_normalize` on floats."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    q = [x / n for x in q]
    return [-x for x in q] if q[0] < 0.0 else q


def rotvec_of_dcm_point(C: Array) -> Array:
    """``quat_to_rotvec(dcm_to_quat(C))`` on floats (the same operations, so the
    same bits; numpy's ``arctan2``, whose SIMD version differs from libm's in the last bit)."""
    m = C.tolist()
    (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = m
    if not all(math.isfinite(x) for row in m for x in row):
        return quat_to_rotvec(dcm_to_quat(C))
    tr = c00 + c11 + c22
    cands = [tr, c00, c11, c22]
    i = cands.index(max(cands))                     # Shepperd: the largest of the four
    if i == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        q = [w, (c21 - c12) / (4 * w), (c02 - c20) / (4 * w), (c10 - c01) / (4 * w)]
    elif i == 1:
        x = 0.5 * math.sqrt(1.0 + 2 * c00 - tr)
        q = [(c21 - c12) / (4 * x), x, (c01 + c10) / (4 * x), (c02 + c20) / (4 * x)]
    elif i == 2:
        y = 0.5 * math.sqrt(1.0 + 2 * c11 - tr)
        q = [(c02 - c20) / (4 * y), (c01 + c10) / (4 * y), y, (c12 + c21) / (4 * y)]
    else:
        z = 0.5 * math.sqrt(1.0 + 2 * c22 - tr)
        q = [(c10 - c01) / (4 * z), (c02 + c20) / (4 * z), (c12 + c21) / (4 * z), z]
    w, x, y, z = _unit_quat(_unit_quat(q))          # dcm_to_quat normalises, quat_to_rotvec again
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 if s < 1e-12 else 2.0 * float(np.arctan2(s, w)) / s
    return np.array([k * x, k * y, k * z])


def quat_to_dcm_point(q: tuple[float, float, float, float]) -> Array:
    """:func:`quat_to_dcm` of one quaternion ``q_nb`` (w, x, y, z floats): the same products, on floats."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
