"""Analytic truth motion: derivatives against finite differences, ramps, waves, heave statistics."""
from __future__ import annotations

import numpy as np
import pytest

from seapath.fusion import rotation
from seapath.sim import get_scenario
from seapath.sim.motion import Ramp, Turn, VesselMotion, cycloid, point_motion, ramp_integral, ramp_sum
from seapath.sim.waves import SeaState, jonswap, significant_height, wave_components

H = 2e-5  # finite-difference step [s] (small enough for the 12-23 Hz vibration)


def _central(f, t: np.ndarray) -> np.ndarray:
    return (f(t + H) - f(t - H)) / (2.0 * H)


@pytest.mark.parametrize("name", ["transit", "fastcraft", "dp"])
def test_derivatives_match_finite_differences(name: str) -> None:
    motion = VesselMotion(get_scenario(name).motion, np.random.default_rng(3))
    t = np.linspace(50.0, 250.0, 41)
    kin = motion.evaluate(t)
    lever = np.array([5.0, 1.0, -3.0])
    assert np.allclose(kin.euler_rate, _central(lambda s: motion.evaluate(s).euler, t), atol=1e-7)
    assert np.allclose(kin.euler_acc, _central(lambda s: motion.evaluate(s).euler_rate, t), atol=1e-5)
    assert np.allclose(kin.acc_n, _central(lambda s: motion.evaluate(s).vel_n, t), atol=1e-5)
    assert np.allclose(kin.vel_n[:, 2], _central(lambda s: motion.evaluate(s).heave, t), atol=1e-7)
    assert np.allclose(kin.omega_dot_b, _central(lambda s: motion.evaluate(s).omega_nb_b, t), atol=1e-5)
    pt = point_motion(kin, lever)
    num_v = kin.vel_n + _central(lambda s: point_motion(motion.evaluate(s), lever).offset_n, t)
    assert np.allclose(pt.vel_n, num_v, atol=1e-7)
    num_a = _central(lambda s: point_motion(motion.evaluate(s), lever).vel_n, t)
    assert np.allclose(pt.acc_n, num_a, atol=1e-5)


def test_body_rate_from_dcm_derivative() -> None:
    """omega_nb_b = vee(C_bn dC_nb/dt): pins the Euler-rate conversion used for the truth."""
    motion = VesselMotion(get_scenario("fastcraft").motion, np.random.default_rng(1))
    t = np.array([30.0, 65.0, 130.0])
    kin = motion.evaluate(t)
    dC = _central(lambda s: motion.evaluate(s).C_nb, t)
    W = np.einsum("nji,njk->nik", kin.C_nb, dC)
    omega = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=-1)
    assert np.allclose(omega, kin.omega_nb_b, atol=1e-6)


def test_cycloidal_ramp_is_smooth_and_integrates() -> None:
    s = np.array([-0.5, 0.0, 0.25, 0.5, 1.0, 2.0])
    r, r1, r2 = cycloid(s)
    assert np.allclose(r, [0.0, 0.0, 0.25 - 1.0 / (2 * np.pi), 0.5, 1.0, 1.0])
    assert np.allclose(r1[[0, 1, 4, 5]], 0.0) and np.allclose(r2[[0, 1, 4, 5]], 0.0)
    ramps = (Ramp(1.0, 4.0, 2.0),)
    t = np.linspace(0.0, 8.0, 8001)
    v, _, _ = ramp_sum(ramps, t)
    numeric = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    assert np.allclose(ramp_integral(ramps, t), numeric, atol=1e-6)


def test_turn_changes_heading_by_its_angle() -> None:
    from seapath.sim.motion import MotionProfile
    turn = Turn(10.0, -135.0, 3.0, 6.0)
    motion = VesselMotion(MotionProfile(speed_mps=5.0, heading_deg=90.0, turns=(turn,)), np.random.default_rng(0))
    kin = motion.evaluate(np.array([0.0, turn.end_s + 1.0]))
    assert np.degrees(kin.euler[1, 2] - kin.euler[0, 2]) == pytest.approx(-135.0, abs=1e-9)
    with pytest.raises(ValueError):
        Turn(0.0, 5.0, 3.0, 6.0).ramps()


def test_wave_components_have_exact_significant_height() -> None:
    sea = SeaState(hs_m=2.5, tp_s=9.0)
    omega, amp = wave_components(sea, np.random.default_rng(5))
    assert significant_height(amp) == pytest.approx(2.5, rel=1e-12)
    wp = 2 * np.pi / 9.0
    assert 0.5 * wp <= omega.min() and omega.max() <= 3.0 * wp
    grid = np.linspace(0.01, 20.0, 200_000)
    m0 = np.sum(jonswap(grid, 2.5, 9.0)) * (grid[1] - grid[0])
    assert 4 * np.sqrt(m0) == pytest.approx(2.5, rel=1e-3)
    assert grid[np.argmax(jonswap(grid, 2.5, 9.0))] == pytest.approx(wp, rel=1e-3)


@pytest.mark.parametrize("name", ["transit", "dp"])
def test_generated_heave_statistics(name: str) -> None:
    scn = get_scenario(name)
    motion = VesselMotion(scn.motion, np.random.default_rng(11))
    heave = motion.evaluate(np.arange(0.0, 1800.0, 0.2)).heave
    design = significant_height(motion.waves.coef[:, 2])
    measured = 4.0 * heave.std()
    assert measured == pytest.approx(design, rel=0.1)
    assert 0.6 * scn.motion.sea.hs_m < design <= scn.motion.sea.hs_m      # long-wave heave ~ Hs, roll-off


def test_roll_resonance_and_direction() -> None:
    """Beam seas roll more than head seas; head seas pitch more than beam seas."""
    from seapath.sim.motion import MotionProfile
    std = {}
    for mu in (0.0, 90.0):
        prof = MotionProfile(sea=SeaState(hs_m=2.0, tp_s=9.0, direction_deg=mu))
        kin = VesselMotion(prof, np.random.default_rng(2)).evaluate(np.arange(0.0, 900.0, 0.5))
        std[mu] = kin.euler.std(axis=0)
    assert std[90.0][0] > 5 * std[0.0][0]
    assert std[0.0][1] > 5 * std[90.0][1]
    assert np.degrees(std[90.0][0]) > 1.0


def test_coning_vibration_moves_attitude_not_the_hull() -> None:
    scn = get_scenario("coning")
    kin = VesselMotion(scn.motion, np.random.default_rng(0)).evaluate(np.linspace(0.0, 0.1, 21))
    a, w = 0.002, 2 * np.pi * 10.0
    assert np.allclose(kin.euler[:, 0], a * np.cos(w * kin.t), atol=1e-15)
    assert np.allclose(kin.euler[:, 1], a * np.sin(w * kin.t), atol=1e-15)
    assert np.allclose(kin.omega_hull_b, 0.0) and np.allclose(kin.C_nb_hull, np.eye(3))
    assert np.allclose(point_motion(kin, (5.0, 1.0, -3.0)).acc_n, 0.0)
    roll, pitch, _ = rotation.dcm_to_euler(kin.C_nb)
    assert np.allclose(roll, kin.euler[:, 0])
