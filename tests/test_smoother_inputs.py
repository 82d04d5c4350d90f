"""What the smoother makes of its IMU input before gtsam sees it: rotation term, lever-arm rate."""
import math

import numpy as np
from scipy.spatial.transform import Rotation

from seapath.fusion import earth
from seapath.fusion.smoother import GnssSmoother, SmootherConfig
from seapath.fusion.smoother_terms import lever_velocity_b, rotation_compensated


def test_rotation_term_puts_the_velocity_increment_in_the_start_axes():
    """Constant body rate w and specific force f over dt: the exact increment in the axes at the
    start of the interval is int_0^dt Exp(w tau) f dtau; dv + dtheta x dv / 2 matches it to
    O(dt^3), the bare dv only to O(dt^2)."""
    w, f, dt = np.array([0.3, -0.2, 0.1]), np.array([0.5, 0.2, -9.8]), 0.005
    tau = (np.arange(2000) + 0.5) / 2000 * dt
    exact = np.mean(Rotation.from_rotvec(np.outer(tau, w)).apply(f), axis=0) * dt
    got = rotation_compensated(w[None] * dt, f[None] * dt)[0]
    assert np.linalg.norm(got - exact) < 1e-3 * np.linalg.norm(f * dt - exact)


def _smoother_with_rates(t_mid: np.ndarray, w: np.ndarray) -> GnssSmoother:
    sm = GnssSmoother(SmootherConfig())
    sm._rates.extend(zip(t_mid.tolist(), w))
    return sm


def test_lever_arm_rate_follows_the_hull_without_lag():
    """A rate changing linearly (a hull rolling) is met exactly at the state's time: the window is centred."""
    dt = 0.005
    t_mid = np.arange(400) * dt + dt / 2
    slope, w0 = np.array([0.02, -0.01, 0.005]), np.array([0.1, 0.05, -0.02])
    sm = _smoother_with_rates(t_mid, w0 + np.outer(t_mid, slope))
    t = 1.0
    assert np.allclose(sm._hull_rate(t), w0 + slope * t, atol=1e-12)
    # a ship's motion passes whole: a 5 s roll of 5 deg/s amplitude, a 2 s and a 1 s pitch
    # (missed by 0.4 %, 2.4 % and 9 % with the Hann mean of 0.38 s used before: a lever arm
    # fitted to the rates came out that much too long)
    for period, tol in ((5.0, 1e-4), (2.0, 1e-4), (1.0, 1e-3)):
        for phase in (0.0, 0.7, 1.9):
            w_wave = 0.087 * np.sin(2 * np.pi * t_mid / period + phase)
            sm = _smoother_with_rates(t_mid, np.column_stack([w_wave, 0 * w_wave, 0 * w_wave]))
            assert abs(sm._hull_rate(t)[0] - 0.087 * np.sin(2 * np.pi * t / period + phase)) < tol * 0.087, period


def test_lever_arm_rate_rejects_mount_vibration():
    """10-50 Hz vibration of the IMU mount does not move the antenna: at most 0.05 % of it passes
    (the straight line through the last 0.2 s kept about half of it at 10 Hz)."""
    dt = 0.005
    t_mid = np.arange(400) * dt + dt / 2
    worst = 0.0
    for f in np.arange(10.0, 50.0, 0.25):
        for phase in (0.0, 0.7, 1.9):
            w = np.sin(2 * np.pi * f * t_mid + phase)
            sm = _smoother_with_rates(t_mid, np.column_stack([w, w, w]))
            worst = max(worst, float(np.max(np.abs(sm._hull_rate(1.0)))))
    assert worst < 5e-4


def test_lever_arm_rate_averages_the_gyro_white_noise():
    dt, sigma = 0.005, 6e-4                                      # 0.15 deg/sqrt(h) at 200 Hz
    rng = np.random.default_rng(3)
    errs = []
    for _ in range(400):
        t_mid = np.arange(100) * dt + dt / 2
        sm = _smoother_with_rates(t_mid, sigma * rng.standard_normal((100, 3)))
        errs.append(sm._hull_rate(0.25))
    assert np.std(errs) < 0.3 * sigma                            # a 5 Hz low-pass: about 0.2 sigma


def test_antenna_at_rest_on_the_rotating_earth_has_no_lever_arm_velocity():
    """A gyro at rest senses the Earth rate; the antenna's velocity over ground is zero."""
    lat = math.radians(63.4)
    w_ie_n = earth.earth_rate_n(lat)
    R = Rotation.from_euler("ZYX", [40.0, 2.0, -3.0], degrees=True).as_matrix()   # C_nb
    w_b = R.T @ w_ie_n
    lever = np.array([-10.0, 2.0, -15.0])
    assert np.linalg.norm(np.cross(w_b, lever)) > 1e-3            # 1.3 mm/s if the Earth rate were kept
    assert np.allclose(lever_velocity_b(w_b, R, w_ie_n, lever), 0.0, atol=1e-15)
    roll_rate = np.array([0.05, 0.0, 0.0])                       # a rolling hull: (0, 15, 2) * 0.05 m/s
    assert np.allclose(lever_velocity_b(w_b + roll_rate, R, w_ie_n, lever), [0.0, 0.75, 0.1], atol=1e-12)
