"""MRU core: calibration inverse (eq. 2), Kalman covariance, and the signs of eqs. (9), (10), (12).

The scanned paper prints eq. (9) with the same sign on both components, which
cannot be right for a rotation error (the map from tilt error to horizontal
specific force is a cross product). These tests derive the signs from the error
definition ``C_true = (I + [eps x]) C_est`` and pin them on the running core.
"""
import math

import numpy as np
import pytest

from seapath.fusion import DEG, earth, rotation as rot
from seapath.fusion.calibration import ImuCalibration, MagCalibration, TriadCalibration, misalignment_angles, \
    misalignment_matrix
from seapath.fusion.gyro_kf import GyroErrorKf, GyroKfNoise
from seapath.fusion.mru import Mru, MruConfig
from seapath.fusion.mru_measurements import TiltNoise
from seapath.fusion.types import Heading, SpeedLog, Status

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


def test_tilt_noise_of_waves_is_small_at_the_filter_time_scale_and_whole_at_one_measurement():
    """A beam sea's 8 s oscillation of 0.5 deg in the tilt measurements: white at 1 s, but a filter
    that averages 30 of them sees a fraction of it; red noise (a 200 s wander) keeps its weight."""
    rng = np.random.default_rng(1)
    k = np.arange(600)
    waves = np.c_[0.5 * DEG * np.sin(2 * np.pi * k / 8.0), 0.2 * DEG * np.sin(2 * np.pi * k / 6.3 + 1.0)]
    waves += rng.normal(0.0, 0.02 * DEG, waves.shape)
    noise = TiltNoise(30.0, 120.0, 1.0)
    for z in waves:
        short = noise.update(z, np.full(2, 1.0), 1.0)                     # memory of one measurement
    long_ = noise.update(waves[-1], np.full(2, 1e-12), 1.0)              # memory of thousands
    white = np.mean(waves**2, axis=0)
    assert np.all(short > 0.5 * white)
    assert np.all(long_ < 0.2 * white)
    red = TiltNoise(30.0, 120.0, 1.0)
    wander = np.c_[0.3 * DEG * np.sin(2 * np.pi * k / 200.0), 0.3 * DEG * np.cos(2 * np.pi * k / 200.0)]
    for z in wander:
        r = red.update(z, np.full(2, 1e-12), 1.0)
    assert np.all(r > 3.0 * np.mean(wander**2, axis=0))


def test_tilt_noise_does_not_count_the_filter_corrections():
    """The measurements move with each correction of the attitude: referred back, a converging
    filter is no noise."""
    noise = TiltNoise(30.0, 120.0, 1.0)
    err = np.array([1.0, -0.5]) * DEG
    for _ in range(200):
        noise.update(err, np.full(2, 1e-12), 1.0)
        step = 0.1 * err
        noise.corrected(step)
        err = err - step
    assert np.all(noise.r < (0.001 * DEG) ** 2)


@pytest.mark.parametrize("speedlog", [True, False])
def test_a_fast_turn_is_either_compensated_or_not_claimed(speedlog):
    """20 m/s at 8 deg/s (2.8 m/s^2): eq. (12) at the interval's end heading was 4 deg off and
    left 1.2 deg of tilt, NOMINAL; now it is taken at the middle. Without a speed log the turn
    is missed whole: then the stated sigma must cover the error wherever it says NOMINAL."""
    rate, u, r, g = 100, 20.0, 8 * DEG, 9.81
    n = 400 * rate
    t = np.arange(1, n + 1) / rate
    dth = np.tile([0.0, 0.0, r / rate], (n, 1))
    dv = np.tile([0.0, u * r, -g], (n, 1)) / rate
    mru = Mru(MruConfig(use_speedlog=speedlog))
    roll, sig, status = [], [], []
    for k in range(0, n, rate):
        mru.add_heading(Heading(t[k], (r * t[k]) % (2 * math.pi), 0.1 * DEG))
        if speedlog:
            mru.add_speedlog(SpeedLog(t[k], u, 0.0))
        out = mru.add_imu_block(t[k:k + rate], dth[k:k + rate], dv[k:k + rate])
        roll.append(out.roll[-1])
        sig.append(float(np.max(mru.kf.sigma_attitude[0:2])))
        status.append(mru.status)
    roll, sig = np.abs(np.array(roll)), np.array(sig)
    nominal = np.array(status) == Status.NOMINAL
    if speedlog:
        assert nominal[-100:].all() and np.max(roll[-100:]) < 0.05 * DEG
    else:
        assert np.all(roll[nominal] < np.maximum(3 * sig[nominal], 0.1 * DEG))


def test_a_turn_without_a_speed_log_after_a_calm_straight_is_not_claimed():
    """Aligned on a calm straight course (its tilt noise measured small), then a 3 deg/s turn of
    40 s at 8 m/s with no speed log: 2.4 deg of centripetal tilt the core cannot see in its
    noise until it is over. The yaw rate times the unknown speed enters the tilt's noise, so
    the stated sigma covers the error wherever the core says NOMINAL."""
    rate, u, g = 100, 8.0, 9.81
    n = 400 * rate
    t = np.arange(1, n + 1) / rate
    r = np.where((t > 200.0) & (t <= 240.0), 3 * DEG, 0.0)
    heading = np.cumsum(r) / rate
    dth = np.c_[np.zeros(n), np.zeros(n), r / rate]
    dv = np.c_[np.zeros(n), u * r, np.full(n, -g)] / rate
    mru = Mru(MruConfig(use_speedlog=False))
    worst = 0.0
    for k in range(0, n, rate):
        mru.add_heading(Heading(t[k], heading[k] % (2 * math.pi), 0.1 * DEG))
        out = mru.add_imu_block(t[k:k + rate], dth[k:k + rate], dv[k:k + rate])
        if mru.status == Status.NOMINAL and t[k] > 200.0:
            sig = float(np.max(mru.kf.sigma_attitude[0:2]))
            worst = max(worst, abs(out.roll[-1]) / max(3 * sig, 0.1 * DEG))
    assert mru.aligned_at is not None and mru.aligned_at < 200.0
    assert worst < 1.0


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
    assert mru.status == Status.NOMINAL and mru.alignment_time_s is not None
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
