"""Inertial/magnetic sensor error models: exact deterministic part, noise statistics, processes."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from seapath.fusion import rotation
from seapath.sim.sensors import (GRADES, T_REF_C, GaussMarkov, ImuErrorModel, ImuGrade, MagneticField,
                                 TemperatureProfile, Quantiser, draw_sensor_truth, gauss_markov,
                                 measurement_function)
from seapath.sim.simulator import random_streams

DT = 0.005


def _model(grade: ImuGrade, seed: int = 1) -> ImuErrorModel:
    rngs = random_streams(seed)
    truth = draw_sensor_truth(grade, rngs["sensor_truth"])
    return ImuErrorModel(grade, truth, 1.0 / DT, MagneticField(), rngs)


def _motion_increments(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(1, n + 1) * DT
    w = np.stack([0.3 * np.sin(t), 0.2 * np.cos(0.7 * t), 0.1 + 0.05 * np.sin(2 * t)], axis=-1)
    f = np.stack([0.5 * np.cos(t), 0.4 * np.sin(1.3 * t), -9.81 + 0.3 * np.sin(t)], axis=-1)
    return w * DT, f * DT, 20.0 + 15.0 * np.sin(t / 3.0)


def test_ideal_grade_passes_increments_through_unchanged() -> None:
    dth, dv, temp = _motion_increments(100)
    model = _model(GRADES["ideal"])
    m_th, m_dv, bg, ba = model.measure(dth, dv, temp)
    assert np.array_equal(m_th, dth) and np.array_equal(m_dv, dv)
    assert not np.any(bg) and not np.any(ba)
    truth = model.truth
    assert np.array_equal(truth.gyro.C_sb, np.eye(3)) and not np.any(truth.accel.poly)


def _deterministic(grade: ImuGrade) -> ImuGrade:
    """The grade without random processes (white noise, drift) and quantisation."""
    return dataclasses.replace(grade, gyro_bias_instability_deg_s=0.0, gyro_arw_deg_sqrt_h=0.0,
                               accel_bias_instability_mg=0.0, accel_vrw_mps_sqrt_h=0.0, mag_noise_nT=0.0)


def _invert(poly: np.ndarray, C_sb: np.ndarray, temp: np.ndarray, meas: np.ndarray) -> np.ndarray:
    """Body-frame rate from a measurement: x_b = C_sb^-1 f_c^-1(T, m) by Newton iteration (seed eq. (2))."""
    x = meas.copy()
    tp = (temp - T_REF_C)[:, None]
    b0, b1, b2, s0, s1, s2, n2, n3 = poly.T
    for _ in range(20):
        resid = measurement_function(poly, temp, x) - meas
        slope = 1.0 + s0 + s1 * tp + s2 * tp**2 + 2 * n2 * x + 3 * n3 * x**2
        x = x - resid / slope
    return x @ np.linalg.inv(C_sb).T


def test_raw_measurement_is_the_invertible_polynomial_of_the_seed_paper() -> None:
    dth, dv, temp = _motion_increments(400)
    model = _model(_deterministic(GRADES["raw_mems"]), seed=3)
    m_th, m_dv, bg, _ = model.measure(dth, dv, temp)
    g = model.truth.gyro
    expected = measurement_function(g.poly, temp, (dth / DT) @ g.C_sb.T) * DT
    assert np.allclose(m_th, expected, rtol=1e-13, atol=1e-18)
    assert np.abs(m_th - dth).max() > 1e-5                   # raw errors are large
    recovered = _invert(g.poly, g.C_sb, temp, m_th / DT) * DT
    assert np.abs(recovered - dth).max() < 1e-14
    a = model.truth.accel
    recovered_f = _invert(a.poly, a.C_sb, temp, m_dv / DT)
    assert np.abs(recovered_f - dv / DT).max() < 1e-10
    tp = (temp - T_REF_C)[:, None]
    assert np.allclose(bg, g.poly[:, 0] + g.poly[:, 1] * tp + g.poly[:, 2] * tp**2)


def test_drawn_truth_has_the_grade_magnitudes() -> None:
    raw = draw_sensor_truth(GRADES["raw_mems"], np.random.default_rng(8))
    assert np.allclose(np.linalg.norm(raw.gyro.C_sb, axis=1), 1.0)
    mis = np.degrees(np.abs(raw.gyro.misalignment_rad))
    assert 0.01 < mis.max() < 2.5
    b0 = np.degrees(np.abs(raw.gyro.poly[:, 0]))
    assert 0.005 < b0.max() < 1.0
    fac = draw_sensor_truth(GRADES["factory_calibrated_mems"], np.random.default_rng(8))
    assert not np.any(fac.gyro.poly[:, [1, 2, 4, 5, 6, 7]])   # no temperature or nonlinearity residue
    assert np.degrees(np.abs(fac.gyro.poly[:, 0])).max() < 0.025
    assert np.abs(fac.accel.poly[:, 0]).max() < 5 * 0.3e-3 * 9.81


def test_factory_noise_levels() -> None:
    n = 100_000
    model = _model(GRADES["factory_calibrated_mems"], seed=2)
    zeros = np.zeros((n, 3))
    m_th, m_dv, bg, ba = model.measure(zeros, zeros + [0.0, 0.0, -9.81 * DT], np.full(n, 30.0))
    g = GRADES["factory_calibrated_mems"]
    white_th = np.diff(m_th - bg * DT, axis=0).std(axis=0) / np.sqrt(2.0)
    arw = np.radians(g.gyro_arw_deg_sqrt_h) / 60.0 * np.sqrt(DT)
    assert np.allclose(white_th, arw, rtol=0.03)
    vrw = g.accel_vrw_mps_sqrt_h / 60.0 * np.sqrt(DT)
    assert np.allclose(np.diff(m_dv - ba * DT, axis=0).std(axis=0) / np.sqrt(2.0), vrw, rtol=0.03)
    assert np.allclose((m_th / DT).mean(axis=0), bg.mean(axis=0), atol=5 * arw / DT / np.sqrt(n))


def test_gauss_markov_matches_recurrence_and_statistics() -> None:
    rng = np.random.default_rng(0)
    phi = np.exp(-0.2 / 60.0)
    drive = rng.standard_normal((5000, 3))
    x0 = np.array([1.0, -2.0, 0.5])
    ref, x = np.empty_like(drive), x0.copy()
    for k in range(drive.shape[0]):
        x = phi * x + drive[k]
        ref[k] = x
    assert np.allclose(gauss_markov(x0, phi, drive), ref, rtol=1e-11, atol=1e-11)
    proc = GaussMarkov(np.full(200, 0.5), tau_s=10.0, dt=1.0, rng=np.random.default_rng(1))
    samples = proc.next(400)
    assert samples.std() == pytest.approx(0.5, rel=0.05)
    lag1 = np.mean(samples[1:] * samples[:-1]) / np.mean(samples**2)
    assert lag1 == pytest.approx(np.exp(-0.1), abs=0.01)


def test_quantiser_keeps_the_running_sum() -> None:
    q = Quantiser(1e-6)
    inc = np.random.default_rng(3).normal(0.0, 3e-6, (1000, 3))
    out = np.vstack([q(inc[:400]), q(inc[400:])])
    assert np.allclose(np.round(out / 1e-6), out / 1e-6, atol=1e-6)
    assert np.all(np.abs(np.cumsum(out, axis=0) - np.cumsum(inc, axis=0)) <= 0.5e-6 + 1e-15)


def test_magnetometer_field_direction() -> None:
    model = _model(GRADES["ideal"])
    C = rotation.euler_to_dcm(np.array([0.0, 0.1]), np.array([0.0, -0.2]), np.array([0.0, 1.0]))
    m = model.magnetometer(C)
    assert np.degrees(np.arctan2(m[0, 1], m[0, 0])) == pytest.approx(2.0)
    assert np.degrees(np.arctan2(m[0, 2], np.hypot(m[0, 0], m[0, 1]))) == pytest.approx(75.0)
    assert np.linalg.norm(m[1]) == pytest.approx(13e-6 / np.cos(np.radians(75.0)))
    assert np.allclose(C[1] @ m[1], MagneticField().field_n_T())


def test_temperature_warms_up() -> None:
    prof = TemperatureProfile()
    temp = prof.at(np.array([0.0, 900.0, 20000.0]))
    assert temp[0] == pytest.approx(prof.start_C)
    assert temp[0] < temp[1] < prof.settled_C + prof.cycle_amplitude_C
    assert abs(temp[2] - prof.settled_C) <= prof.cycle_amplitude_C + 1e-6
