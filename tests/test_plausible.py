"""Finite but absurd inputs are counted and dropped, never used (seapath.fusion.plausible; issue 22 item 3).

Live, the processor is the last gate before the engines: an IMU increment of 1e300 rad
made gtsam find its system indeterminate (a traceback), a GNSS height or velocity of
1e300 reached the smoother, a fix at the pole made a longitude of 4e9 deg. Here the
real processor and a real (inline) gtsam smoother run a simulated transit with such
samples and records mixed in.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from seapath.fusion import plausible
from seapath.fusion.types import CourseOverGround, GnssFix, GnssVelocity, Heading, SpeedLog
from seapath.io.nmea_in import NmeaDecoder, NmeaGnssAssembler
from seapath.service.processor import ImuArrays, Processor, SolutionBlock
from seapath.sim.scenarios import get_scenario
from seapath.sim.simulator import LiveSimulator

from benchmarks.common import installation_config


def test_the_limits_say_why() -> None:
    fix = GnssFix(t=1.0, lat=math.radians(63.4), lon=math.radians(10.4), h=50.0, sigma_n=0.5, sigma_e=0.5,
                  sigma_d=1.0)
    assert plausible.record_problem(fix) is None
    assert plausible.record_problem(replace(fix, lat=math.radians(90.0))) == "position"
    assert plausible.record_problem(replace(fix, h=1e300)) == "height"
    assert plausible.record_problem(replace(fix, sigma_n=1e-300)) == "sigma"
    assert plausible.record_problem(replace(fix, sigma_e=1e300)) == "sigma"
    assert plausible.record_problem(replace(fix, t=1e300)) == "time"
    assert plausible.record_problem(GnssVelocity(1.0, (5.0, 1.0, math.nan))) is None
    assert plausible.record_problem(GnssVelocity(1.0, (1e300, 1.0, 0.0))) == "speed"
    assert plausible.record_problem(GnssVelocity(1.0, (101.0, 0.0, 0.0))) == "speed"
    assert plausible.record_problem(GnssVelocity(1.0, (1.0, 1.0, 0.0), (1e-300, 0.1, 0.1))) == "sigma"
    assert plausible.record_problem(CourseOverGround(1.0, 0.5, 150.0)) == "speed"
    assert plausible.record_problem(SpeedLog(1.0, 1e300)) == "speed"
    assert plausible.record_problem(Heading(1.0, 0.3, sigma=1e-300)) == "sigma"
    t = np.array([0.005, 0.010, 0.015, 0.020])
    dth, dv = np.zeros((4, 3)), np.tile([0.0, 0.0, -0.049], (4, 1))
    assert not plausible.imu_problems(t, dth, dv, 0.0).any()
    dth[1, 2] = 0.26                                     # 52 rad/s over 5 ms
    dv[2, 0] = 1e300
    assert plausible.imu_problems(t, dth, dv, 0.0).tolist() == [False, True, True, False]


def _run(faults: bool, duration_s: float = 40.0) -> tuple[SolutionBlock, Processor]:
    scn = get_scenario("transit")
    sim = LiveSimulator(scn, seed=3)
    proc = Processor(installation_config(scn), None, {"gnss", "heading"})
    dec, asm = NmeaDecoder(), NmeaGnssAssembler()
    blocks = []
    while sim.t_s < duration_s - 1e-9:
        b = sim.next_block(1.0)
        events = []
        for t, line in b.nmea:
            events.extend(asm.feed(dec.decode(line, t)))
        dth, dv = np.array(b.dtheta), np.array(b.dv)
        if faults and 15.0 <= b.t[0] < 25.0:
            dth[50, 0] = 1e300                           # one absurd increment a second
            dv[120, 2] = -1e300
            fixes = [e for e in events if isinstance(e, GnssFix)]
            cogs = [e for e in events if isinstance(e, CourseOverGround)]
            events += [replace(fixes[0], h=1e300), replace(fixes[0], lat=math.radians(90.0)),
                       replace(fixes[0], sigma_n=1e-300), replace(cogs[0], speed=1e300),
                       GnssVelocity(fixes[0].t, (1e300, 0.0, 0.0))]
        blocks.append(proc.push(ImuArrays(b.t, dth, dv, b.temperature, b.mag), events))
    proc.settle()
    return SolutionBlock.concat(blocks), proc


def test_absurd_samples_and_records_are_counted_and_dropped() -> None:
    sol, proc = _run(True)
    c = proc.counters
    assert c["imu_implausible"] == 20
    assert c["implausible_fix_height"] == 10 and c["implausible_fix_position"] == 10
    assert c["implausible_fix_sigma"] == 10 and c["implausible_velocity_speed"] == 10
    assert c["implausible_course_speed"] == 10
    ok = sol.t > 20.0
    assert np.isfinite(sol.lat[ok]).all() and np.isfinite(sol.roll[ok]).all()
    assert np.all(np.abs(np.degrees(sol.lon[ok]) - 10.4) < 0.1)       # no longitude of 4e9 deg
    clean, _ = _run(False)
    # a sample with absurd increments holds the last good ones: the attitude stays where the clean run has it
    assert np.array_equal(sol.t, clean.t)
    later = clean.t > 30.0
    assert np.max(np.abs(np.degrees(sol.roll[later] - clean.roll[later]))) < 0.02
    assert proc.gnss is not None and proc.gnss.stats().get("smoother_restarts", 0) == 0
