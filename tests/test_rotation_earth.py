"""Rotations and the WGS84 model: hand-derived values and invariants."""
import math

import numpy as np
import pytest

from seapath.fusion import DEG, earth, rotation as rot



def test_euler_dcm_quat_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(200):
        r, p, h = rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(0, 2 * np.pi)
        C = rot.euler_to_dcm(r, p, h)
        assert np.allclose(C @ C.T, np.eye(3), atol=1e-12)
        q = rot.euler_to_quat(r, p, h)
        assert np.allclose(rot.quat_to_dcm(q), C, atol=1e-12)
        assert np.allclose(rot.dcm_to_quat(C), q, atol=1e-12)
        assert np.allclose(rot.dcm_to_euler(C), (r, p, h), atol=1e-9)


def test_sign_conventions_worked_examples():
    # roll + starboard down: the starboard axis (y) points partly down (+z in NED)
    C = rot.euler_to_dcm(10 * DEG, 0, 0)
    assert C[2, 1] > 0
    # pitch + bow up: the forward axis points partly up (-z in NED)
    C = rot.euler_to_dcm(0, 10 * DEG, 0)
    assert C[2, 0] < 0
    # heading 90 deg: forward axis points east
    C = rot.euler_to_dcm(0, 0, 90 * DEG)
    assert np.allclose(C @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    # rotating a vector: q * v * q^-1 equals C v
    q = rot.euler_to_quat(0.1, -0.2, 0.3)
    v = np.array([0.3, -1.0, 2.0])
    qv = rot.quat_mul(rot.quat_mul(q, np.r_[0, v]), rot.quat_conj(q))[1:]
    assert np.allclose(qv, rot.euler_to_dcm(0.1, -0.2, 0.3) @ v)


def test_rotvec_quat_round_trip_and_small_angles():
    for phi in ([0.3, -0.2, 0.1], [1e-10, 0, 0], [0, 0, 3.0]):
        q = rot.rotvec_to_quat(phi)
        assert np.isclose(np.linalg.norm(q), 1.0)
        assert np.allclose(rot.quat_to_rotvec(q), phi, atol=1e-12)


def test_euler_rates_body_rate():
    # pure heading rate with roll: body rate has components on y and z
    w = rot.euler_rates_to_body_rate(30 * DEG, 0.0, 0.0, 0.0, 1.0)
    assert np.allclose(w, [0, math.sin(30 * DEG), math.cos(30 * DEG)])


def test_wgs84_values():
    assert earth.gravity(0.0, 0.0) == pytest.approx(9.7803253359, abs=1e-9)
    assert earth.gravity(math.pi / 2, 0.0) == pytest.approx(9.8321849378, abs=1e-9)
    assert earth.gravity(0.0, 1000.0) == pytest.approx(9.7803253359 - 3.08e-3, abs=2e-5)
    rm, rn = earth.radii(0.0)
    assert rn == pytest.approx(earth.A)
    assert rm == pytest.approx(earth.A * (1 - earth.E2))
    w = earth.earth_rate_n(60 * DEG)
    assert w[0] > 0 and w[2] < 0 and np.linalg.norm(w) == pytest.approx(earth.OMEGA_IE)


def test_geodetic_ecef_ned_round_trip():
    ref = (63.4 * DEG, 10.4 * DEG, 30.0)
    lat, lon, h = earth.ecef_to_lla(earth.lla_to_ecef(*ref))
    assert np.allclose([lat, lon], ref[:2], atol=1e-13) and h == pytest.approx(30.0, abs=1e-6)
    p = np.array([[1000.0, -2000.0, 5.0], [0.0, 0.0, -10.0]])
    lla = earth.ned_to_lla(p, ref)
    back = earth.lla_to_ned(*lla, ref)
    assert np.allclose(back, p, atol=1e-6)
    # 1 km north is about 1 km / R_M of latitude
    rm, _ = earth.radii(ref[0])
    assert lla[0][0] - ref[0] == pytest.approx(1000.0 / (rm + 30.0), rel=1e-3)
