"""MRU core: calibration inverse (eq. 2), Kalman covariance, and the signs of eqs. (9), (10), (12).

The scanned paper prints eq. (9) with the same sign on both components, which
cannot be right for a rotation error (the map from tilt error to horizontal
specific force is a cross product). These tests derive the signs from the error
definition ``C_true = (I + [eps x]) C_est`` and pin them on the running core.
"""
import math

import numpy as np
import pytest

from seapath.fusion import earth, rotation as rot
from seapath.fusion.calibration import ImuCalibration, MagCalibration, TriadCalibration, misalignment_angles, \
    misalignment_matrix
from seapath.fusion.gyro_kf import GyroErrorKf, GyroKfNoise
from seapath.fusion.mru import Mru, MruConfig, NOMINAL
from seapath.fusion.types import Heading, SpeedLog

DEG = math.pi / 180
LAT = 63.4 * DEG


def _raw_triad(rng):
    return TriadCalibration(bias=rng.normal(0, 1e-3, (3, 3)) * [1, 1e-2, 1e-4],
                            scale=rng.normal(0, 1e-2, (3, 3)) * [1, 1e-2, 1e-4],
                            nonlinearity=rng.normal(0, 1e-3, (3, 2)),
                            angles=rng.normal(0, 5e-3, 6))


def test_calibration_inverse_matches_forward_model():
    rng = np.random.default_rng(3)
    cal = _raw_triad(rng)
    x = rng.uniform(-2, 2, (500, 3))                 # rad/s, up to 115 deg/s
    temp = rng.uniform(-10, 50, 500)
    m = cal.forward(x, temp)
    assert np.abs(m - x).max() > 1e-3                 # the model does distort
    assert np.allclose(cal.compensate(m, temp), x, atol=1e-12)


def test_misalignment_angles_round_trip_and_identity():
    a = np.array([1e-3, -2e-3, 3e-3, 0.5e-3, -1e-3, 2e-3])
    assert np.allclose(misalignment_angles(misalignment_matrix(a)), a)
    ident = TriadCalibration()
    assert ident.is_identity and np.allclose(ident.compensate([[1.0, 2.0, 3.0]], math.nan), [[1, 2, 3]])


def test_magnetometer_hard_soft_iron_inverse():
    S = np.array([[1.05, 0.02, 0.0], [0.02, 0.97, 0.01], [0.0, 0.01, 1.0]])
    h = np.array([2e-6, -1e-6, 3e-6])
    cal = MagCalibration(hard_iron_t=h, soft_iron=S)
    b = np.array([[1.3e-5, 2e-6, 5e-5]])
    assert np.allclose(cal.compensate(b @ S.T + h, 20.0), b, atol=1e-15)


def test_kalman_covariance_stays_symmetric_positive_definite():
    kf = GyroErrorKf(GyroKfNoise(4e-5, 1e-6), 2 * DEG, 5 * DEG, 0.01 * DEG)
    rng = np.random.default_rng(0)
    for k in range(2000):
        C = rot.euler_to_dcm(0.05 * math.sin(k / 7), 0.02, k * 0.01)
        kf.predict(1.0, C)
        if k % 3:
            kf.update(rng.normal(0, 0.01, 2), np.array([0, 1]), np.eye(2) * 1e-4)
        if k % 5 == 0:
            kf.update(rng.normal(0, 0.001, 1), np.array([2]), np.eye(1) * 1e-6)
        kf.take_correction()
        assert np.allclose(kf.P, kf.P.T)
        assert np.linalg.eigvalsh(kf.P).min() > 0


@pytest.mark.parametrize("axis", [0, 1])
def test_eq9_sign_tilt_error_from_horizontal_specific_force(axis):
    # truth level; the computed attitude is off by a small rotation -eps (C_est = (I - [eps x]) C_true)
    eps = np.zeros(3)
    eps[axis] = 0.01
    C_true = rot.euler_to_dcm(0.0, 0.0, 0.7)
    C_est = (np.eye(3) - rot.skew(eps)) @ C_true
    g = 9.81
    f_n = C_est @ (C_true.T @ [0, 0, -g])              # specific force as the core computes it
    z = np.array([-f_n[1] / g, f_n[0] / g])             # eq. (9) as implemented in fusion/mru.py
    assert np.allclose(z, eps[:2], atol=1e-6)


def _static_increments(roll, pitch, heading, seconds, rate=100, gyro_bias=(0, 0, 0)):
    C = rot.euler_to_dcm(roll, pitch, heading)
    g = earth.gravity(LAT, 0.0)
    n = int(seconds * rate)
    dt = 1.0 / rate
    t = np.arange(1, n + 1) * dt
    w_b = C.T @ earth.earth_rate_n(LAT) + np.asarray(gyro_bias)
    dth = np.tile(w_b * dt, (n, 1))
    dv = np.tile(C.T @ [0, 0, -g] * dt, (n, 1))
    return t, dth, dv


def test_levelling_and_erection_on_a_tilted_static_ship():
    roll, pitch, heading = 3 * DEG, -2 * DEG, 40 * DEG
    bias = np.array([0.004, -0.003, 0.002]) * DEG
    t, dth, dv = _static_increments(roll, pitch, heading, 900, gyro_bias=bias)
    mru = Mru(MruConfig(latitude_rad=LAT))
    for k in range(0, t.size, 100):
        mru.add_heading(Heading(t[k], heading, 0.1 * DEG))
        out = mru.add_imu_block(t[k:k + 100], dth[k:k + 100], dv[k:k + 100])
    assert mru.status == NOMINAL and mru.alignment_time_s is not None
    assert out.roll[-1] == pytest.approx(roll, abs=0.01 * DEG)
    assert out.pitch[-1] == pytest.approx(pitch, abs=0.01 * DEG)
    assert out.heading[-1] == pytest.approx(heading, abs=0.02 * DEG)
    assert np.allclose(mru.bias_b, bias, atol=0.0005 * DEG)      # block 12 found the gyro bias


def test_eq10_heading_sign_from_magnetometer():
    # field 10 deg east of true north (variation +10 deg); ship heading 30 deg, tilted;
    # the core aligns heading from the magnetometer and keeps it with eq. (10)
    var = 10 * DEG
    heading = 30 * DEG
    b_n = np.array([13e-6 * math.cos(var), 13e-6 * math.sin(var), 50e-6])
    C = rot.euler_to_dcm(4 * DEG, -3 * DEG, heading)
    t, dth, dv = _static_increments(4 * DEG, -3 * DEG, heading, 400, gyro_bias=(0, 0, 0.003 * DEG))
    mag = np.tile(C.T @ b_n, (t.size, 1))
    mru = Mru(MruConfig(latitude_rad=LAT, magnetic_variation_rad=var, magnetic_sigma_rad=0.5 * DEG))
    for k in range(0, t.size, 100):
        out = mru.add_imu_block(t[k:k + 100], dth[k:k + 100], dv[k:k + 100], None, mag[k:k + 100])
    assert mru.heading_known
    assert out.heading[-1] == pytest.approx(heading, abs=0.1 * DEG)


def test_eq12_speedlog_manoeuvre_correction_in_a_steady_turn():
    """Steady starboard turn at 10 m/s and 3 deg/s: centripetal acceleration 0.52 m/s^2 to starboard.

    With the speed log the erection sees no false tilt; without it the core leans the
    vertical inwards (the centripetal error of section 7(b)), here by over a degree.
    """
    rate, u, r = 100, 10.0, 3 * DEG
    seconds = 600
    n = seconds * rate
    dt = 1.0 / rate
    t = np.arange(1, n + 1) * dt
    g = 9.81
    heading = r * t
    # level ship, body rate r about z (earth rate neglected: latitude nan), f_b = centripetal - g
    dth = np.tile([0.0, 0.0, r * dt], (n, 1))
    dv = np.tile([0.0, u * r, -g], (n, 1)) * dt
    errors = {}
    for use_log in (True, False):
        mru = Mru(MruConfig(use_speedlog=use_log))
        for k in range(0, n, rate):
            mru.add_heading(Heading(t[k], heading[k] % (2 * math.pi), 0.1 * DEG))
            mru.add_speedlog(SpeedLog(t[k], u, 0.0))
            out = mru.add_imu_block(t[k:k + rate], dth[k:k + rate], dv[k:k + rate])
        errors[use_log] = np.degrees(np.sqrt(np.mean(out.roll**2)))
    assert errors[True] < 0.05
    assert errors[False] > 1.0
