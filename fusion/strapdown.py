"""Strapdown kernels: angular rate integration (block 10) and sculling (block 8).

Attitude update, eqs. (3)-(8) of the seed paper. The body-to-navigation quaternion
``q_nb`` obeys ``dq/dt = 1/2 q * (0, omega_nb_b)``; over one sample the solution
is the matrix exponential of eq. (7), here evaluated by its series expansion to
4 terms (the paper's "typically 4 terms")::

    q_k = exp(-1/2 [zeta_k]_L) exp(1/2 [phi_k]_R) q_{k-1}

with ``phi_k`` the coning-corrected body rotation vector (eq. (8)) and ``zeta_k``
the rotation of the navigation frame (Earth rate plus transport rate) over the
interval. For the quaternion product ``q * (0, phi)`` the 4x4 matrix ``[phi]_R``
satisfies ``[phi]_R^2 = -|phi|^2 I``, so the 4-term series is

    exp(A) ~ (1 - a^2/2) I + (1 - a^2/6) A,   A = 1/2 [phi]_R, a = |phi|/2,

whose error against the closed form (cos a, sin a/a) is O(a^4 / 24) per step
(3e-11 rad for 0.01 rad increments) and is removed by normalisation.

Coning (non-commutativity) correction, eq. (8), from the current and the two
previous increments (the "past samples" family of Ignagni 1990)::

    phi_k = dtheta_k + 7/60 dtheta_{k-1} x dtheta_k - 1/60 dtheta_{k-2} x dtheta_k

The coefficients match the exact coning term ``alpha^2/2 (lambda - sin lambda)``
(``lambda = Omega h``) through ``lambda^5``; the classic one-previous-sample form
``1/12 dtheta_{k-1} x dtheta_k`` leaves ``lambda^5/60``. With 10 Hz machinery
coning at 200 Hz this is 30-45 times smaller drift (tests/test_strapdown.py).

Velocity increment to the navigation frame with rotation and sculling
compensation (block 8)::

    dv_b' = dv_k + 1/2 dtheta_k x dv_k + 1/12 (dtheta_{k-1} x dv_k + dv_{k-1} x dtheta_k)
    dv_n  = C_nb(t_{k-1}) dv_b'  (minus 1/2 zeta x dv_n for the frame rotation)

Functions work on plain floats (3-tuples, 4-tuples) because they run per sample
inside a Python loop at 200 Hz, where numpy's per-call overhead dominates.
"""
from __future__ import annotations

import math

Vec = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def coning_rotation(dtheta: Vec, dtheta_prev: Vec, dtheta_prev2: Vec = (0.0, 0.0, 0.0)) -> Vec:
    """Eq. (8): coning-corrected rotation vector ``phi_k`` [rad] from three increments."""
    c1 = cross(dtheta_prev, dtheta)
    c2 = cross(dtheta_prev2, dtheta)
    k1, k2 = 7.0 / 60.0, 1.0 / 60.0
    return (dtheta[0] + k1 * c1[0] - k2 * c2[0], dtheta[1] + k1 * c1[1] - k2 * c2[1],
            dtheta[2] + k1 * c1[2] - k2 * c2[2])


def exp_series(phi: Vec) -> Quat:
    """Quaternion of the rotation vector ``phi`` by the 4-term series of eq. (7)."""
    a2 = 0.25 * (phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    c = 1.0 - 0.5 * a2                  # I + A^2/2   (terms 1 and 3)
    s = 0.5 * (1.0 - a2 / 6.0)          # A + A^3/6   (terms 2 and 4), halved angle
    return (c, s * phi[0], s * phi[1], s * phi[2])


def qmul(p: Quat, q: Quat) -> Quat:
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def qnormalize(q: Quat) -> Quat:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def attitude_update(q_nb: Quat, phi_b: Vec, zeta_n: Vec) -> Quat:
    """Eq. (7): advance ``q_nb`` by body rotation ``phi_b`` and nav-frame rotation ``zeta_n``."""
    q = qmul(q_nb, exp_series(phi_b))
    if zeta_n[0] or zeta_n[1] or zeta_n[2]:
        q = qmul(exp_series((-zeta_n[0], -zeta_n[1], -zeta_n[2])), q)
    return q


def rotate(q: Quat, v: Vec) -> Vec:
    """``q * v * conj(q)`` for a unit quaternion (maps b to n for ``q_nb``)."""
    w, x, y, z = q
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    return (v[0] + w * tx + y * tz - z * ty, v[1] + w * ty + z * tx - x * tz, v[2] + w * tz + x * ty - y * tx)


def rotate_inverse(q: Quat, v: Vec) -> Vec:
    """``conj(q) * v * q`` (maps n to b for ``q_nb``)."""
    return rotate((q[0], -q[1], -q[2], -q[3]), v)


def sculling_dv(dtheta: Vec, dv: Vec, dtheta_prev: Vec, dv_prev: Vec) -> Vec:
    """Block 8: rotation- and sculling-compensated velocity increment in the body frame."""
    r = cross(dtheta, dv)
    s1 = cross(dtheta_prev, dv)
    s2 = cross(dv_prev, dtheta)
    return (
        dv[0] + 0.5 * r[0] + (s1[0] + s2[0]) / 12.0,
        dv[1] + 0.5 * r[1] + (s1[1] + s2[1]) / 12.0,
        dv[2] + 0.5 * r[2] + (s1[2] + s2[2]) / 12.0,
    )


def _coning_sculling(d0: float, d1: float, d2: float, p0: float, p1: float, p2: float, r0: float, r1: float,
                     r2: float, v0: float, v1: float, v2: float, u0: float, u1: float,
                     u2: float) -> tuple[float, float, float, float, float, float]:
    """Eq. (8) ``coning_rotation`` and block 8 ``sculling_dv`` written out (``Mru._run`` inlines it too).

    ``d``/``v``: this sample's angle and velocity increments, ``p``/``u`` the previous sample's,
    ``r`` the angle increment before that. Returns the rotation vector ``f0..f2`` and the
    sculling-corrected body increment ``b0..b2``.
    """
    k1, k2 = 7.0 / 60.0, 1.0 / 60.0
    f0 = d0 + k1 * (p1 * d2 - p2 * d1) - k2 * (r1 * d2 - r2 * d1)
    f1 = d1 + k1 * (p2 * d0 - p0 * d2) - k2 * (r2 * d0 - r0 * d2)
    f2 = d2 + k1 * (p0 * d1 - p1 * d0) - k2 * (r0 * d1 - r1 * d0)
    b0 = v0 + 0.5 * (d1 * v2 - d2 * v1) + ((p1 * v2 - p2 * v1) + (u1 * d2 - u2 * d1)) / 12.0
    b1 = v1 + 0.5 * (d2 * v0 - d0 * v2) + ((p2 * v0 - p0 * v2) + (u2 * d0 - u0 * d2)) / 12.0
    b2 = v2 + 0.5 * (d0 * v1 - d1 * v0) + ((p0 * v1 - p1 * v0) + (u0 * d1 - u1 * d0)) / 12.0
    return f0, f1, f2, b0, b1, b2


def strapdown_step(q_nb: Quat, dtheta: Vec, dv: Vec, dtheta_prev: Vec, dtheta_prev2: Vec, dv_prev: Vec,
                   zeta_n: Vec) -> tuple[Quat, Vec]:
    """One sample of blocks 8 and 10: ``(q_nb after the sample, dv_n)``.

    The same operations, in the same order, as ``dv_n = rotate(q_nb, sculling_dv(dtheta, dv,
    dtheta_prev, dv_prev))`` and ``qnormalize(attitude_update(q_nb, coning_rotation(dtheta,
    dtheta_prev, dtheta_prev2), zeta_n))``, written out in one function: at 200 Hz the nine
    calls cost more than their arithmetic. ``tests/test_speed_kernels.py`` pins it bit for
    bit against those functions.
    """
    d0, d1, d2 = dtheta
    p0, p1, p2 = dtheta_prev
    r0, r1, r2 = dtheta_prev2
    v0, v1, v2 = dv
    u0, u1, u2 = dv_prev
    f0, f1, f2, b0, b1, b2 = _coning_sculling(d0, d1, d2, p0, p1, p2, r0, r1, r2, v0, v1, v2, u0, u1, u2)
    # block 8: rotate with the attitude at the start of the interval
    w, x, y, z = q_nb
    tx = 2.0 * (y * b2 - z * b1)
    ty = 2.0 * (z * b0 - x * b2)
    tz = 2.0 * (x * b1 - y * b0)
    dv_n = (b0 + w * tx + y * tz - z * ty, b1 + w * ty + z * tx - x * tz, b2 + w * tz + x * ty - y * tx)
    # eq. (7): attitude_update (body rotation, then the navigation frame's), qnormalize
    a2 = 0.25 * (f0 * f0 + f1 * f1 + f2 * f2)
    c = 1.0 - 0.5 * a2
    s = 0.5 * (1.0 - a2 / 6.0)
    e1, e2, e3 = s * f0, s * f1, s * f2
    qw = w * c - x * e1 - y * e2 - z * e3
    qx = w * e1 + x * c + y * e3 - z * e2
    qy = w * e2 - x * e3 + y * c + z * e1
    qz = w * e3 + x * e2 - y * e1 + z * c
    z0, z1, z2 = zeta_n
    if z0 or z1 or z2:
        n0, n1, n2 = -z0, -z1, -z2
        a2 = 0.25 * (n0 * n0 + n1 * n1 + n2 * n2)
        c = 1.0 - 0.5 * a2
        s = 0.5 * (1.0 - a2 / 6.0)
        e1, e2, e3 = s * n0, s * n1, s * n2
        qw, qx, qy, qz = (c * qw - e1 * qx - e2 * qy - e3 * qz, c * qx + e1 * qw + e2 * qz - e3 * qy,
                          c * qy - e1 * qz + e2 * qw + e3 * qx, c * qz + e1 * qy - e2 * qx + e3 * qw)
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if qw < 0.0:
        n = -n
    return (qw / n, qx / n, qy / n, qz / n), dv_n


def quat_to_euler(q: Quat) -> tuple[float, float, float]:
    """(roll, pitch, heading) [rad] of ``q_nb``; heading in [0, 2 pi)."""
    w, x, y, z = q
    c21 = 2.0 * (y * z + w * x)
    c22 = 1.0 - 2.0 * (x * x + y * y)
    c20 = 2.0 * (x * z - w * y)
    c10 = 2.0 * (x * y + w * z)
    c00 = 1.0 - 2.0 * (y * y + z * z)
    roll = math.atan2(c21, c22)
    pitch = math.asin(max(-1.0, min(1.0, -c20)))
    heading = math.atan2(c10, c00) % (2.0 * math.pi)
    return roll, pitch, heading


def euler_to_quat(roll: float, pitch: float, heading: float) -> Quat:
    """``q_nb`` of ZYX Euler angles [rad]."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    ch, sh = math.cos(0.5 * heading), math.sin(0.5 * heading)
    return qnormalize((
        ch * cp * cr + sh * sp * sr,
        ch * cp * sr - sh * sp * cr,
        ch * sp * cr + sh * cp * sr,
        sh * cp * cr - ch * sp * sr,
    ))
