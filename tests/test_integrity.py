"""Solution integrity: NOMINAL only while the smoother's own consistency supports its stated accuracy."""
import math

import numpy as np
import pytest

from seapath.fusion.integrity import IntegrityConfig, IntegrityMonitor
from seapath.fusion.types import Health


def _counts(k, fix_rej=0, vel_rej=0, nis_vel=0.3, headings=True):
    """Cumulative smoother counts after ``k`` estimates of one 5 Hz epoch each."""
    return {"fixes": k, "fixes_rejected": fix_rej, "velocities": k, "velocities_rejected": vel_rej,
            "headings": k if headings else 0, "headings_rejected": 0, "nis_fixes": 0.5 * 3 * k, "dof_fixes": 3 * k,
            "nis_velocities": nis_vel * 3 * (k - vel_rej), "dof_velocities": 3 * (k - vel_rej),
            "nis_headings": 0.5 * k if headings else 0, "dof_headings": k if headings else 0, "restarts": 0}


def _run(mon, seconds, counts_at, t0=0.0, velocity=lambda t: (10.0, 0.0)):
    state = None
    for i in range(int(seconds * 5)):
        t = t0 + i * 0.2
        mon.on_fix(t)
        mon.on_estimate(t, counts_at(i + 1), warm=i >= 25, heading_sigma_rad=math.radians(0.05), vel_n=velocity(t))
        state = mon.evaluate(t)
    return state


def test_consistent_smoother_is_nominal_after_its_warm_up():
    mon = IntegrityMonitor()
    assert mon.evaluate(0.0)[0] == Health.ALIGNING
    assert _run(mon, 60, _counts) == (Health.NOMINAL, "consistent")


def test_no_nominal_before_the_window_holds_innovations():
    """The first warm estimate rests on a few seconds of data: its covariance is at its least
    trustworthy (seed 11 in DP: roll 0.17 deg off against 3 sigma of 0.169 deg for 1.6 s). An
    empty window argues for nothing, so the monitor waits until it has seen the innovations."""
    mon = IntegrityMonitor()
    state, why = _run(mon, 10.4, _counts)           # warm from 5 s; counted from 10 s (settle_s)
    assert state == Health.ALIGNING and "checking the smoother's consistency" in why
    for i in range(52, 65):                          # 2.6 s more: 13 fixes and velocities, 78 dof
        mon.on_fix(0.2 * i)
        mon.on_estimate(0.2 * i, _counts(i + 1), warm=True, heading_sigma_rad=math.radians(0.05), vel_n=(10.0, 0.0))
    assert mon.evaluate(0.2 * 64) == (Health.NOMINAL, "consistent")


def test_a_lever_arm_moved_from_its_prior_counts_only_with_the_heading_observable():
    """The move test's sigma is linear in the heading: DP without a heading sensor moves a right arm."""
    moved = lambda headings: lambda k: {**_counts(k, headings=headings), "lever_moved": 1.0,  # noqa: E731
                                         "lever_x": -8.0, "lever_y": 1.5, "lever_z": -12.3, "lever_sigma": 0.05}
    state, why = _run(IntegrityMonitor(), 60, moved(False))
    assert state == Health.DEGRADED and "heading not observable" in why
    state, why = _run(IntegrityMonitor(), 60, moved(True))
    assert state == Health.DEGRADED and "lever arm disagrees" in why


def test_rejected_velocities_degrade_the_solution():
    mon = IntegrityMonitor()
    _run(mon, 60, _counts)
    state, why = _run(mon, 40, lambda k: _counts(300 + k, vel_rej=k // 4), t0=60.0)   # 25 % rejected
    assert state == Health.DEGRADED and "velocities rejected" in why


def test_innovations_larger_than_stated_degrade_the_solution():
    """A 2 m wrong lever arm: velocities accepted, but their innovations twice their sigma and more."""
    mon = IntegrityMonitor()
    state, why = _run(mon, 60, lambda k: _counts(k, nis_vel=6.0))
    assert state == Health.DEGRADED and "inconsistent with the IMU" in why


def test_smoother_that_produces_no_estimates_is_not_nominal():
    mon = IntegrityMonitor()
    _run(mon, 60, _counts)
    for i in range(50):                           # fixes go on for 10 s, estimates stop
        mon.on_fix(60.0 + 0.2 * i)
    state, why = mon.evaluate(70.0)
    assert state == Health.DEGRADED and "no smoother estimate" in why


def test_gnss_only_heading_needs_a_turn_or_a_speed_change():
    mon = IntegrityMonitor()
    straight = _run(mon, 100, lambda k: _counts(k, headings=False))
    assert straight[0] == Health.DEGRADED and "heading not observable" in straight[1]
    # a 30 deg turn at 10 m/s: the velocity changes by 5 m/s
    turned = _run(mon, 30, lambda k: _counts(500 + k, headings=False), t0=100.0,
                  velocity=lambda t: (10 * math.cos(math.radians(30)), 10 * math.sin(math.radians(30))))
    assert turned == (Health.NOMINAL, "consistent")


def test_a_restart_holds_the_solution_degraded_while_it_reconverges():
    cfg = IntegrityConfig()
    mon = IntegrityMonitor(cfg)
    _run(mon, 60, _counts)
    restarted = lambda k: {**_counts(k), "restarts": 1, "last_restart": "IMU gap of 1.500 s"}   # noqa: E731
    state, why = _run(mon, 10, restarted, t0=60.0)
    assert state == Health.DEGRADED and "IMU gap" in why
    assert _run(mon, cfg.restart_hold_s + 5, restarted, t0=70.0)[0] == Health.NOMINAL


def test_an_antenna_swinging_on_a_mast_is_no_turn():
    """DP in a seaway with the antenna 40 m up: its velocity swings by metres a second with the
    roll, the vessel's mean velocity does not change: heading stays unobservable without a sensor."""
    mon = IntegrityMonitor()
    swing = lambda t: (3.5 * math.sin(2 * math.pi * t / 9.0), 0.4 * math.cos(2 * math.pi * t / 40.0))  # noqa: E731
    state, why = _run(mon, 300, lambda k: _counts(k, headings=False), velocity=swing)
    assert state == Health.DEGRADED and "heading not observable" in why and not mon.heading_observable


@pytest.mark.parametrize("nan", [math.nan, math.inf])
def test_non_finite_velocities_do_not_count_as_a_turn(nan):
    mon = IntegrityMonitor()
    for i in range(200):
        mon.on_estimate(0.2 * i, None, True, vel_n=(10.0, 0.0) if i % 2 else (nan, 0.0))
    assert mon._excitation == 0.0


# ----------------------------------------------------------------------------- end to end
from benchmarks.integrity import Case, score, scenario_of, simulate_and_solve   # noqa: E402


def test_a_missing_lever_arm_never_passes_as_nominal():
    """The antenna 14.5 m from the IMU, the installer entered nothing: before, NOMINAL from 16 s
    with 8-10 m of position error and 0.4 deg of tilt error."""
    r = score(Case("omitted", lever_config="omitted"), seed=1, duration_s=150.0)
    assert r["hmi_epochs"] == 0


def test_a_configured_lever_arm_2_m_wrong_is_flagged_within_seconds():
    """The installer's lever arm 2 m off (mostly vertical): the estimate, held by its tight prior,
    crossed 4 sigma of the configuration only at 93 s, and the solution was NOMINAL with 0.16 deg
    of roll error meanwhile. How far the data have moved it from its prior shows it at 23 s."""
    def health_of(lever_config: str) -> dict:
        scn, lever = scenario_of(Case(lever_config, lever_config=lever_config), 20, 40.0)
        s = simulate_and_solve(scn, lever, 40.0)["solution"]
        return {round(t, 1): h for t, h in zip(s.t.tolist(), s.health)}
    right, wrong = health_of("configured"), health_of("wrong")
    assert all(right[round(t, 1)] == "NOMINAL" for t in np.arange(25.0, 40.0, 0.5))
    assert all(wrong[round(t, 1)] == "DEGRADED" for t in np.arange(25.0, 40.0, 0.5))


def test_a_clean_transit_with_dual_antenna_heading_is_nominal_within_30_s():
    r = score(Case("transit"), seed=2, duration_s=90.0)
    assert r["hmi_epochs"] == 0 and r["time_to_nominal_s"] <= 30.0
    assert r["nominal_share_after_first"] > 0.99
    assert r["fixes_accepted"] == 1.0 and r["velocities_accepted"] > 0.99


def test_a_smoother_that_stops_producing_estimates_is_restarted(monkeypatch):
    """Alive but silent (as after the IMU-gap loop): restarted after STUCK_S, DEGRADED meanwhile."""
    from seapath.fusion import smoother as sm_mod
    first = []
    orig = sm_mod.GnssSmoother.add_imu

    def add_imu(self, t, dtheta, dv):
        out = orig(self, t, dtheta, dv)
        if not first:
            first.append(self)
        return [] if self is first[0] and t[-1] > 40.0 else out

    monkeypatch.setattr(sm_mod.GnssSmoother, "add_imu", add_imu)
    scn, lever = scenario_of(Case("transit"), 3, 90.0)
    r = simulate_and_solve(scn, lever, 90.0)
    assert r["stats"]["smoother_stuck_restarts"] == 1
    s = r["solution"]
    health = {round(t, 1): h for t, h in zip(s.t.tolist(), s.health)}
    assert health[39.0] == "NOMINAL"
    assert all(health[round(t, 1)] != "NOMINAL" for t in (44.0, 50.0, 60.0))       # stuck, then re-converging
    assert health[89.0] == "NOMINAL"
