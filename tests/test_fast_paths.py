"""The per-sample (pure Python) paths for small blocks give the same bits as the array paths.

Blocks of up to ``SMALL_BLOCK`` epochs (the daemon's one-sample pushes) avoid
numpy's per-call overhead with scalar code that repeats the array path's
arithmetic operation for operation. These tests run both paths on the same
inputs (the array path forced by setting ``SMALL_BLOCK`` below every block size)
and require identical results, NaN where NaN.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from seapath.fusion import heave_auto, heave_delayed, lever, navigator
from seapath.fusion.heave import RealtimeHeave
from seapath.fusion.heave_delayed import DelayedHeave, interp_between
from seapath.fusion.lever import MotionConfig, MotionPoints, lever_terms, place
from seapath.fusion.navigator import PositionTracker
from seapath.fusion.rotation import euler_to_dcm
from seapath.fusion.types import GnssFix
from simrun import blocks, transit_processor

MODULES = (heave_delayed, heave_auto, lever, navigator)


def same(a: object, b: object) -> bool:
    return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)


def force_arrays(monkeypatch: pytest.MonkeyPatch) -> None:
    for mod in MODULES:
        monkeypatch.setattr(mod, "SMALL_BLOCK", -1)


def test_interp_matches_numpy() -> None:
    rng = np.random.default_rng(1)
    for _ in range(300):
        xp = np.cumsum(rng.uniform(1e-4, 0.02, rng.integers(2, 12)))
        fp = rng.normal(size=xp.size)
        fp[rng.random(xp.size) < 0.1] = math.nan
        for x in [*rng.uniform(xp[0], xp[-1], 8), *xp[:-1]]:
            j = int(np.searchsorted(xp, x, side="right")) - 1
            assert same(interp_between(float(x), *xp[j:j + 2].tolist(), *fp[j:j + 2].tolist()), np.interp(x, xp, fp))


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast")
def test_delayed_interpolation_matches_array(monkeypatch: pytest.MonkeyPatch) -> None:
    """The delayed heave and rate between bin centres: epoch by epoch, and all epochs at once."""
    rng = np.random.default_rng(2)
    dh = DelayedHeave(20.0)
    dh._x, dh._v, dh._k_out0 = rng.normal(size=50), rng.normal(size=50), 7
    u = np.concatenate([rng.uniform(-3.0, 53.0, 500), [1.0, 47.0, 48.0]])
    t = np.concatenate([(u + 0.5 + dh._k_out0) * dh.bin_s, [math.nan, math.inf]])
    small = [dh.at(t[i:i + 1]) for i in range(t.size)]
    force_arrays(monkeypatch)
    x, v = dh.at(t)
    assert same([a[0] for a, _ in small], x) and same([b[0] for _, b in small], v)
    assert np.isfinite(x).sum() > 400 and np.isnan(x[-2:]).all()


def old_lever_terms(roll, pitch, heading, rate_b, levers_b):  # type: ignore[no-untyped-def]
    """The einsum formulation ``lever_terms`` replaced (its definition)."""
    r_lv = euler_to_dcm(roll, pitch, np.zeros_like(roll))
    rz = euler_to_dcm(np.zeros_like(roll), np.zeros_like(roll), heading)
    disp = np.einsum("nij,pj->npi", r_lv, levers_b) - levers_b[None, :, :]
    vel_lv = np.einsum("nij,npj->npi", r_lv, np.cross(rate_b[:, None, :], levers_b[None, :, :]))
    return disp, vel_lv, np.einsum("nij,npj->npi", rz, disp + levers_b), np.einsum("nij,npj->npi", rz, vel_lv)


@pytest.mark.parametrize("n", [1, 3, 40])
@pytest.mark.parametrize("p", [1, 5])
def test_lever_terms_and_place(n: int, p: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(n * 10 + p)
    roll, pitch, heading = rng.normal(size=(3, n)) * 0.3
    roll[0] = math.nan
    rate, levers = rng.normal(size=(n, 3)) * 0.1, rng.normal(size=(p, 3)) * 20.0
    lat, lon, h = rng.uniform(-1.2, 1.2, n), rng.uniform(-3.0, 3.0, n), rng.normal(size=n) * 10.0
    small = lever_terms(roll, pitch, heading, rate, levers)
    small_place = place(lat, lon, h, small[2])
    force_arrays(monkeypatch)
    for a, b, c in zip(small, lever_terms(roll, pitch, heading, rate, levers), old_lever_terms(
            roll, pitch, heading, rate, levers)):
        assert a.shape == b.shape == (n, p, 3) and same(a, b) and same(a, c)
    assert all(same(a, b) for a, b in zip(small_place, place(lat, lon, h, small[2])))


def sea(duration_s: float, seed: int) -> dict[str, np.ndarray]:
    """200 Hz motion with waves, a turn and a short data gap (NaN)."""
    rng = np.random.default_rng(seed)
    t = 1000.0 + np.arange(int(duration_s * 200)) / 200.0
    w = 2 * math.pi / 8.0
    a = -0.8 * w * w * np.sin(w * t) + rng.normal(0, 0.01, t.size)
    a[5000:5004] = math.nan
    roll, pitch = 0.05 * np.sin(w * t), 0.02 * np.cos(0.7 * w * t)
    heading = (0.3 + 0.002 * (t - t[0])) % (2 * math.pi)
    rate = np.column_stack([0.05 * w * np.cos(w * t), -0.014 * w * np.sin(0.7 * w * t), np.full(t.size, 0.002)])
    f_n = np.column_stack([0.2 * np.sin(0.9 * w * t), 0.1 * np.cos(w * t), np.full(t.size, -9.81)])
    return dict(t=t, roll=roll, pitch=pitch, heading=heading, rate_b=rate, f_n=f_n, a_down=a)


def run_motion(blocks: list[int], d: dict[str, np.ndarray]) -> lever.MotionBlock:
    cfg = MotionConfig(auto=True, delay_s=20.0, points=(("cg", (1.0, -2.0, 3.0)), ("crane", (-30.0, 8.0, -12.0))))
    rt = RealtimeHeave(period_s=12.0)
    mp = MotionPoints(cfg, rt)
    out, i, t_prev = [], 0, None
    n = d["t"].size
    while i < n:
        j = min(n, i + blocks[len(out) % len(blocks)])
        s = slice(i, j)
        heave, rate = [], []
        for ti, ai in zip(d["t"][s].tolist(), d["a_down"][s].tolist()):
            x = rt.update(ai, ti - t_prev) if t_prev is not None and math.isfinite(ai) else (math.nan, math.nan)
            heave.append(x[0])
            rate.append(x[1])
            t_prev = ti
        k = j - i
        out.append(mp.update(d["t"][s], d["roll"][s], d["pitch"][s], d["heading"][s], d["rate_b"][s], d["f_n"][s],
                             d["a_down"][s], np.array(heave), np.array(rate), np.full(k, 1.0), np.full(k, 0.2),
                             np.full(k, 5.0), np.tile([3.0, 1.0, 0.0], (k, 1))))
        i = j
    return lever.MotionBlock.concat(out)


@pytest.mark.parametrize("blocks, duration_s", [([1], 50.0), ([7, 1, 13], 330.0), ([40, 250], 330.0)])
def test_motion_points_same_bits(blocks: list[int], duration_s: float, monkeypatch: pytest.MonkeyPatch) -> None:
    """Delayed heave, auto heave (after its first design), surge/sway, history, divergence, points: both paths."""
    d = sea(duration_s, 3)
    small = run_motion(blocks, d)
    force_arrays(monkeypatch)
    arrays = run_motion(blocks, d)
    for f in lever.MotionBlock.__dataclass_fields__:
        if f != "names":
            assert same(getattr(small, f), getattr(arrays, f)), f
    assert np.isfinite(small.delayed_heave).sum() > 1000
    assert small.heave_adaptive.any() or duration_s < 300.0


def test_surge_sway_runs_same_bits(monkeypatch: pytest.MonkeyPatch) -> None:
    """Blocks of several epochs run the surge/sway filters at once (SurgeSway.update_ne_run): the bits of one
    epoch at a time."""
    d = sea(330.0, 4)
    runs = run_motion([40, 3, 17, 1, 250], d)
    monkeypatch.setattr(lever, "SURGE_SWAY_RUN", 10**9)
    one_by_one = run_motion([40, 3, 17, 1, 250], d)
    for f in lever.MotionBlock.__dataclass_fields__:
        if f != "names":
            assert same(getattr(runs, f), getattr(one_by_one, f)), f
    assert runs.surge_sway_settled.any() and np.isfinite(runs.surge).sum() > 60000


def test_delayed_heave_irregular_epochs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Jittered epochs, gaps longer than max_gap_s and repeated times (the array path's fallback)."""
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.choice([0.005, 0.0049, 0.0, 0.07, 0.6], size=30000, p=[0.6, 0.36, 0.01, 0.02, 0.01]))
    a = rng.normal(size=t.size)
    sizes = rng.integers(1, 20, 4000)

    def run() -> list[np.ndarray]:
        dh, i, out = DelayedHeave(20.0), 0, []
        for k in sizes:
            if i >= t.size:
                break
            out.extend(dh.update(t[i:i + k], a[i:i + k]))
            out.append(dh.new_bins.copy())
            i += k
        return out

    small = run()
    force_arrays(monkeypatch)
    assert all(same(x, y) for x, y in zip(small, run()))


def test_position_tracker_same_bits(monkeypatch: pytest.MonkeyPatch) -> None:
    """GNSS, dead reckoning on the last velocity, then no position (quality 1, 6, 0)."""
    def run() -> list[navigator.NavBlock]:
        nav = PositionTracker((1.0, 2.0, -10.0), gnss_timeout_s=1.0, dr_limit_s=2.0)
        nav.add_fix(GnssFix(t=0.0, lat=1.0, lon=0.3, h=12.0, quality=1, sigma_n=0.5, sigma_e=0.4), np.eye(3))
        nav.vel_n, nav.vel_known = np.array([3.0, -1.0, 0.1]), True
        return [nav.propagate(0.4 + np.arange(k) * 0.05 + 0.5 * i, math.nan) for i, k in enumerate([1, 5, 9, 1, 3, 12])]

    small = run()
    force_arrays(monkeypatch)
    for a, b in zip(small, run()):
        for f in navigator.NavBlock.__dataclass_fields__:
            assert same(getattr(a, f), getattr(b, f)) and getattr(a, f).dtype == getattr(b, f).dtype, f
    assert {int(q) for blk in small for q in blk.quality} == {0, 1, 6}


def _processor_run(defer: bool, seconds: float) -> tuple[list, list]:
    """One-sample pushes through a Processor as the daemon makes them (settle after each)."""
    src, proc, dec, asm = transit_processor(seed=3, smoother="off", defer_motion=defer)
    sols, snaps, deferred, kf_waited = [], [], 0, 0
    for b, events in blocks(src, dec, asm, seconds):
        for i in range(b.imu.t.size):
            sol = proc.push(b.imu.slice(i, i + 1), events if i == 0 else [])
            deferred += sol.motion is None        # the rest of the block waits for finish()
            heave_before = proc.snapshot.heave
            kf_waited += proc.mru.filter_step_waiting      # the 1 Hz filter step: after the telegrams
            proc.settle()
            assert not proc.mru.filter_step_waiting
            if defer:
                assert same(proc.snapshot.heave, heave_before)   # telegrams had the final heave already
            sols.append(sol)
            snaps.append((proc.snapshot.surge, proc.snapshot.delayed_heave, dict(proc.snapshot.points)))
    # a record inside the sample's span completes the block before it is applied
    assert deferred > 0.9 * len(sols) if defer else deferred == 0
    assert (kf_waited >= seconds / 2) if defer else (kf_waited == 0), kf_waited
    return sols, snaps


def test_deferred_motion_same_bits() -> None:
    """The daemon's deferral of surge/sway, delayed heave and points (Processor.defer_motion) changes no bit."""
    from dataclasses import fields

    now, later = _processor_run(False, 40.0), _processor_run(True, 40.0)
    assert len(now[0]) == len(later[0]) > 7000
    for a, b in zip(now[0], later[0]):
        for f in ("roll", "heave", "heave_rate", "lat"):
            assert same(getattr(a, f), getattr(b, f))
        for f in fields(lever.MotionBlock):
            if f.name != "names":
                assert same(getattr(a.motion, f.name), getattr(b.motion, f.name)), f.name
    assert now[1] == later[1] or all(same(x[0], y[0]) and same(x[1], y[1]) for x, y in zip(now[1], later[1]))
    assert any(math.isfinite(x[2]["cg"]["heave"]) for x in later[1])      # the points came out
