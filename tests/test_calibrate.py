"""``seapath calibrate``: the factory calibration of the seed paper, section 5, against the simulator.

Sessions come from :mod:`seapath.sim.calsession` (a raw MEMS unit on a rate table in a
temperature chamber) with known parameters; the fit must recover them within the
uncertainty it reports, flag broken sessions by name, and the file it writes must be
what the MRU core loads and must cut the sensor error by orders of magnitude.
"""
import dataclasses
import json
import math

import numpy as np
import pytest

from seapath.calibration.calfile import load_calibration
from seapath.calibration.fit import (CalibrationPlan, fit_session, plan_segments, plan_text, read_schedule,
                                     read_session, report_dict, report_text, schedule_text, table_data,
                                     write_calibration)
from seapath.cli import main
from seapath.fusion import calfit
from seapath.fusion.calibration import TriadCalibration
from seapath.sim.calsession import FAULTS, write_session, write_swing_session
from seapath.sim.sensors import GRADES

# 5 plateaus, 3 rate magnitudes, 10 s segments: 160 segments, 23 600 samples at 10 Hz
COMPACT = CalibrationPlan(rates_deg_s=(10.0, 60.0, 150.0), segment_s=10.0, settle_s=1.0, soak_s=120.0)
# 4 plateaus, 6 s segments: 128 segments, 11 400 samples, for the broken sessions
TINY = CalibrationPlan(temperatures_c=(-10.0, 10.0, 30.0, 50.0), rates_deg_s=(10.0, 60.0, 150.0),
                       segment_s=6.0, settle_s=1.0, soak_s=60.0)


def _true_params(triad) -> np.ndarray:
    return np.column_stack([triad.poly, triad.misalignment_rad])


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    out = tmp_path_factory.mktemp("session")
    sim = write_session(out, COMPACT, seed=7)
    return sim, fit_session(out)


# ---------------------------------------------------------------- plan and formats

def test_plan_covers_every_parameter_and_explains_why():
    segs = plan_segments()
    assert len(segs) == 5 * (3 * 4 * 2 + 14)
    rates = {(s.name.split("/")[2], round(s.table_rate_rad_s, 6)) for s in segs if "/rate/" in s.name}
    assert len(rates) == 3 * 4 * 2                        # each axis, both directions, 4 magnitudes
    assert {s.setpoint_c for s in segs} == {-10.0, 5.0, 20.0, 35.0, 50.0}
    down = {tuple(np.round(s.C_nb0[2], 3)) for s in segs if s.table_rate_rad_s == 0.0}
    assert len(down) == 14                                # 6 faces and 8 corners
    for seg in segs:                                      # rotation axis vertical: commanded rate along one axis
        if seg.table_rate_rad_s:
            axis = "xyz".index(seg.name.split("/")[2])
            assert np.allclose(seg.rate_b, seg.table_rate_rad_s * np.eye(3)[axis], atol=1e-12)
    text = plan_text()
    for phrase in ("2nd order in", "both", "3rd-order", "C_sb", "6 faces", "soft iron", "Earth rate"):
        assert phrase in text


def test_schedule_file_round_trip(tmp_path):
    segs = plan_segments(COMPACT, 100.0)
    (tmp_path / "s.txt").write_text(schedule_text(segs))
    back = read_schedule(tmp_path / "s.txt")
    assert [s.name for s in back] == [s.name for s in segs]
    for a, b in zip(back, segs):
        assert a.t_start_s == b.t_start_s and a.setpoint_c == b.setpoint_c
        assert np.allclose(a.C_nb0, b.C_nb0, atol=1e-9) and math.isclose(a.table_rate_rad_s, b.table_rate_rad_s)


def test_bad_schedule_line_names_file_and_line(tmp_path):
    p = tmp_path / "schedule.txt"
    p.write_text("# header\nA 0 10 20 0 0 0 5\nB 5 20 20 0 0 0 x\n")
    with pytest.raises(Exception, match=r"schedule.txt:3: expected numbers"):
        read_schedule(p)
    p.write_text("A 0 10 20 0 0 0 5\nB 5 20 20 0 0 0 5\n")
    with pytest.raises(Exception, match=r"schedule.txt:2: expected t_start_s >= 10"):
        read_schedule(p)


# ---------------------------------------------------------------- the fit against the truth

def test_fit_recovers_all_parameters_within_reported_uncertainty(good):
    sim, fit = good
    assert fit.passed, report_text(fit)
    for name in ("gyro", "accel"):
        tri = getattr(fit, name)
        z = (tri.params - _true_params(getattr(sim.truth, name))) / tri.sigma
        assert np.all(np.abs(z) < 4.0), (name, z)
        assert 0.8 < tri.chi2_per_dof < 1.25, (name, tri.chi2 / tri.dof)
        assert tri.used.all() and not tri.unobservable
        assert tri.joint_step_sigma < 0.05                 # (a)-(d) converged to the joint optimum
        h = tri.chi2_history
        assert h[0] > 5 * h[-1] and abs(h[-1] - h[-2]) < 1e-6 * h[-1]   # C_sb = I first, then residues settle
    m = fit.mag
    assert np.all(np.abs(m.soft_iron - sim.truth.mag_soft_iron) < 4 * m.sigma_soft_iron)
    assert np.all(np.abs(m.hard_iron_t - sim.truth.mag_hard_iron_T) < 4 * m.sigma_hard_iron_t)
    assert np.all(np.abs(m.chi2 / m.dof - 1.0) < 0.05)


def test_noise_free_session_is_fitted_exactly(tmp_path):
    g = GRADES["raw_mems"]
    quiet = dataclasses.replace(g, name="raw_mems_quiet", gyro_bias_instability_deg_s=0.0, gyro_arw_deg_sqrt_h=0.0,
                                accel_bias_instability_mg=0.0, accel_vrw_mps_sqrt_h=0.0)
    sim = write_session(tmp_path, TINY, seed=3, grade=quiet)
    data = table_data(read_session(tmp_path))
    for name, dat in (("gyro", data.gyro), ("accel", data.accel)):
        fit = calfit.fit_triad(dat, calfit.NoiseModel(np.full(3, 1e-9)))
        true = _true_params(getattr(sim.truth, name))
        # measured up to 1.2e-5: the file's temperature resolution (1e-4 K) limits the agreement
        assert np.all(np.abs(fit.params - true) <= 1e-4 * np.abs(true)), name


def test_report_lists_parameters_sigmas_and_residues(good):
    _, fit = good
    text = report_text(fit)
    assert "quality control: PASSED" in text and "chi2/dof" in text and "n3" in text and "+-" in text
    rep = json.loads(json.dumps(report_dict(fit)))
    seg = rep["gyro"]["segments"][0]
    assert set(seg) == {"name", "used", "residual", "z"} and len(rep["gyro"]["segments"]) == 160
    assert len(rep["accel"]["sigma"]["s2"]) == 3 and rep["passed"] is True


def test_calibration_file_round_trip_is_what_the_mru_loads(good, tmp_path):
    _, fit = good
    path = write_calibration(fit, tmp_path / "config" / "calibration-SIM-0007.toml")
    cal = load_calibration(path)
    assert cal.serial == "SIM-0007"
    for name in ("gyro", "accel"):
        a, b = getattr(cal, name), getattr(fit.calibration, name)
        assert all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("bias", "scale", "nonlinearity", "angles"))
    assert np.array_equal(cal.mag.soft_iron, fit.calibration.mag.soft_iron)
    m = np.array([[0.3, -0.2, 0.1]])
    assert np.array_equal(cal.gyro.compensate(m, 33.0), fit.calibration.gyro.compensate(m, 33.0))


def test_calibration_cuts_the_error_on_an_independent_session(good, tmp_path):
    sim, fit = good
    other = CalibrationPlan(temperatures_c=(0.0, 12.0, 27.0, 42.0), rates_deg_s=(30.0, 100.0), segment_s=10.0,
                            settle_s=1.0, soak_s=120.0)
    write_session(tmp_path, other, seed=7, noise_seed=99)        # same sensor, new noise, new rates and temperatures
    data = table_data(read_session(tmp_path))
    for name, dat in (("gyro", data.gyro), ("accel", data.accel)):
        ref, m, temp = dat.means(dat.x_b), dat.means(dat.m_s), dat.means(dat.temperature_c)
        raw = np.sqrt(np.mean((m - ref) ** 2))
        cal = np.sqrt(np.mean((getattr(fit.calibration, name).compensate(m, temp) - ref) ** 2))
        assert raw > 100 * cal, (name, raw, cal)                 # measured 197x (gyro), 220x (accel)
        true = calfit.calibration_from_params(_true_params(getattr(sim.truth, name)), 20.0)
        exact = true.forward(dat.x_b, dat.temperature_c)         # without noise: the calibration error alone
        err = np.abs(getattr(fit.calibration, name).compensate(exact, dat.temperature_c) - dat.x_b)
        assert np.sqrt(np.mean((exact - dat.x_b) ** 2)) > 300 * np.sqrt(np.mean(err**2))
    counts = data.samples.counts
    mean = lambda v: np.add.reduceat(v, np.cumsum(counts) - counts) / counts[:, None]  # noqa: E731
    comp = fit.calibration.mag.compensate(data.mag_t, np.nan)
    raw = np.sqrt(np.mean((mean(data.mag_t) - mean(data.mag_ref_b_t)) ** 2))
    assert raw > 300 * np.sqrt(np.mean((mean(comp) - mean(data.mag_ref_b_t)) ** 2))


# ---------------------------------------------------------------- broken sessions

@pytest.mark.parametrize("fault, expected", [
    ("scale-x", ["gyro axis x: scale error -", "wrong commanded rates for the x-axis segments",
                 "mag: 24 segments (T-10/rate/x/+10"]),
    ("missing-temperature", ["temperature step 50 C missing: all 32 segments scheduled at 50 C measured 30.",
                             "the chamber did not reach the setpoint"]),
    ("swapped-axis", ["segment T+30/rate/x/+60 (#67): gyro residual",
                      "the measured direction is body +y, the schedule's +x (swapped axis or wrong mounting)",
                      "the measured direction is body -y, the schedule's -x (wrong orientation"]),
    ("wrong-rate", ["segment T+30/rate/z/+60 (#79): gyro", "measured magnitude is 0.900",
                    "(wrong commanded rate); excluded from the fit"]),
    ("faulty-gyro-y", ["gyro axis y: scale error +1", "faulty sensor"]),
])
def test_broken_session_is_caught_with_a_clear_message(tmp_path, fault, expected):
    write_session(tmp_path, TINY, seed=5, fault=fault)
    fit = fit_session(tmp_path)
    text = "\n".join(map(str, fit.findings))
    assert not fit.passed and fault in FAULTS
    for phrase in expected:
        assert phrase in text, (phrase, text)
    if fault == "swapped-axis":            # exactly the six swapped segments are excluded, the rest is fitted
        assert (~fit.gyro.used).sum() == 6 and (~fit.accel.used).sum() == 6
        assert fit.gyro.chi2_per_dof < 1.5


def test_incomplete_recording_and_too_few_plateaus_are_caught(tmp_path):
    sim = write_session(tmp_path, TINY, seed=5)
    lines = (tmp_path / "imu.txt").read_text().splitlines()
    cut = next(s for s in sim.scheduled if s.setpoint_c == 50.0).t_start_s
    (tmp_path / "imu.txt").write_text("\n".join(x for x in lines if x.startswith("#") or float(x.split()[0]) < cut))
    fit = fit_session(tmp_path)
    text = "\n".join(map(str, fit.findings))
    assert "32 segments without IMU data (T+50/rate/x/+10" in text and "recording incomplete" in text
    assert "3 plateaus (-9, 10, 30 C)" in text and not fit.passed


def test_a_session_without_rates_in_both_directions_is_not_observable(tmp_path):
    write_session(tmp_path, TINY, seed=5)
    kept = [x for x in (tmp_path / "schedule.txt").read_text().splitlines() if "/rate/x/-" not in x]
    (tmp_path / "schedule.txt").write_text("\n".join(kept) + "\n")
    fit = fit_session(tmp_path)
    assert not fit.passed
    assert any("gyro axis x: only 3 positive and 0 negative input levels" in str(f) for f in fit.findings)


# ---------------------------------------------------------------- swing

def test_swing_recovers_soft_and_hard_iron(tmp_path):
    sim = write_swing_session(tmp_path, seed=4)
    fit = fit_session(tmp_path)
    m = fit.mag
    assert fit.passed and fit.calibration.gyro.is_identity
    assert np.all(np.abs(m.soft_iron - sim.truth.mag_soft_iron) < 4 * m.sigma_soft_iron)
    assert np.all(np.abs(m.hard_iron_t - sim.truth.mag_hard_iron_T) < 4 * m.sigma_hard_iron_t)


def test_level_swing_keeps_what_it_cannot_see_from_the_base(tmp_path, good):
    sim = write_swing_session(tmp_path, seed=4, roll_amplitude_deg=0.0, pitch_amplitude_deg=0.0)
    base = good[1].calibration
    fit = fit_session(tmp_path, base)
    warn = [str(f) for f in fit.findings if f.severity == "warning"]
    assert fit.passed and len(warn) == 1 and "z.S3+z.h" in warn[0] and "stays at the base calibration" in warn[0]
    assert fit.calibration.gyro is base.gyro and fit.calibration.serial == base.serial
    m, S = fit.mag, sim.truth.mag_soft_iron
    assert np.all(np.abs(m.soft_iron[:, :2] - S[:, :2]) < 4 * m.sigma_soft_iron[:, :2])   # horizontal columns seen
    b_down = 13e-6 * math.tan(math.radians(75.0))          # the combination S3 B_down + h is determined
    assert np.allclose(m.soft_iron[:, 2] * b_down + m.hard_iron_t, S[:, 2] * b_down + sim.truth.mag_hard_iron_T,
                       atol=3e-9)


# ---------------------------------------------------------------- command line

def test_cli_plan_fit_and_refusal(tmp_path, capsys):
    assert main(["calibrate", "plan", "--out", str(tmp_path / "plan.txt")]) == 0
    assert "Factory calibration plan" in capsys.readouterr().out
    assert len(read_schedule(tmp_path / "plan.txt")) == 190
    write_session(tmp_path / "ok", TINY, seed=6)
    out = tmp_path / "config" / "calibration-SIM-0006.toml"
    assert main(["calibrate", "fit", "--input", str(tmp_path / "ok"), "--out", str(out),
                 "--report", str(tmp_path / "r.json")]) == 0
    cap = capsys.readouterr()
    assert "quality control: PASSED" in cap.out and "identical" in cap.err
    assert load_calibration(out).serial == "SIM-0006" and json.loads((tmp_path / "r.json").read_text())["passed"]
    write_session(tmp_path / "bad", TINY, seed=6, fault="wrong-rate")
    bad = tmp_path / "bad.toml"
    assert main(["calibrate", "fit", "--input", str(tmp_path / "bad"), "--out", str(bad)]) == 1
    assert not bad.exists() and "not written" in capsys.readouterr().err
    assert main(["calibrate", "fit", "--input", str(tmp_path / "bad"), "--out", str(bad), "--force"]) == 1
    assert bad.exists()
    assert main(["calibrate", "fit", "--input", str(tmp_path / "missing")]) == 2
    assert "expected a calibration session directory" in capsys.readouterr().err


# ---------------------------------------------------------------- maths

def test_drift_correlation_is_the_exact_double_integral():
    span = np.array([[0.0, 10.0], [12.0, 30.0], [400.0, 405.0]])
    tau = 60.0
    G = calfit.drift_correlation(span, tau)
    for a in range(3):
        for b in range(3):
            ta = np.linspace(*span[a], 801)
            tb = np.linspace(*span[b], 801)
            num = np.trapezoid(np.trapezoid(np.exp(-np.abs(ta[:, None] - tb[None, :]) / tau), tb, axis=1), ta)
            assert math.isclose(G[a, b], num / np.ptp(ta) / np.ptp(tb), rel_tol=1e-5)
    assert np.all(np.linalg.eigvalsh(G) > 0)


def test_table_reference_senses_earth_rate_and_gravity():
    C0 = np.eye(3)[None].repeat(2, 0)
    omega = np.array([7.2921e-5 * 0.45, 0.0, -7.2921e-5 * 0.89])
    rate, f_b, b_b = calfit.table_reference(C0, np.array([0.0, 1.0]), np.zeros(2), np.array([0.0, 0.0]),
                                            np.array([1.0, 2 * np.pi]), omega, 9.8, np.array([1.0, 0.0, 2.0]))
    assert np.allclose(rate[0], omega)                           # at rest: the Earth rate
    assert np.allclose(rate[1], [0.0, 0.0, 1.0 + omega[2]])      # one full turn: horizontal part averages out
    assert np.allclose(f_b, [0.0, 0.0, -9.8]) and np.allclose(b_b[1], [1.0, 0.0, 2.0])


def test_lstsq_svd_reports_the_unobservable_column():
    A = np.column_stack([np.ones(5), np.arange(5.0), np.ones(5)])
    p, cov, null = calfit.lstsq_svd(A, 2.0 + np.arange(5.0))
    assert null == [(0, 2)] and np.allclose(A @ p, 2.0 + np.arange(5.0)) and math.isclose(p[0], p[2])


def test_triad_params_round_trip():
    cal = TriadCalibration(bias=np.full((3, 3), 1e-3), angles=np.arange(6) * 1e-3)
    p = calfit.params_from_calibration(cal)
    assert p.shape == (3, 10) and np.array_equal(p[:, 8:].ravel(), cal.angles)
    assert np.array_equal(calfit.params_from_calibration(calfit.calibration_from_params(p, 20.0)), p)


def test_fitted_file_in_the_mru_gives_factory_accuracy(tmp_path):
    """Blocks 4-5 end to end: fit a session of the transit scenario's raw sensor, load the file, run the MRU."""
    from benchmarks.common import installation_config, rms
    from seapath.io.nmea_in import NmeaDecoder, NmeaGnssAssembler
    from seapath.service.processor import ImuArrays, Processor
    from seapath.sim.scenarios import override
    from seapath.sim.simulator import LiveSimulator

    write_session(tmp_path / "session", COMPACT, seed=2)    # the same sensor as LiveSimulator(seed=2) draws
    fit = fit_session(tmp_path / "session")
    cal = load_calibration(write_calibration(fit, tmp_path / "calibration-SIM-0002.toml"))
    scn = override("transit", imu_grade=GRADES["raw_mems"])
    sim = LiveSimulator(scn, seed=2)
    proc = Processor(installation_config(scn), cal, {"heading", "speedlog"})
    dec, asm = NmeaDecoder(), NmeaGnssAssembler()
    err = []
    while sim.t_s < 300.0:
        b = sim.next_block(2.0)
        ev = [r for t, line in b.nmea for r in asm.feed(dec.decode(line, t))]
        s = proc.push(ImuArrays(b.t, b.dtheta, b.dv, b.temperature, b.mag), ev)
        if sim.t_s > 150.0:
            err.append(np.degrees(np.c_[s.roll - b.truth.euler[:, 0], s.pitch - b.truth.euler[:, 1]]))
    err = np.concatenate(err)
    worst = max(rms(err[:, 0]), rms(err[:, 1]))
    assert worst < 0.1, worst       # measured 0.026 deg, as with the true parameters; none: 1.4-2.5 deg
