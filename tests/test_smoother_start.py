"""How the GNSS smoother starts and restarts with an antenna on a mast in a seaway.

Found on a fast craft with a 40 m mast: the first state took the antenna's velocity as the
IMU's, a divergence restart took an attitude prior seconds old, and the restarted smoother
counted as warm at once and fed its first guesses back to the MRU.
"""
import math

import numpy as np
from scipy.spatial.transform import Rotation

from benchmarks.integrity import Case, score
from seapath.fusion.smoother import GnssSmoother, SmootherConfig
from seapath.fusion.types import GnssFix, GnssVelocity

G = 9.82
LAT, LON = math.radians(63.4), math.radians(10.4)
DT = 0.005


def _imu(t0: float, n: int, w_b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` samples after ``t0`` of a constant body rate, the specific force of a level IMU at rest."""
    t = t0 + np.arange(1, n + 1) * DT
    return t, np.tile(w_b * DT, (n, 1)), np.tile([0.0, 0.0, -G * DT], (n, 1))


def _fix(t: float) -> GnssFix:
    return GnssFix(t, LAT, LON, 40.0, 0.5, 0.5, 1.0)


def test_first_state_takes_the_imu_velocity_not_the_antennas():
    """A hull pitching at 0.1 rad/s with its antenna 40 m up: the antenna moves at 4 m/s over an
    IMU at rest. The first state's velocity is the IMU's (it was the antenna's)."""
    lever = np.array([0.0, 0.0, -40.0])
    sm = GnssSmoother(SmootherConfig(lever_imu_to_antenna_b=tuple(lever)))
    w = np.array([0.0, 0.1, 0.0])
    sm.set_initial_attitude(np.eye(3), math.radians(0.5), math.radians(0.5))
    sm.add_imu(*_imu(0.0, 40, w))
    v_antenna = np.cross(w, lever)                          # C_nb = I: (-4, 0, 0) m/s
    sm.add_fix(_fix(0.2))
    sm.add_velocity(GnssVelocity(0.2, tuple(v_antenna), (0.05, 0.05, 0.1)))
    sm.add_imu(*_imu(0.2, 2, w))                            # the sample after the epoch makes the state
    assert sm.initialised
    assert np.linalg.norm(np.asarray(sm.nav.velocity())) < 0.05, sm.nav.velocity()


def test_no_first_state_before_any_imu_sample():
    """Without IMU rates neither the lever-arm velocity nor a prediction exist: wait for them."""
    sm = GnssSmoother(SmootherConfig(lever_imu_to_antenna_b=(0.0, 0.0, -40.0)))
    sm.set_initial_attitude(np.eye(3), math.radians(0.5), math.radians(0.5))
    sm.add_fix(_fix(0.0))
    sm.add_imu(*_imu(0.0, 10, np.zeros(3)))
    assert not sm.initialised
    sm.add_fix(_fix(0.2))
    sm.add_imu(*_imu(0.05, 40, np.zeros(3)))
    assert sm.initialised


def test_attitude_prior_is_carried_to_the_moment_it_is_used():
    """The MRU posts its attitude once a second; a state made 0.8 s later at 0.5 rad/s of yaw
    starts 0.4 rad further round (it started at the stale attitude)."""
    sm = GnssSmoother(SmootherConfig())
    w = np.array([0.0, 0.0, 0.5])
    sm.add_imu(*_imu(0.0, 40, w))
    sm.set_initial_attitude(np.eye(3), math.radians(0.5), math.radians(0.5), t=0.2)
    sm.add_imu(*_imu(0.2, 160, w))
    sm.add_fix(_fix(1.0))
    first = sm.add_imu(*_imu(1.0, 1, w))
    assert sm.initialised and first
    yaw = Rotation.from_matrix(first[0].C_nb).as_euler("ZYX")[0]
    assert abs(yaw - 0.5 * 0.8) < math.radians(0.2), math.degrees(yaw)


def test_a_restarted_smoother_warms_up_again():
    """Healthy (its estimates fed back to the MRU) only ``warmup_states`` states after each (re)start."""
    cfg = SmootherConfig(warmup_states=5)
    sm = GnssSmoother(cfg)
    sm.set_initial_attitude(np.eye(3), math.radians(0.5), math.radians(0.5))
    t = 0.0
    sm.add_imu(*_imu(t, 20, np.zeros(3)))
    t = 0.1
    out = []
    for _ in range(12):
        sm.add_fix(_fix(t + 0.1))
        out += sm.add_imu(*_imu(t, 40, np.zeros(3)))
        t += 0.2
    assert out and out[-1].healthy and out[-1].warm
    sm._restart(keep_attitude=True, why="test")
    out = []
    for _ in range(3):
        sm.add_fix(_fix(t + 0.1))
        out += sm.add_imu(*_imu(t, 40, np.zeros(3)))
        t += 0.2
    assert out and not any(e.healthy or e.warm for e in out)


def test_fast_craft_with_a_40_m_mast_converges_without_restarts():
    """End to end (simulator, processor, smoother inline): 20 m/s fast craft accelerating from
    half speed in a short steep sea, antenna 40 m from the IMU. It diverged before (46 restarts,
    roll 4.4 deg RMS, never NOMINAL)."""
    r = score(Case("fastcraft 40 m", "fastcraft", lever_m=40.0), seed=1, duration_s=150.0)
    assert r["smoother_restarts"] == 0
    assert r["velocities_accepted"] > 0.95 and r["fixes_accepted"] > 0.99
    assert r["roll_rms_deg"] < 0.05 and r["pitch_rms_deg"] < 0.05
    assert r["time_to_nominal_s"] < 30.0 and r["hmi_epochs"] == 0


def test_a_young_smoother_gates_velocities_with_its_own_velocity_sigma():
    """DP in Hs 3 m, a 40 m mast, 0.1 deg of mount vibration at 36 Hz: the smoother, with fixes
    only in its first seconds, knew its velocity to 0.8-1.0 m/s, and a gate of 5 cm/s for the
    prediction rejected every velocity for 15 s (DEGRADED until 57 s)."""
    r = score(Case("dp 40 m vib", "dp3", vibration_deg=0.1, lever_m=40.0), seed=6, duration_s=80.0)
    assert r["velocities_accepted"] > 0.95 and r["smoother_restarts"] == 0
    assert r["time_to_nominal_s"] < 30.0 and r["hmi_epochs"] == 0
