"""The GNSS smoother in the processor: convergence, outliers, outage, the process link."""
import math

import numpy as np
import pytest

from benchmarks.common import rms, run_scenario
from seapath.fusion.smoother import SmootherConfig
from seapath.service.gnss_aiding import ProcessSmoother
from seapath.sim.scenarios import override


def _horizontal(run):
    s, tr = run.solution, run.truth
    return np.hypot((s.lat - tr.lat) * 6.371e6, (s.lon - tr.lon) * 6.371e6 * np.cos(tr.lat))


@pytest.fixture(scope="module")
def circle():
    return run_scenario("circle", 150, {"gnss", "heading"})


def test_smoother_aids_attitude_heading_and_position(circle):
    e = circle.errors_deg()
    t = circle.solution.t
    m = t > t[0] + 60
    assert rms(e["roll"][m]) < 0.05 and rms(e["pitch"][m]) < 0.05
    assert rms(e["heading"][m]) < 0.1
    assert rms(_horizontal(circle)[m]) < 1.5
    st = circle.processor.gnss.stats()
    assert st["smoother_errors"] == 0 and st["states"] > 600
    # the attitude feedback comes with every update: at 5 Hz GNSS two a second (states_per_update)
    assert circle.processor.mru.counters["external_updates"] > 1.5 * 150
    assert np.all(np.isfinite(circle.processor.mru.accel_bias_b))


def test_outliers_are_rejected_and_counted():
    scn = override("transit", gnss__outlier_fraction=0.05, gnss__outlier_m=30.0)
    run = run_scenario(scn, 120, {"gnss", "heading"})
    st = run.processor.gnss.stats()
    assert st["fixes_rejected"] >= 0.03 * st["fixes"]          # about 5 % injected
    m = run.solution.t > 60
    assert rms(_horizontal(run)[m]) < 1.5


def test_outage_coasts_and_recovers():
    scn = override("transit", gnss__outages_s=((60.0, 90.0),))
    run = run_scenario(scn, 120, {"gnss", "heading"})
    t = run.solution.t
    err = _horizontal(run)
    q = run.solution.quality
    inside = (t > 65) & (t < 90)
    assert np.all(q[inside] == 6)                                # GGA 6: estimated (coasting)
    assert err[np.searchsorted(t, 89.9)] < 10.0
    assert rms(err[(t > 100) & (t < 120)]) < 1.5                 # recovered
    e = run.errors_deg()
    assert rms(e["roll"][inside]) < 0.1 and rms(e["pitch"][inside]) < 0.1


def test_process_link_runs_the_smoother_in_its_own_process():
    link = ProcessSmoother(SmootherConfig())
    try:
        assert link.proc.is_alive()
        from seapath.fusion.types import GnssFix
        t = np.arange(1, 201) * 0.005
        dv = np.tile([0.0, 0.0, -9.82 * 0.005], (200, 1))
        fix = GnssFix(0.2, math.radians(63.4), math.radians(10.4), 40.0, 0.5, 0.5, 1.0)
        w = np.zeros((200, 3))
        # the first state waits for IMU increments before it (the lever-arm velocity needs the rates)
        link.send("batch", 1, [("init", (np.eye(3), 0.01, 0.01)), ("imu", (t[:40], w[:40], dv[:40])),
                               ("fix", (fix,)), ("imu", (t[40:], w[40:], dv[40:]))])
        got = link.results(1, wait_s=20.0)
        assert got and got[0].lat == pytest.approx(math.radians(63.4), abs=1e-6)
    finally:
        link.close()
    assert not link.proc.is_alive()


def _transit_with(monkeypatch, seconds: float, **smoother):
    """The GNSS-only transit (heading unknown at the first state) with smoother settings changed."""
    from dataclasses import replace
    from seapath.service.gnss_aiding import GnssAiding
    config = GnssAiding.config
    monkeypatch.setattr(GnssAiding, "config", staticmethod(lambda cfg: replace(config(cfg), **smoother)))
    return run_scenario("transit", seconds, {"gnss"})


def test_states_leave_the_window_a_second_at_a_time(monkeypatch):
    """Stamped by the second they fall in, the states are marginalised in groups (an update's
    main cost, once a second instead of at every state), with the output of one by one."""
    one_by_one = _transit_with(monkeypatch, 60, marginalize_every_s=0.0, states_per_update=1)
    grouped = _transit_with(monkeypatch, 60, marginalize_every_s=1.0, states_per_update=1)
    sm = grouped.processor.gnss.link.sm
    stamps = np.array(sorted(set(sm._smoother.timestamps().values())))
    assert np.all(stamps == np.floor(stamps))                     # whole seconds
    lag = sm.cfg.lag_s
    assert lag <= stamps[-1] - stamps[0] <= lag + 1.0             # the window: the lag plus at most a slot
    single = one_by_one.processor.gnss.link.sm._smoother.timestamps().values()
    assert len(set(single)) > 4 * len(stamps)                     # one stamp per state (5 Hz) without grouping
    m = grouped.solution.t > 20
    for k in ("roll", "pitch"):
        assert np.max(np.abs(grouped.errors_deg()[k][m] - one_by_one.errors_deg()[k][m])) < 2e-3
    assert np.max(np.abs(grouped.errors_deg()["heading"][m] - one_by_one.errors_deg()["heading"][m])) < 0.07
    assert np.max(np.abs(_horizontal(grouped)[m] - _horizontal(one_by_one)[m])) < 0.02
    assert grouped.processor.gnss.stats().get("restarts", 0) == 0


def test_states_go_into_updates_up_to_four_at_a_time(monkeypatch):
    """Every state keeps its factors; up to four go into one update (see WindowPolicy.hold),
    never a slot's first with others, and the output is that of one update per state."""
    single = _transit_with(monkeypatch, 120, states_per_update=1)
    batched = _transit_with(monkeypatch, 120, states_per_update=4)
    s1, s4 = single.processor.gnss.stats(), batched.processor.gnss.stats()
    assert s4["states"] == s1["states"] and s4["fixes"] == s1["fixes"] and s4["velocities"] == s1["velocities"]
    assert s1["updates"] == s1["states"] + 1                      # and the first state's
    assert 0.35 * s4["states"] < s4["updates"] < 0.45 * s4["states"]   # 5 Hz: 0.0 alone, 0.2-0.8 together
    sm = batched.processor.gnss.link.sm
    assert sm._held is None or len(sm._held[2]) // sm.keys_per_state < 4
    m = batched.solution.t > 60
    e1, e4 = single.errors_deg(), batched.errors_deg()
    # GNSS-only heading: 0.2 deg RMS of noise, the instants differ by up to half of it; a state's
    # velocity joins the update after its own (it waits for the hull rate), so the batches differ
    for k, tol, tol_max in (("roll", 1.5e-3, 0.01), ("pitch", 1.5e-3, 0.01), ("heading", 0.01, 0.2)):
        assert abs(rms(e4[k][m]) - rms(e1[k][m])) < tol, k
        assert np.max(np.abs(e4[k][m] - e1[k][m])) < tol_max, k
    assert abs(rms(_horizontal(batched)[m]) - rms(_horizontal(single)[m])) < 0.01
    assert batched.processor.gnss.stats().get("restarts", 0) == 0
