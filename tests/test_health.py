"""The health state machines on a fake clock: each transition, its reason, logged once."""
from __future__ import annotations

import logging

import pytest

from seapath.config import ConfigError, HealthSection
from seapath.fusion.types import GnssFix, Health
from seapath.service.health import (PipelineFeed, SensorHealth, SensorRule, SolutionHealth, feed_records, for_inputs,
                                    imu_rule, rules)
from simrun import blocks, transit_processor


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_sensor_goes_through_every_state_and_back() -> None:
    s = SensorHealth("gnss", SensorRule(degraded_after_s=1.5, invalid_after_s=10.0, warmup=3))
    assert s.evaluate(0.0) == Health.ABSENT
    s.good(0.0)
    assert s.evaluate(0.1) == Health.ALIGNING and "1 of 3" in s.reason
    s.good(0.2, 2)
    assert s.evaluate(0.3) == Health.NOMINAL
    assert s.evaluate(1.6) == Health.NOMINAL                     # 1.4 s since the last fix
    assert s.evaluate(1.8) == Health.DEGRADED and "late" in s.reason
    assert s.evaluate(10.3) == Health.INVALID and "no valid data for 10.1" in s.reason
    s.good(11.0)
    assert s.evaluate(11.0) == Health.NOMINAL                    # warm already: straight back
    assert s.transitions == 5


def test_rejections_and_complaints_degrade() -> None:
    s = SensorHealth("imu", imu_rule(0.05))
    s.good(0.0, 200)
    assert s.evaluate(0.0) == Health.NOMINAL
    s.bad(0.001, 20)                                      # 20 of the last 200 rejected: > 5 %
    assert s.evaluate(0.001) == Health.DEGRADED and "rejected" in s.reason
    s.good(0.002, 200)
    assert s.evaluate(0.002) == Health.NOMINAL
    s.complain(0.002, "the smoother disagrees", hold_s=2.0)
    s.good(1.0)
    assert s.evaluate(1.0) == Health.DEGRADED and s.reason == "the smoother disagrees"
    s.good(2.1)
    assert s.evaluate(2.1) == Health.NOMINAL


def test_imu_rule_degraded_at_60_percent_invalid_at_the_limit() -> None:
    s = SensorHealth("imu", imu_rule(0.05))
    s.good(0.0, 100)
    assert s.evaluate(0.029) == Health.NOMINAL
    assert s.evaluate(0.031) == Health.DEGRADED
    assert s.evaluate(0.051) == Health.INVALID


def test_only_rejected_data_is_invalid_not_absent() -> None:
    s = SensorHealth("gnss", SensorRule(1.0, 5.0))
    s.bad(0.0, 4)
    assert s.evaluate(0.0) == Health.INVALID and "none valid" in s.reason


def test_solution_state_from_the_imu_the_attitude_and_the_aiding(caplog) -> None:
    clock = Clock()
    imu = SensorHealth("imu", imu_rule(0.05))
    gnss = SensorHealth("gnss", SensorRule(1.5, 10.0, warmup=1))
    sol = SolutionHealth(clock, imu, [gnss])
    assert sol.evaluate("LEVELLING") == Health.ABSENT
    imu.good(clock.t, 100)
    assert sol.evaluate("LEVELLING") == Health.ALIGNING
    gnss.good(clock.t)
    with caplog.at_level(logging.INFO, logger="seapath.service.health"):
        assert sol.evaluate("NOMINAL") == Health.NOMINAL
        assert sol.evaluate("NOMINAL") == Health.NOMINAL         # no change: nothing logged again
    assert sum("solution ALIGNING -> NOMINAL" in r.message for r in caplog.records) == 1
    clock.t += 2.0
    imu.good(clock.t, 400)
    assert sol.evaluate("NOMINAL") == Health.DEGRADED and "gnss DEGRADED" in sol.reason
    clock.t += 0.06                                       # the IMU stops
    assert sol.evaluate("NOMINAL") == Health.INVALID and sol.reason.startswith("IMU:")
    report = sol.report()
    assert report["solution"]["state"] == Health.INVALID and report["imu"]["state"] == Health.INVALID
    assert report["gnss"]["good"] == 1


def test_pipeline_feed_counts_increments_dated_by_arrival() -> None:
    clock = Clock()
    sol = for_inputs(HealthSection(), [("imu", "imu"), ("gps", "gnss")], clock)
    feed = PipelineFeed(sol, ["gps"])
    feed.step(clock.t, {"imu": (50, 0), "gps": (5, 0)}, {"imu": clock.t - 0.001, "gps": clock.t - 0.4})
    feed.step(clock.t, {"imu": (50, 0), "gps": (5, 0)}, {})          # nothing new: no good message
    assert sol.sensors["imu"].n_good == 50 and sol.sensors["gps"].t_good == pytest.approx(clock.t - 0.4)
    feed.step(clock.t, {"imu": (50, 0), "gps": (5, 0)}, {}, smoother_unhealthy=3)
    clock.t += 0.01
    sol.sensors["imu"].good(clock.t, 10)
    assert sol.evaluate("NOMINAL") == Health.DEGRADED and "smoother" in sol.sensors["gps"].reason


def test_sensor_time_feed_by_record_type() -> None:
    clock = Clock()
    sol = SolutionHealth(clock, SensorHealth("imu", imu_rule(0.05)), [SensorHealth("gnss", SensorRule(1.5, 10))])
    feed_records(sol, [99.99, 100.0], [GnssFix(99.9, 1.1, 0.2, 10.0)])
    assert sol.imu.n_good == 2 and sol.sensors["gnss"].n_good == 1


def test_inconsistent_limits_name_the_section() -> None:
    with pytest.raises(ConfigError, match=r"\[health\]"):
        rules(HealthSection(gnss_degraded_after_s=20.0, gnss_invalid_after_s=10.0))


def test_the_smoothers_warm_up_is_no_complaint_about_the_fixes() -> None:
    """Its first estimates are unhealthy because it has just started (its warm-up), not because
    it rejects the fixes: they once made the GNSS inputs DEGRADED for 2 s at every start."""
    src, proc, dec, asm = transit_processor(seed=1, smoother="inline", defer_motion=False)
    for b, events in blocks(src, dec, asm, 40.0):
        proc.push(b.imu, events)
    c = proc.gnss.counters
    assert c.get("smoother_warming_up", 0) > 0 and c["smoother_feedback"] > 0
    assert c.get("smoother_unhealthy", 0) == 0


def test_states_read_as_their_names_in_logs_files_and_json() -> None:
    """Health and Status are enums in the code and plain names everywhere they are written."""
    import json
    from seapath.fusion.types import Status
    report = {"imu": {"state": Health.NOMINAL}, "solution": {"state": Health.ALIGNING, "mru": Status.LEVELLING}}
    assert str(report) == "{'imu': {'state': 'NOMINAL'}, 'solution': {'state': 'ALIGNING', 'mru': 'LEVELLING'}}"
    assert json.dumps(report) == json.dumps({"imu": {"state": "NOMINAL"},
                                             "solution": {"state": "ALIGNING", "mru": "LEVELLING"}})
    assert ",".join([Status.NOMINAL, Health.DEGRADED]) == "NOMINAL,DEGRADED" and f"{Health.INVALID:8s}|" == "INVALID |"
