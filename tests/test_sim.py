"""Simulator truth against an independent reference strapdown integration, and sign pinning.

The reference integrator lives here on purpose: it shares no code with the
simulator's increment generator, so agreement validates the increments, the
Earth-rate/transport-rate terms and the sign of the specific force.
"""
from __future__ import annotations

import numpy as np
import pytest

from seapath.fusion import earth, rotation
from seapath.sim import LiveSimulator, SimBlock, override
from seapath.sim.imu import inertial_terms, sensed
from seapath.sim.motion import MotionProfile, Turn, VesselMotion, point_motion


@pytest.fixture(scope="module")
def transit_ideal() -> SimBlock:
    """Ten minutes of the wavy ``transit`` scenario with ideal sensors at 200 Hz."""
    sim = LiveSimulator(override("transit", imu_grade="ideal"), seed=7)
    return sim.next_block(600.0)


def _quat_chain(q0: list[float], left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """q_k = left_k * q_{k-1} * right_k (Hamilton, scalar first), renormalised; (N+1, 4)."""
    out = np.empty((left.shape[0] + 1, 4))
    out[0] = q0
    w, x, y, z = q0
    for k, (a, b) in enumerate(zip(left.tolist(), right.tolist()), start=1):
        aw, ax, ay, az = a
        w, x, y, z = (aw * w - ax * x - ay * y - az * z, aw * x + ax * w + ay * z - az * y,
                      aw * y - ax * z + ay * w + az * x, aw * z + ax * y - ay * x + az * w)
        bw, bx, by, bz = b
        w, x, y, z = (w * bw - x * bx - y * by - z * bz, w * bx + x * bw + y * bz - z * by,
                      w * by - x * bz + y * bw + z * bx, w * bz + x * by - y * bx + z * bw)
        n = (w * w + x * x + y * y + z * z) ** 0.5
        w, x, y, z = w / n, x / n, y / n, z / n
        out[k] = (w, x, y, z)
    return out


def reference_attitude(blk: SimBlock) -> np.ndarray:
    """q_k = exp(-omega_in dt / 2) * q_{k-1} * exp(phi_k / 2), phi_k = dth_k + dth_{k-1} x dth_k / 12."""
    tr, dth = blk.truth, blk.dtheta
    dt = tr.t[1] - tr.t[0]
    w_ie, w_en, _ = inertial_terms(tr.lat, tr.h, tr.vel_n)
    w_in = 0.5 * ((w_ie + w_en)[1:] + (w_ie + w_en)[:-1])
    phi = dth[1:] + np.cross(dth[:-1], dth[1:]) / 12.0
    q0 = rotation.euler_to_quat(*tr.euler[0]).tolist()
    return _quat_chain(q0, rotation.rotvec_to_quat(-w_in * dt), rotation.rotvec_to_quat(phi))


def attitude_error_deg(q: np.ndarray, euler: np.ndarray) -> np.ndarray:
    """Angle [deg] of q_true^-1 * q for each epoch."""
    q_true = rotation.euler_to_quat(euler[:, 0], euler[:, 1], euler[:, 2])
    dq = rotation.quat_mul(rotation.quat_conj(q_true), q)
    return np.degrees(np.linalg.norm(rotation.quat_to_rotvec(dq), axis=1))


def test_ideal_strapdown_reproduces_attitude_over_10_minutes(transit_ideal: SimBlock) -> None:
    blk = transit_ideal
    assert blk.t.size == 120_000
    err = attitude_error_deg(reference_attitude(blk), blk.truth.euler)
    assert err.max() < 1e-5          # requirement is 1e-3 deg; the increments do much better


def test_attitude_integration_detects_missing_transport_rate(transit_ideal: SimBlock) -> None:
    """The test above can fail: leaving out omega_en costs > 1e-3 deg in 10 minutes."""
    blk = transit_ideal
    tr = blk.truth
    w_ie = earth.earth_rate_n(tr.lat)
    w_mid = 0.5 * (w_ie[1:] + w_ie[:-1])
    phi = blk.dtheta[1:] + np.cross(blk.dtheta[:-1], blk.dtheta[1:]) / 12.0
    q = _quat_chain(rotation.euler_to_quat(*tr.euler[0]).tolist(),
                    rotation.rotvec_to_quat(-w_mid * (tr.t[1] - tr.t[0])), rotation.rotvec_to_quat(phi))
    assert attitude_error_deg(q, tr.euler)[-1] > 1e-3


def _reference_velocity(blk: SimBlock, sl: slice, coriolis_en: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """v_k = v_{k-1} + C_nb(k-1) (dv + dth x dv / 2 + sculling) + (g - (2 w_ie + w_en) x v) dt."""
    tr = blk.truth
    t, dth, dv = tr.t[sl], blk.dtheta[sl], blk.dv[sl]
    lat, h, vel = tr.lat[sl], tr.h[sl], tr.vel_n[sl]
    dt = t[1] - t[0]
    mid = lambda a: 0.5 * (a[1:] + a[:-1])  # noqa: E731
    C = rotation.euler_to_dcm(tr.euler[sl, 0], tr.euler[sl, 1], tr.euler[sl, 2])[:-1]
    scull = (np.cross(dth[:-1], dv[1:]) + np.cross(dv[:-1], dth[1:])) / 12.0
    body = dv[1:] + 0.5 * np.cross(dth[1:], dv[1:]) + scull
    w_ie, w_en, g_n = inertial_terms(lat, h, vel)
    dvn = np.einsum("nij,nj->ni", C, body)
    dvn -= 0.5 * np.cross(mid(w_ie + w_en) * dt, dvn)
    cor = 2.0 * w_ie + (w_en if coriolis_en else 0.0)
    v = vel[0] + np.cumsum(dvn + (mid(g_n) - np.cross(mid(cor), mid(vel))) * dt, axis=0)
    return np.vstack([vel[:1], v]), vel


def test_velocity_and_position_integration_over_60_s(transit_ideal: SimBlock) -> None:
    """From t = 110 s (through the first turn): validates f_b sign, gravity, Coriolis, transport rate."""
    sl = slice(22_000, 34_001)
    v, v_true = _reference_velocity(transit_ideal, sl)
    assert np.abs(v - v_true).max() < 2e-5
    v_bad, _ = _reference_velocity(transit_ideal, sl, coriolis_en=False)
    assert np.abs(v_bad - v_true).max() > 5e-4
    tr = transit_ideal.truth
    lat, h = tr.lat[sl], tr.h[sl]
    rm, rn = earth.radii(lat)
    dt = tr.t[1] - tr.t[0]
    mid = lambda a: 0.5 * (a[1:] + a[:-1])  # noqa: E731
    lat_i = lat[0] + np.cumsum(mid(v[:, 0]) / (mid(rm) + mid(h))) * dt
    lon_i = tr.lon[sl][0] + np.cumsum(mid(v[:, 1]) / ((mid(rn) + mid(h)) * np.cos(mid(lat)))) * dt
    h_i = h[0] - np.cumsum(mid(v[:, 2])) * dt
    assert np.abs((lat_i - lat[1:]) * rm[1:]).max() < 1e-3
    assert np.abs((lon_i - tr.lon[sl][1:]) * rn[1:] * np.cos(lat[1:])).max() < 1e-3
    assert np.abs(h_i - h[1:]).max() < 1e-3


def test_level_ship_at_rest_senses_gravity_and_earth_rate() -> None:
    scn = override("static", imu_grade="ideal", motion__heading_deg=45.0)
    blk = LiveSimulator(scn).next_block(2.0)
    tr, dt = blk.truth, 1.0 / scn.imu_rate_hz
    g = earth.gravity(tr.lat, tr.h)
    f = blk.dv / dt
    assert np.allclose(f[:, :2], 0.0, atol=1e-9 * g[0])
    assert np.allclose(f[:, 2], -g, rtol=1e-9, atol=0.0)
    assert np.allclose(tr.h, scn.start_h_m + 3.0)   # IMU 3 m above the CG at mean draught
    C_bn = rotation.euler_to_dcm(0.0, 0.0, np.radians(45.0)).T
    w_expected = earth.earth_rate_n(tr.lat) @ C_bn.T
    assert np.allclose(blk.dtheta / dt, w_expected, rtol=0.0, atol=1e-9 * earth.OMEGA_IE)
    assert w_expected[0, 0] > 0.0 and w_expected[0, 1] < 0.0 and w_expected[0, 2] < 0.0


def _steady_turn_truth(heel_gain: float) -> tuple[VesselMotion, np.ndarray]:
    prof = MotionProfile(speed_mps=10.0, heading_deg=10.0, turns=(Turn(5.0, 90.0, 3.0, 5.0),),
                         heel_gain_rad_per_mps2=heel_gain)
    motion = VesselMotion(prof, np.random.default_rng(0))
    return motion, np.array([20.0])


@pytest.mark.parametrize("heel_gain", [-0.08, 0.05])
def test_starboard_turn_signs(heel_gain: float) -> None:
    motion, t = _steady_turn_truth(heel_gain)
    kin = motion.evaluate(t)
    r = np.radians(3.0)
    assert kin.euler_rate[0, 2] == pytest.approx(r)              # heading increases
    assert kin.omega_nb_b[0, 2] > 0.0                              # + yaw rate about body z-down
    assert np.sign(kin.euler[0, 0]) == np.sign(heel_gain)          # outward heel: roll < 0 (port down)
    course = np.arctan2(kin.vel_n[0, 1], kin.vel_n[0, 0])
    assert course < kin.euler[0, 2]                                # CG velocity outside the bow
    lat = np.array([np.radians(63.44)])
    for lever in ((0.0, 0.0, 0.0), (5.0, 1.0, -3.0)):
        pt = point_motion(kin, lever)
        _, f_b = sensed(kin, pt, lat, np.array([0.0]))
        assert f_b[0, 1] > 0.0                                     # centripetal, towards starboard
    a_b = kin.C_nb[0].T @ kin.acc_n[0]
    beta, roll = -1.0 * r, kin.euler[0, 0]                         # default crab gain -1 s
    assert a_b[1] == pytest.approx(10.0 * r * np.cos(beta) * np.cos(roll), rel=1e-9)


def test_emitter_premade_run_writes_each_frame_on_time() -> None:
    """``SimulatorEmitter.run(premake=True)`` simulates first, then paces every frame at its sensor time."""
    import time

    from seapath.service.sources import SimulatorEmitter

    stamps: list[float] = []
    em = SimulatorEmitter(lambda b: stamps.append(time.monotonic()), None, speedup=1.0)
    em.run(duration_s=0.5, premake=True)
    gaps = np.diff(stamps)
    assert 95 <= len(stamps) <= 115                          # 200 Hz for 0.5 s (and the last block's rest)
    assert 0.4 <= stamps[-1] - stamps[0] <= 0.7
    assert gaps.max() < 0.05, "a frame came late: premade blocks leave nothing to compute while writing"
