"""Monitoring points: lever-arm kinematics against the simulator's truth, flags, processor integration.

The simulator moves every point of the hull rigidly with the CG
(:func:`seapath.sim.motion.point_motion`) and publishes the IMU and CG heave,
so the lever-arm formulas of :mod:`seapath.fusion.lever` are checked against an
independent implementation, with the true attitude, to rounding error.
"""
import dataclasses
import math

import numpy as np
import pytest

from seapath import config as config_mod
from seapath.config import MonitoringPointSection
from seapath.fusion.lever import MotionConfig, MotionPoints, SurgeSway, lever_terms, place, yaw_rate
from seapath.outputs.solution import BASE_COLUMNS, COLUMNS, SolutionWriter, read_solution
from seapath.service.processor import ImuArrays, Processor, SolutionBlock
from seapath.sim.imu import TruthBlock
from seapath.sim.motion import point_motion
from seapath.sim.scenarios import override
from seapath.sim.simulator import LiveSimulator
from seapath.sim.waves import SeaState

R_20M = (-12.0, 15.0, 5.57)                 # |r| = 20.0 m


@pytest.fixture(scope="module")
def rough():
    """60 s of a rough beam sea (roll and pitch of several degrees): truth and the simulator."""
    scn = override("dp", motion__sea=SeaState(hs_m=4.0, tp_s=9.0, direction_deg=80.0))
    sim = LiveSimulator(scn, seed=3)
    return sim, sim.next_block(60.0).truth, scn


def _terms(tr: TruthBlock, r: tuple[float, float, float]):
    e = tr.euler
    return lever_terms(e[:, 0], e[:, 1], e[:, 2], tr.omega_nb_b, np.array([r]))


def test_heave_at_the_cg_from_the_imu_heave_matches_truth(rough):
    _, tr, scn = rough
    disp, _, _, _ = _terms(tr, tuple(scn.lever_imu_to_cg_b))
    assert np.max(np.abs(np.degrees(tr.euler[:, :2]))) > 3.0          # a real test of the rotation
    assert np.max(np.abs(tr.heave + disp[:, 0, 2] - tr.heave_cg)) < 1e-9


def test_position_of_the_cg_matches_truth(rough):
    _, tr, scn = rough
    _, _, off_n, _ = _terms(tr, tuple(scn.lever_imu_to_cg_b))
    lat, lon, h = place(tr.lat, tr.lon, tr.h, off_n)
    assert np.max(np.abs(lat[:, 0] - tr.lat_cg)) * 6.4e6 < 1e-6
    assert np.max(np.abs(lon[:, 0] - tr.lon_cg)) * 6.4e6 < 1e-6
    assert np.max(np.abs(h[:, 0] - tr.h_cg)) < 1e-9


def test_heave_and_velocity_at_a_point_20_m_away_match_the_simulators_rigid_body(rough):
    sim, tr, scn = rough
    kin = sim.motion.evaluate(tr.t)
    cg_to_point = np.asarray(R_20M) - np.asarray(scn.lever_imu_to_cg_b)
    truth = point_motion(kin, cg_to_point)
    heave_truth = kin.heave + truth.offset_n[:, 2] - cg_to_point[2]
    disp, vel_lv, _, vel_n = _terms(tr, R_20M)
    assert np.max(np.abs(tr.heave + disp[:, 0, 2] - heave_truth)) < 1e-9
    assert np.max(np.abs(tr.vel_n + vel_n[:, 0] - truth.vel_n)) < 1e-9
    assert np.max(np.abs(vel_lv[:, 0, 2] - vel_n[:, 0, 2])) < 1e-12  # heave rate: the down velocity
    assert np.std(disp[:, 0, 2]) > 0.3                                   # 20 m arm: decimetres of extra heave


def test_yaw_rate_is_the_heading_rate(rough):
    sim, tr, _ = rough
    kin = sim.motion.evaluate(tr.t)
    assert np.max(np.abs(yaw_rate(tr.euler[:, 0], tr.euler[:, 1], tr.omega_nb_b) - kin.euler_rate[:, 2])) < 1e-9


def _turn_accel(t: np.ndarray, u: float, t_on: float, t_off: float, rate: float):
    """North/east acceleration and yaw rate of a ship at speed ``u`` turning at ``rate`` between ``t_on`` and ``t_off``."""
    r = np.where((t >= t_on) & (t < t_off), rate, 0.0)
    psi = np.cumsum(r) * (t[1] - t[0])
    return -u * r * np.sin(psi), u * r * np.cos(psi), r, psi


def test_surge_sway_settling_after_start_and_after_a_turn():
    fs, ss = 100.0, SurgeSway(period_s=10.0)
    t = np.arange(1, int(1400 * fs)) / fs
    a_n, a_e, r, psi = _turn_accel(t, 10.0, 600.0, 660.0, math.radians(2.0))
    settled, turning = np.zeros(t.size, dtype=bool), np.zeros(t.size, dtype=bool)
    for i in range(t.size):
        ss.update(a_n[i], a_e[i], psi[i], r[i], 1.0 / fs)
        settled[i], turning[i] = ss.settled, ss.manoeuvring
    start = ss._n.settling_time_s
    assert not settled[t < start - 1.0].any() and settled[(t > start + 1.0) & (t < 600.0)].all()
    assert not turning[t < 600.0].any() and turning[(t > 603.0) & (t < 660.0)].all()
    end = t[turning][-1]                       # 0.35 m/s^2 of turn acceleration has left the 2 x 30 s low pass
    assert 660.0 < end < 800.0
    assert not settled[(t > 601.0) & (t < end + start - 1.0)].any()
    assert settled[t > end + start + 1.0].all()


def test_processor_outputs_at_the_cg_and_a_monitoring_point(tmp_path):
    """Ideal sensors, 10 s heave period: heave at the CG and at a point 20 m away within the real-time spec."""
    scn = override("dp", imu_grade="ideal", gyrocompass=None, motion__sea=SeaState(hs_m=2.0, tp_s=7.0))
    cfg = config_mod.Config()
    cfg = dataclasses.replace(
        cfg, vessel=dataclasses.replace(cfg.vessel, lever_arm_imu_to_cg_m=tuple(scn.lever_imu_to_cg_b),
                                        initial_latitude_deg=scn.start_lat_deg),
        heave=dataclasses.replace(cfg.heave, period_s=10.0, delayed_heave_delay_s=60.0),
        monitoring_point=(MonitoringPointSection("crane", R_20M),))
    proc, sim = Processor(cfg, None, {"heading", "speedlog"}), LiveSimulator(scn, seed=2)
    from seapath.io.nmea_in import NmeaDecoder, NmeaGnssAssembler
    dec, asm = NmeaDecoder(), NmeaGnssAssembler()
    sols, truths = [], []
    with SolutionWriter(tmp_path / "sol.csv") as out:
        for _ in range(220):
            b = sim.next_block(1.0)
            events = [r for t, line in b.nmea for r in asm.feed(dec.decode(line, t))]
            sols.append(proc.push(ImuArrays(b.t, b.dtheta, b.dv, b.temperature, b.mag), events))
            truths.append(b.truth)
            out.write(sols[-1])
    s, tr = SolutionBlock.concat(sols), TruthBlock.concatenate(truths)
    mo = s.motion
    assert mo.names == ("cg", "crane")
    m = mo.heave_settled & (s.t > 160.0)
    assert m.sum() > 40 * 200
    spec = max(0.05, 0.05 * float(np.sqrt(np.mean(tr.heave_cg[m] ** 2))))
    assert np.sqrt(np.mean((mo.point_heave[m, 0] - tr.heave_cg[m]) ** 2)) < spec
    c = __import__("seapath.fusion.rotation", fromlist=["euler_to_dcm"]).euler_to_dcm(*tr.euler.T)
    crane_truth = tr.heave + c[:, 2, :] @ np.asarray(R_20M) - R_20M[2]
    assert np.sqrt(np.mean((mo.point_heave[m, 1] - crane_truth[m]) ** 2)) < max(0.05, 0.05 * np.std(crane_truth))
    d = np.isfinite(mo.delayed_heave)
    assert d.any() and np.allclose(mo.delayed_t, s.t - 60.0)
    assert np.sqrt(np.mean((mo.point_delayed_heave[d, 1] - np.interp(mo.delayed_t[d], tr.t, crane_truth)) ** 2)) < 0.02
    snap = proc.snapshot
    assert snap.points["crane"]["heave"] == pytest.approx(mo.point_heave[-1, 1])
    assert snap.delayed_t == pytest.approx(s.t[-1] - 60.0)
    sol = read_solution(tmp_path / "sol.csv")
    header = tuple(sol)
    assert header[:len(COLUMNS)] == COLUMNS and header[:len(BASE_COLUMNS)] == BASE_COLUMNS
    assert header[len(COLUMNS):] == tuple(f"crane_{q}" for q in
                                          ("heave", "heave_rate", "surge", "sway", "delayed_heave",
                                           "delayed_heave_rate", "vn", "ve", "vd", "lat", "lon", "h"))
    assert np.allclose(sol["crane_heave"][-100:], mo.point_heave[-100:, 1], atol=1e-4)
    assert np.allclose(sol["delayed_t"], s.t - 60.0, atol=1e-5)


def test_motion_points_without_a_processor_and_bad_config():
    mp = MotionPoints(MotionConfig(points=(("cg", (1.0, 0.0, 0.0)), ("p1", (0.0, 2.0, 0.0)))))
    n = 50
    t = np.arange(1, n + 1) / 200.0
    z = np.zeros(n)
    blk = mp.update(t, z + 0.1, z, z + 1.0, np.zeros((n, 3)), np.zeros((n, 3)), z, z, z, z + 1.0, z + 0.2,
                    z + 10.0, np.ones((n, 3)))
    assert blk.point_heave.shape == (n, 2)
    assert blk.point_heave[0, 1] == pytest.approx(2.0 * math.sin(0.1))      # starboard arm, 0.1 rad roll
    assert np.all(np.isnan(blk.delayed_heave)) and np.allclose(blk.delayed_t, t - 150.0)
    with pytest.raises(ValueError):
        MotionConfig(points=(("a", (0.0, 0.0, 0.0)),) * 2)
    with pytest.raises(ValueError):
        MotionConfig(points=tuple((f"p{i}", (0.0, 0.0, 0.0)) for i in range(6)))


def test_divergence_alarm_at_the_delayed_epoch_of_an_injected_real_time_fault():
    """A 0.6 m fault in the real-time heave between 400 and 460 s raises the alarm on those delayed epochs."""
    from seapath.fusion.heave import RealtimeHeave
    fs, delay = 200.0, 100.0
    rt = RealtimeHeave(period_s=10.0)
    mp = MotionPoints(MotionConfig(period_s=10.0, delay_s=delay), rt)
    t = np.arange(1, int(700 * fs)) / fs
    w = 2 * math.pi / 8.0
    a = 0.8 * w * (np.cos(w * t) - np.cos(w * (t - 1 / fs))) * fs         # interval means of x = 0.8 sin(w t)
    z, z3 = np.zeros(t.size), np.zeros((t.size, 3))
    rows_alarm, rows_t = [], []
    for i in range(0, t.size, 200):
        sl = slice(i, i + 200)
        x_rt = np.array([rt.update(ai, 1 / fs)[0] for ai in a[sl].tolist()])
        x_rt[(t[sl] >= 400.0) & (t[sl] < 460.0)] += 0.6                   # the injected fault
        blk = mp.update(t[sl], z[sl], z[sl], z[sl], z3[sl], z3[sl], a[sl], x_rt, z[sl], z[sl], z[sl], z[sl], z3[sl])
        rows_alarm.append(blk.divergence_alarm), rows_t.append(blk.delayed_t)
    alarm, epoch = np.concatenate(rows_alarm), np.concatenate(rows_t)
    assert not alarm[epoch < 400.0].any()
    assert alarm[(epoch > 415.0) & (epoch < 460.0)].all()                 # RMS over 60 s passes 0.25 m
    assert not alarm[epoch > 600.0].any()                                 # cleared below 0.2 m RMS
    assert np.allclose(epoch, t - delay)                                  # raised delay s after the fault
