"""Custom GNSS factors: zero error at truth, analytic versus numerical Jacobians."""
import math

import gtsam
import numpy as np
import pytest

from seapath.fusion.gnss_factors import heading_error, heading_factor, velocity_error, velocity_factor
from seapath.fusion import rotation as rot


def _numerical_pose_jacobian(f, pose: gtsam.Pose3, eps=1e-6):
    cols = []
    for i in range(6):
        d = np.zeros(6)
        d[i] = eps
        plus = f(pose.retract(d))
        minus = f(pose.retract(-d))
        cols.append((plus - minus) / (2 * eps))
    return np.column_stack(cols)


@pytest.mark.parametrize("euler", [(0.1, -0.05, 0.3), (0.3, 0.2, 2.9), (-0.2, 0.4, -1.2)])
def test_velocity_factor_jacobians(euler):
    R = rot.euler_to_dcm(*euler)
    pose = gtsam.Pose3(gtsam.Rot3(R), np.array([1.0, 2.0, 3.0]))
    v = np.array([5.0, -1.0, 0.2])
    u = np.cross([0.1, -0.05, 0.02], [-10.0, 2.0, -15.0])
    z = v + R @ u
    e, Hp, Hv = velocity_error(R, v, u, z)
    assert np.allclose(e, 0.0)
    num = _numerical_pose_jacobian(lambda p: velocity_error(p.rotation().matrix(), v, u, z)[0], pose)
    assert np.allclose(Hp, num, atol=1e-7)
    assert np.allclose(Hv, np.eye(3))


@pytest.mark.parametrize("euler", [(0.1, -0.05, 0.3), (0.3, 0.2, 3.1), (-0.2, 0.4, -1.2)])
def test_heading_factor_jacobian_and_wrap(euler):
    R = rot.euler_to_dcm(*euler)
    pose = gtsam.Pose3(gtsam.Rot3(R), np.zeros(3))
    e, H = heading_error(R, euler[2])
    assert abs(e[0]) < 1e-12
    num = _numerical_pose_jacobian(lambda p: heading_error(p.rotation().matrix(), euler[2])[0], pose)
    assert np.allclose(H, num, atol=1e-7)
    e2, _ = heading_error(R, euler[2] + 2 * math.pi - 0.01)      # wraps, not 2 pi
    assert e2[0] == pytest.approx(0.01, abs=1e-9)


def test_custom_factors_inside_gtsam():
    from gtsam.symbol_shorthand import V, X
    R = rot.euler_to_dcm(0.05, -0.02, 1.0)
    u = np.array([0.3, -0.1, 0.05])
    values = gtsam.Values()
    values.insert(X(0), gtsam.Pose3(gtsam.Rot3(R), np.zeros(3)))
    values.insert(V(0), np.array([1.0, 2.0, 0.0]))
    fv = velocity_factor(X(0), V(0), np.array([1.0, 2.0, 0.0]) + R @ u, u, gtsam.noiseModel.Isotropic.Sigma(3, 0.1))
    fh = heading_factor(X(0), 1.0 + 0.01, gtsam.noiseModel.Isotropic.Sigma(1, 0.01))
    assert fv.error(values) == pytest.approx(0.0, abs=1e-18)
    assert fh.error(values) == pytest.approx(0.5, rel=1e-6)        # 0.5 (e / sigma)^2 with e = sigma


def _numerical_vector_jacobian(f, x, eps=1e-6):
    return np.column_stack([(f(x + eps * d) - f(x - eps * d)) / (2 * eps) for d in np.eye(x.size)])


@pytest.mark.parametrize("euler", [(0.1, -0.05, 0.3), (0.3, 0.2, 2.9), (-0.2, 0.4, -1.2)])
def test_lever_arm_factors_jacobians(euler):
    """Position and velocity with the lever arm a variable: zero at truth, analytic = numerical."""
    from seapath.fusion.gnss_factors import position_lever_error, velocity_lever_error
    R = rot.euler_to_dcm(*euler)
    t = np.array([1.0, 2.0, 3.0])
    pose = gtsam.Pose3(gtsam.Rot3(R), t)
    L = np.array([-8.0, 1.5, -12.0])
    w = np.array([0.1, -0.05, 0.02])
    v = np.array([5.0, -1.0, 0.2])
    zp, zv = t + R @ L, v + R @ np.cross(w, L)
    e, Hp, Hl = position_lever_error(R, t, L, zp)
    assert np.allclose(e, 0.0)
    num = _numerical_pose_jacobian(lambda p: position_lever_error(p.rotation().matrix(), p.translation(), L, zp)[0],
                                   pose)
    assert np.allclose(Hp, num, atol=1e-6)
    assert np.allclose(Hl, _numerical_vector_jacobian(lambda x: position_lever_error(R, t, x, zp)[0], L), atol=1e-7)
    for rows in (3, 2):
        e, Hp, Hv, Hl = velocity_lever_error(R, v, w, L, zv, rows)
        assert np.allclose(e, 0.0) and Hp.shape == (rows, 6) and Hl.shape == (rows, 3)
        num = _numerical_pose_jacobian(lambda p: velocity_lever_error(p.rotation().matrix(), v, w, L, zv, rows)[0],
                                       pose)
        assert np.allclose(Hp, num, atol=1e-7)
        assert np.allclose(Hl, _numerical_vector_jacobian(lambda x: velocity_lever_error(R, v, w, x, zv, rows)[0], L),
                           atol=1e-7)


def test_lever_arm_factors_inside_gtsam():
    from gtsam.symbol_shorthand import L as LK, V, X
    from seapath.fusion.gnss_factors import position_lever_factor, velocity_lever_factor
    R = rot.euler_to_dcm(0.05, -0.02, 1.0)
    lever, w = np.array([-8.0, 1.5, -12.0]), np.array([0.05, 0.02, -0.01])
    values = gtsam.Values()
    values.insert(X(0), gtsam.Pose3(gtsam.Rot3(R), np.zeros(3)))
    values.insert(V(0), np.array([1.0, 2.0, 0.0]))
    values.insert(LK(0), gtsam.Point3(*lever))
    fp = position_lever_factor(X(0), LK(0), R @ lever + np.array([0.1, 0.0, 0.0]), gtsam.noiseModel.Isotropic.Sigma(3, 0.1))
    fv = velocity_lever_factor(X(0), V(0), LK(0), np.array([1.0, 2.0, 0.0]) + R @ np.cross(w, lever), w,
                               gtsam.noiseModel.Isotropic.Sigma(2, 0.1))
    assert fp.error(values) == pytest.approx(0.5, rel=1e-6)
    assert fv.error(values) == pytest.approx(0.0, abs=1e-18)
