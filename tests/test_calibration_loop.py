"""Blocks 4 and 5 end to end: an uncalibrated MEMS IMU plus its factory calibration file.

The simulator draws the raw sensor errors (0.2 deg/s bias with temperature terms,
1 % scale, 0.5 deg misalignment, non-linearity); the calibration file written
from those parameters and loaded by the service must bring the attitude back to
the accuracy of a factory-calibrated unit, and without it the attitude is poor.
"""

import numpy as np

from benchmarks.common import installation_config, rms
from seapath.calibration.calfile import dump_calibration, load_calibration
from seapath.fusion.calibration import ImuCalibration, TriadCalibration, misalignment_angles
from seapath.io.nmea_in import NmeaDecoder, NmeaGnssAssembler
from seapath.service.processor import ImuArrays, Processor
from seapath.sim.scenarios import override
from seapath.sim.sensors import GRADES
from seapath.sim.simulator import LiveSimulator


def _triad(truth) -> TriadCalibration:
    p = truth.poly
    return TriadCalibration(bias=p[:, 0:3], scale=p[:, 3:6], nonlinearity=p[:, 6:8],
                            angles=misalignment_angles(truth.C_sb))


def _run(cal, seconds=300.0):
    scn = override("transit", imu_grade=GRADES["raw_mems"])
    sim = LiveSimulator(scn, seed=2)
    proc = Processor(installation_config(scn), cal, {"heading", "speedlog"})
    dec, asm = NmeaDecoder(), NmeaGnssAssembler()
    err = []
    while sim.t_s < seconds:
        b = sim.next_block(2.0)
        ev = [r for t, line in b.nmea for r in asm.feed(dec.decode(line, t))]
        s = proc.push(ImuArrays(b.t, b.dtheta, b.dv, b.temperature, b.mag), ev)
        if sim.t_s > 150.0:
            err.append(np.degrees(np.c_[s.roll - b.truth.euler[:, 0], s.pitch - b.truth.euler[:, 1]]))
    return np.concatenate(err)


def test_raw_mems_with_its_calibration_file_matches_factory_accuracy(tmp_path):
    truth = LiveSimulator(override("transit", imu_grade=GRADES["raw_mems"]), seed=2).sensor_truth
    cal = ImuCalibration(serial="SIM-RAW", gyro=_triad(truth.gyro), accel=_triad(truth.accel))
    path = tmp_path / "calibration-SIM-RAW.toml"
    path.write_text(dump_calibration(cal))
    loaded = load_calibration(path)
    assert loaded.serial == "SIM-RAW" and np.allclose(loaded.gyro.bias, cal.gyro.bias)
    err_cal = _run(loaded)
    err_raw = _run(ImuCalibration())
    with_cal = max(rms(err_cal[:, 0]), rms(err_cal[:, 1]))
    without = max(rms(err_raw[:, 0]), rms(err_raw[:, 1]))
    assert with_cal < 0.1, with_cal                 # measured 0.024 deg
    assert without > 10 * with_cal, (without, with_cal)   # measured 1.4-2.5 deg
