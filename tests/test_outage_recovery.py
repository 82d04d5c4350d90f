"""GNSS outage recovery (issue 5): back from an outage, the output converges onto the aided position, no jump.

Simulation: ``transit`` with GNSS and HDT, GNSS lost from 120 s to 180 s. At
120 s the smoother has not yet settled its accelerometer biases, so the
coasting error reaches 10-13 m: a hard case, where the output used to snap
by as much in one 200 Hz step. Requirements (from the issue): no output-to-output
step, the motion ``v dt`` taken out, larger than the returning fix's horizontal
1-sigma; within that sigma of the aided position a few seconds later; GGA
quality back to GNSS meanwhile, with a sigma that covers the offset still to go;
normal operation untouched. Unit tests of the blend (:func:`fold_jump`,
:class:`PositionTracker` without the smoother) check the decay law by hand.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from benchmarks.common import run_scenario
from benchmarks.mru import horizontal_error_m
from benchmarks.smoother import output_steps_m, recovery
from seapath.fusion import earth
from seapath.fusion.navigator import PositionTracker, fold_jump
from seapath.fusion.types import GnssFix, GnssVelocity
from seapath.sim.aiding import GnssSpec
from seapath.sim.scenarios import override

OUTAGE = (120.0, 180.0)
SPEC = GnssSpec()
# the sigma the simulated receiver reports in GST (Gauss-Markov and white parts), horizontal
FIX_SIGMA_H = math.hypot(*[math.hypot(SPEC.sigma_h_m, SPEC.white_h_m)] * 2)


@pytest.fixture(scope="module")
def run():
    return run_scenario(override("transit", gnss__outages_s=(OUTAGE,)), 220.0, {"gnss", "heading"})


def test_no_output_step_beyond_the_fix_sigma_after_the_outage(run) -> None:
    rec = recovery(run, OUTAGE)
    assert rec["offset_at_return_m"] > 5 * FIX_SIGMA_H          # there was a jump to hide
    assert rec["fix_sigma_h_m"] == pytest.approx(FIX_SIGMA_H, rel=0.01)
    assert rec["largest_step_after_m"] <= FIX_SIGMA_H, rec
    t = run.solution.t
    steps = output_steps_m(run)
    assert np.all(np.isfinite(steps[(t[1:] > 60.0)]))
    # the return itself (from the first estimate with the new fix on): metres taken in without a
    # step beyond a decimetre; what is left is the smoother's own settling (before it, coasting)
    assert rec["largest_step_back_m"] < 0.1, rec


def test_converges_onto_the_aided_position_in_seconds(run) -> None:
    rec = recovery(run, OUTAGE)
    # 10-12 m at 0.71 m: 4.4-4.6 s for the blend alone; the smoother's estimate settles meanwhile
    assert 0.0 < rec["converged_after_s"] <= 6.0, rec
    t, err = run.solution.t, horizontal_error_m(run)
    assert err[np.searchsorted(t, OUTAGE[1] + 10.0)] < 1.0
    assert np.sqrt(np.mean(err[t > OUTAGE[1] + 10.0] ** 2)) < 1.0
    assert run.processor.nav.blend is None                        # over, not a permanent low-pass


def test_quality_and_sigma_stay_honest_during_the_blend(run) -> None:
    t, s = run.solution.t, run.solution
    err = horizontal_error_m(run)
    back = (t > OUTAGE[1] + 0.5) & (t < OUTAGE[1] + 10.0)
    assert np.all(s.quality[back] == SPEC.quality)               # GNSS-aided again, not "estimated"
    # the reported 1-sigma covers what is left of the offset (the error less the aided solution's own)
    assert np.all(err[back] <= s.sigma_h[back] + 0.5), float(np.max(err[back] - s.sigma_h[back]))
    assert s.sigma_h[np.searchsorted(t, OUTAGE[1] + 1.0)] > 5.0   # 1 s back: still metres to go


def test_normal_operation_has_no_blend(run) -> None:
    starts = [e.t_start for e in run.processor.nav.blends]
    assert len(starts) == 1 and OUTAGE[1] < starts[0] < OUTAGE[1] + 1.0, starts    # only the return
    t = run.solution.t
    assert np.max(output_steps_m(run)[(t[1:] > 60.0) & (t[1:] < OUTAGE[0])]) < 0.1


# ------------------------------------------------------------------ the blend itself


def test_step_within_sigma_is_taken_as_it_is() -> None:
    assert fold_jump(None, 5.0, np.array([0.3, 0.2]), 0.5, 0.005, 1.0) is None
    assert fold_jump(None, 5.0, np.array([3.0, 2.0]), 0.5, 0.005, 1.0, start=False) is None   # not back


def test_critically_damped_from_rest_hand_computed() -> None:
    b = fold_jump(None, 10.0, np.array([3.0, -4.0]), 0.5, 0.005, 1.0)   # 5 m at 0.5 m, tau 1 s
    assert b is not None and b.omega == 1.0
    x, v = b.at(np.array([10.0, 11.0, 12.0]))
    np.testing.assert_allclose(x[:, 0], 3.0 * np.array([1.0, 2.0 * math.exp(-1.0), 3.0 * math.exp(-2.0)]))
    np.testing.assert_allclose(v[0], 0.0, atol=1e-12)                # starts from rest
    np.testing.assert_allclose(v[1], -np.array([3.0, -4.0]) * math.exp(-1.0))     # x' = -w^2 x0 s e^-ws


@pytest.mark.parametrize("offset, sigma, expect_s", [(3.0, 0.71, 2.77), (12.4, 0.71, 4.58), (5.0, 0.02, 7.68)])
def test_within_sigma_after_log_of_the_offset(offset: float, sigma: float, expect_s: float) -> None:
    b = fold_jump(None, 0.0, np.array([0.0, offset]), sigma, 0.005, 1.0)
    t = np.arange(0.0, 30.0, 0.005)
    x, _ = b.at(t)
    assert t[np.argmax(np.hypot(x[:, 0], x[:, 1]) <= sigma)] == pytest.approx(expect_s, abs=0.05)
    assert np.max(np.abs(np.diff(x[:, 1]))) <= sigma                  # no 200 Hz step beyond sigma
    assert not b.done(3.0, 0.01) and b.done(29.0, 0.01)


def test_huge_jump_is_held_to_a_sigma_per_output_interval() -> None:
    sigma, dt = 0.02, 0.005
    b = fold_jump(None, 0.0, np.array([20.0, 0.0]), sigma, dt, 1.0)           # 1000 sigma
    assert b is not None and b.omega == pytest.approx(math.e * sigma / (20.0 * dt))
    t = np.arange(0.0, 60.0, dt)
    x, _ = b.at(t)
    assert np.max(np.abs(np.diff(x[:, 0]))) <= sigma * 1.0001
    u = brentq(lambda u: (1.0 + u) * math.exp(-u) - sigma / 20.0, 0.0, 50.0)
    assert t[np.argmax(x[:, 0] <= sigma)] == pytest.approx(u / b.omega, abs=0.01)     # 17 s


def test_a_step_during_a_blend_joins_it_and_only_slows_it() -> None:
    b = fold_jump(None, 0.0, np.array([2.0, 0.0]), 0.5, 0.005, 1.0)
    x1, v1 = (a[0] for a in b.at(np.array([1.0])))
    b2 = fold_jump(b, 1.0, np.array([0.1, 0.0]), 0.5, 0.005, 1.0)          # still 1.5 m to go: joins
    np.testing.assert_allclose(b2.x0_n, x1 + [0.1, 0.0])
    np.testing.assert_allclose(b2.v0_n, v1)
    assert b2.omega == b.omega
    assert fold_jump(b2, 6.0, np.array([0.1, 0.0]), 0.5, 0.005, 1.0) is b2   # within sigma by then: passes
    b3 = fold_jump(b2, 1.0, np.array([0.0, 300.0]), 0.5, 0.005, 1.0)        # a huge one: slower
    assert b3.omega < b2.omega


def _fix(t: float, north_m: float = 0.0) -> GnssFix:
    lat0, lon0 = math.radians(60.0), math.radians(5.0)
    rm, _ = earth.radii(lat0)
    return GnssFix(t, lat0 + north_m / float(rm), lon0, 10.0, 0.5, 0.5, 1.0, quality=2)


def _north_m(lat: np.ndarray) -> np.ndarray:
    rm, _ = earth.radii(math.radians(60.0))
    return (lat - math.radians(60.0)) * float(rm)


def test_tracker_without_smoother_recovers_from_dead_reckoning_without_a_jump() -> None:
    """At rest; the last velocity says 0.1 m/s north, so 30 s of dead reckoning end 3 m off."""
    nav = PositionTracker((0.0, 0.0, 0.0), gnss_timeout_s=1.0)
    out_t, out_n, out_q, out_s = [], [], [], []

    def run_to(t_end: float, fixes: bool) -> None:
        while not out_t or out_t[-1] < t_end - 1e-9:
            t0 = out_t[-1] if out_t else 0.0
            if fixes and round(t0 / 0.2, 6) % 1 == 0:           # 5 Hz, applied once the output reaches them
                nav.add_velocity(GnssVelocity(t0, np.zeros(3)), None, None)
                nav.add_fix(_fix(t0), None)
            t = t0 + 0.005 * np.arange(1, 11)                     # 200 Hz in blocks of 50 ms
            nb = nav.propagate(t, math.nan)
            out_t.extend(t), out_n.extend(_north_m(nb.lat)), out_q.extend(nb.quality), out_s.extend(nb.sigma_h)

    run_to(10.0, fixes=True)
    assert out_n[-1] == pytest.approx(0.0, abs=1e-6) and not nav.blends      # the first fix: no blend
    nav.add_velocity(GnssVelocity(10.0, np.array([0.1, 0.0, 0.0])), None, None)
    run_to(40.0, fixes=False)
    assert out_q[-1] == 6 and out_n[-1] == pytest.approx(3.0, abs=0.01)
    i_back = len(out_t)
    run_to(50.0, fixes=True)
    t, n, q, s = (np.array(a[i_back - 1:]) for a in (out_t, out_n, out_q, out_s))
    sigma = math.hypot(0.5, 0.5)
    assert np.max(np.abs(np.diff(n))) <= sigma and np.max(np.abs(np.diff(n))) < 0.02    # at rest: v dt = 0
    assert len(nav.blends) == 1 and nav.blends[0].offset_m == pytest.approx(3.0, abs=0.01)
    u = brentq(lambda u: (1.0 + u) * math.exp(-u) - sigma / 3.0, 0.0, 50.0)      # w = 1/s here
    assert nav.blends[0].t_start == pytest.approx(40.0)
    assert nav.blends[0].t_within_sigma - 40.0 == pytest.approx(u, abs=0.01)      # 2.8 s
    assert np.all(q[1:] == 2)                                                     # GNSS again at once
    assert np.all(s[1:] >= np.abs(n[1:]) - 1e-9)                                  # sigma covers the offset
    assert abs(n[-1]) < 0.03 and nav.blend is None


def test_no_blend_at_start_up_in_normal_operation_or_for_a_small_step_after_a_gap() -> None:
    nav = PositionTracker((10.0, 0.0, 0.0), gnss_timeout_s=1.0)
    nav.add_fix(_fix(0.2), None)                       # not levelled: the antenna's position
    nav.propagate(np.array([0.2, 0.3]), math.nan)
    nav.add_fix(_fix(0.4), np.eye(3))                  # the lever arm now: 10 m aft of it, taken at once
    nb = nav.propagate(np.array([0.45]), math.nan)
    assert _north_m(nb.lat)[0] == pytest.approx(-10.0, abs=1e-4) and not nav.blends
    nav.add_fix(_fix(2.0, 0.4), np.eye(3))             # 1.6 s later, 0.4 m off: within sigma, no blend
    nb = nav.propagate(np.array([2.05]), math.nan)
    assert _north_m(nb.lat)[0] == pytest.approx(-9.6, abs=1e-4) and not nav.blends
    nav.add_fix(_fix(2.2, 3.4), np.eye(3))             # 3 m without a gap: not a recovery, as before
    nb = nav.propagate(np.array([2.25]), math.nan)
    assert _north_m(nb.lat)[0] == pytest.approx(-6.6, abs=1e-4) and not nav.blends
    nav.add_fix(_fix(4.0, 0.4), np.eye(3))             # 3 m after a 1.8 s gap: blended
    nb = nav.propagate(np.array([4.005]), math.nan)
    assert len(nav.blends) == 1 and _north_m(nb.lat)[0] == pytest.approx(-6.6, abs=0.01)


def test_the_smoothers_coasting_estimates_start_no_blend_its_first_aided_one_does() -> None:
    nav = PositionTracker((0.0, 0.0, 0.0), gnss_timeout_s=3.0)
    lat0, lon0 = math.radians(60.0), math.radians(5.0)
    rm, _ = earth.radii(lat0)
    nav.add_fix(_fix(0.0), None)
    for k, (age, north) in enumerate([(0.0, 0.0), (0.0, 0.0), (5.0, 2.0), (6.0, 4.0), (0.0, 0.0)]):
        nav.propagate(np.array([k + 0.5, k + 1.0]), math.nan)
        nav.set_state(k + 1.0, lat0 + north / float(rm), lon0, 10.0, np.zeros(3), 0.5, gnss_age_s=age)
        assert len(nav.blends) == (1 if k == 4 else 0), k          # coasting steps of 2 m: as they come
    nb = nav.propagate(np.array([5.005]), math.nan)
    assert _north_m(nb.lat)[0] == pytest.approx(4.0, abs=0.01)   # back: 4 m to go, no jump
