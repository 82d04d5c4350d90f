"""The smoother path's fast kernels give the bits of the functions they stand for (or, for the
line fit, lstsq's answer to rounding)."""
import math

import numpy as np
from scipy.spatial.transform import Rotation

from seapath.fusion import earth, rotation
from seapath.fusion.gnss_factors import heading_error, velocity_error
from seapath.fusion.earth import C_ne_point, ecef_to_lla_point, gravity_point, lla_to_ecef_point
from seapath.fusion.smoother_terms import first_true, line_at_zero


def test_one_point_geodesy_matches_the_earth_functions():
    """Bit for bit, except ``ecef_to_lla_point`` on libm's atan2 and hypot (last bit of lat and lon)."""
    rng = np.random.default_rng(3)
    for _ in range(5000):
        lat, lon, h = float(rng.uniform(-1.5, 1.5)), float(rng.uniform(-3.2, 3.2)), float(rng.uniform(-200.0, 3000.0))
        assert lla_to_ecef_point(lat, lon, h) == tuple(earth.lla_to_ecef(lat, lon, h).tolist())
        assert np.array_equal(C_ne_point(lat, lon), earth.C_ne(lat, lon))
        assert gravity_point(lat, h) == float(earth.gravity(lat, h))
        r = earth.lla_to_ecef(lat, lon, h) + 1000.0 * rng.standard_normal(3)
        lat_p, lon_p, h_p = ecef_to_lla_point(*r.tolist())
        lat_a, lon_a, h_a = (float(x) for x in earth.ecef_to_lla(r))
        assert abs(lat_p - lat_a) <= 1e-15 and abs(lon_p - lon_a) <= 1e-15 and abs(h_p - h_a) <= 1e-7


def test_line_at_zero_is_the_least_squares_line_of_lstsq_to_rounding():
    rng = np.random.default_rng(4)
    for n in (3, 4, 17, 40, 41):
        tau = -np.sort(rng.uniform(0.0, 0.2, n))
        y = 0.1 * rng.standard_normal((n, 3)) + np.outer(tau, [0.3, -0.2, 0.1])
        A = np.column_stack([np.ones(n), tau])
        assert np.allclose(line_at_zero(tau, y), np.linalg.lstsq(A, y, rcond=None)[0][0], rtol=0.0, atol=1e-15)
    assert np.array_equal(line_at_zero(np.zeros(4), np.arange(12.0).reshape(4, 3)), [4.5, 5.5, 6.5])   # one instant


def test_first_true_is_the_first_hit_or_the_length():
    for m in ([], [False], [True], [False, True, True], [False] * 5, [True, False]):
        mask = np.array(m, dtype=bool)
        hits = np.flatnonzero(mask)
        assert first_true(mask) == (int(hits[0]) if hits.size else mask.size)


def test_attitude_history_rotations_match_the_rotation_functions_bit_for_bit():
    rng = np.random.default_rng(5)
    for k in range(3000):
        r, p, h = float(rng.uniform(-3.2, 3.2)), float(rng.uniform(-1.5, 1.5)), float(rng.uniform(0.0, 6.3))
        expected = rotation.euler_to_dcm(np.float64(r), np.float64(p), np.float64(h))
        assert np.array_equal(rotation.euler_to_dcm_point(r, p, h), expected)
        scale = (1e-7, 1e-3, 3.0)[k % 3]                                 # near identity (the feedback) and anywhere
        C = Rotation.from_rotvec(scale * rng.standard_normal(3)).as_matrix()
        assert np.array_equal(rotation.rotvec_of_dcm_point(C), rotation.quat_to_rotvec(rotation.dcm_to_quat(C)))
    for C in (np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])):
        assert np.array_equal(rotation.rotvec_of_dcm_point(C), rotation.quat_to_rotvec(rotation.dcm_to_quat(C)))
    bad = np.eye(3)
    bad[0, 1] = math.nan                                                 # not finite: the rotation functions' answer
    assert np.array_equal(rotation.rotvec_of_dcm_point(bad), rotation.quat_to_rotvec(rotation.dcm_to_quat(bad)), equal_nan=True)


def test_factor_kernels_keep_their_values():
    """Worked values: the velocity factor's error and Jacobians, and the heading's, after the rewrite."""
    R = Rotation.from_euler("ZYX", [30.0, 2.0, -1.0], degrees=True).as_matrix()
    u, v, z = np.array([0.1, -0.2, 0.05]), np.array([3.0, 1.0, 0.1]), np.array([3.1, 0.9, 0.0])
    e, Hp, Hv = velocity_error(R, v, u, z, rows=2)
    assert np.array_equal(e, (v + R @ u - z)[:2])
    u_x = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    assert np.array_equal(Hp, np.hstack([(-R @ u_x)[:2], np.zeros((2, 3))])) and np.array_equal(Hv, np.eye(3)[:2])
    e, H = heading_error(R, math.radians(29.0))
    x, y = R[0, 0], R[1, 0]
    assert e[0] == (math.atan2(y, x) - math.radians(29.0) + math.pi) % (2.0 * math.pi) - math.pi
    assert H[0, 1] == (y * R[0, 2] - x * R[1, 2]) / (x * x + y * y)
    assert H[0, 2] == (x * R[1, 1] - y * R[0, 1]) / (x * x + y * y)
