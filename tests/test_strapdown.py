"""Block 10 and block 8 kernels: quaternion integration, coning and sculling."""
import math

import numpy as np

from seapath.fusion import rotation as rot
from seapath.fusion import strapdown as sd


def _integrate(q, increments, coning=True):
    prev = prev2 = (0.0, 0.0, 0.0)
    for d in increments:
        d = tuple(d)
        phi = sd.coning_rotation(d, prev, prev2) if coning else d
        q = sd.qnormalize(sd.attitude_update(q, phi, (0.0, 0.0, 0.0)))
        prev2, prev = prev, d
    return q


def test_series_expansion_matches_closed_form():
    for phi in ([0.01, -0.02, 0.005], [0.1, 0.0, 0.0], [1e-6, 2e-6, -3e-6]):
        q_series = np.array(sd.exp_series(tuple(phi)))
        q_exact = rot.rotvec_to_quat(phi)
        a = np.linalg.norm(phi) / 2
        # 4-term truncation error is O(a^4/24) before normalisation
        assert np.allclose(q_series, q_exact, atol=a**4 / 24 * 1.01 + 1e-15)


def test_constant_rate_integration_closed_form():
    w = np.array([0.3, -0.1, 0.2])           # rad/s about a fixed axis: commuting motion
    dt, n = 0.005, 2000
    q = _integrate((1.0, 0.0, 0.0, 0.0), [w * dt] * n)
    assert np.allclose(q, rot.quat_normalize(rot.rotvec_to_quat(w * dt * n)), atol=1e-12)


def _coning_increments(alpha, Omega, dt, n, sub=8):
    """Exact angle increments (integral of omega_b) of q(t) = exp(alpha/2 (cos Wt, sin Wt, 0))."""
    def omega(t):
        s = math.sin(alpha / 2)
        q = np.array([math.cos(alpha / 2), s * math.cos(Omega * t), s * math.sin(Omega * t), 0.0])
        qd = np.array([0.0, -s * Omega * math.sin(Omega * t), s * Omega * math.cos(Omega * t), 0.0])
        return 2.0 * rot.quat_mul(rot.quat_conj(q), qd)[1:]
    xg, wg = np.polynomial.legendre.leggauss(sub)
    out = []
    for k in range(n):
        t0 = k * dt
        ts = t0 + (xg + 1) * dt / 2
        out.append(sum(wi * omega(ti) for wi, ti in zip(wg, ts)) * dt / 2)
    q0 = np.array([math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0])
    qT = np.array([math.cos(alpha / 2), math.sin(alpha / 2) * math.cos(Omega * n * dt),
                   math.sin(alpha / 2) * math.sin(Omega * n * dt), 0.0])
    return out, q0, qT


def test_coning_correction_removes_coning_drift():
    # 10 Hz, 0.01 rad machinery coning at 200 Hz for 10 s (the paper's worst machinery case)
    inc, q0, qT = _coning_increments(0.01, 2 * math.pi * 10, 0.005, 2000)
    err = {}
    for coning in (False, True):
        q = np.array(_integrate(tuple(q0), inc, coning))
        err[coning] = np.linalg.norm(rot.quat_to_rotvec(rot.quat_mul(rot.quat_conj(qT), q)))
    assert err[True] < err[False] / 500       # the correction removes the pseudo-coning drift
    assert err[True] < 1e-6                   # rad after 10 s (1/12 form alone: 1.0e-5)


def test_coning_two_past_samples_beats_one():
    inc, q0, _ = _coning_increments(0.01, 2 * math.pi * 10, 0.005, 400)
    _, _, qT = _coning_increments(0.01, 2 * math.pi * 10, 0.005, 400)
    q_two = np.array(_integrate(tuple(q0), inc))
    q = tuple(q0)
    prev = (0.0, 0.0, 0.0)
    for d in inc:                                      # classic one-previous-sample form, 1/12
        d = tuple(d)
        c = sd.cross(prev, d)
        q = sd.qnormalize(sd.attitude_update(q, tuple(d[i] + c[i] / 12 for i in range(3)), (0, 0, 0)))
        prev = d
    err = lambda x: np.linalg.norm(rot.quat_to_rotvec(rot.quat_mul(rot.quat_conj(qT), np.asarray(x))))
    assert err(q_two) < err(q) / 10


def test_sculling_rotation_term():
    # constant rotation about z with constant body specific force along x: exact dv in the
    # start frame is the integral of Rz(w t) f dt; the compensated body increment matches it
    w, f, dt = 2.0, np.array([1.0, 0.0, 0.0]), 0.01
    dth = (0.0, 0.0, w * dt)
    dv = tuple(f * dt)
    got = np.array(sd.sculling_dv(dth, dv, dth, dv))
    exact = np.array([math.sin(w * dt) / w, (1 - math.cos(w * dt)) / w, 0.0])
    assert abs(got[1] - exact[1]) < 1e-8       # first-order rotation term exact to O(dtheta^3)
    assert abs(got[0] - exact[0]) < 1e-6       # second-order term dtheta x (dtheta x dv) / 6 neglected


def test_rotate_matches_dcm():
    q = tuple(rot.euler_to_quat(0.2, -0.1, 2.0))
    v = (1.0, 2.0, 3.0)
    assert np.allclose(sd.rotate(q, v), rot.quat_to_dcm(q) @ v)
    assert np.allclose(sd.rotate_inverse(q, v), rot.quat_to_dcm(q).T @ v)
    assert np.allclose(sd.quat_to_euler(q), (0.2, -0.1, 2.0))
    assert np.allclose(sd.euler_to_quat(0.2, -0.1, 2.0), q)
