"""The replay's faster MRU block path and position tracker give the bits of the plain code they replace.

``Mru._run`` writes the plain path of ``Mru._step`` out on floats for blocks of any size (the
daemon's one-sample blocks too); the navigation-frame rate, the gravity and the feedback DCM
are computed on floats; the position tracker takes the acceleration increments of a block at
once. Each is run here against the code it stands for, on the same inputs, and must give the
same bits, NaN where NaN.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from seapath.fusion import earth, nav_increments, navigator
from seapath.fusion.mru import Mru, MruConfig
from seapath.fusion.navigator import PositionTracker
from seapath.fusion.rotation import quat_to_dcm, quat_to_dcm_point
from seapath.fusion.types import GnssFix


def same(a: object, b: object) -> bool:
    return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)


def test_nav_rates_are_the_earth_functions_bit_for_bit() -> None:
    rng = np.random.default_rng(4)
    mru = Mru(MruConfig())
    for k in range(3000):
        lat = float(rng.uniform(-1.5, 1.5))
        h = float(rng.uniform(-100.0, 3000.0))
        v = None if k % 4 == 0 else tuple(float(x) for x in 20.0 * rng.standard_normal(3))
        mru._lat, mru._h, mru._vel_n = lat, h, v
        w = earth.earth_rate_n(lat)
        if v is not None:
            w = w + earth.transport_rate_n(lat, h, np.array(v))
        assert mru._nav_rates() == tuple(float(x) for x in w)
    mru._lat = math.nan
    assert mru._nav_rates() == (0.0, 0.0, 0.0)


def test_quat_to_dcm_point_is_quat_to_dcm_bit_for_bit() -> None:
    rng = np.random.default_rng(6)
    for _ in range(2000):
        q = rng.standard_normal(4)
        q = tuple(float(x) for x in q / np.linalg.norm(q))
        assert np.array_equal(quat_to_dcm_point(q), quat_to_dcm(q))  # type: ignore[arg-type]


def mru_outputs(sizes: list[int], plain_path: bool = True, overflow: bool = True) -> list[np.ndarray]:
    """An MRU through levelling, filter steps inside blocks and at their ends, aiding, smoother
    feedback, a gap, a sample back in time, a non-finite one and (``overflow``) one whose sum
    overflows, which poisons the rest."""
    cfg = MruConfig(latitude_rad=math.radians(60.0), lever_imu_to_cg_b=(1.0, 0.5, 2.0), kf_interval_s=0.5,
                    level_time_s=2.0)
    mru = Mru(cfg)
    if not plain_path:
        mru._run = lambda *args: args[-2]                  # type: ignore[method-assign]  # sample by sample only
    rng = np.random.default_rng(8)
    n = 3000
    t = 1000.0 + 0.005 * np.arange(n)
    t[1200:] += 0.7                                        # a gap
    t[2000] = t[1999] - 0.001                              # back in time
    dth = 0.002 * rng.standard_normal((n, 3)) + np.array([0.0, 0.0, 1e-4])
    dv = 0.005 * rng.standard_normal((n, 3)) + np.array([0.0, 0.0, -9.81 * 0.005])
    dth[2400, 1] = math.nan
    if overflow:
        dv[2600] = (1e308, 1e308, -1e308)                  # finite, but their sum is not (poisons the rest)
    out: list[np.ndarray] = []
    i0, k = 0, 0
    while i0 < n:
        i1 = min(n, i0 + sizes[k % len(sizes)])
        b = mru.add_imu_block(t[i0:i1], dth[i0:i1], dv[i0:i1])
        if k % 3 == 0:
            mru.finish_step()
        if k % 7 == 0:
            mru.set_velocity((5.0 + 0.01 * k, 1.0, 0.0))
            mru.set_position(math.radians(60.0) + 1e-6 * k, 10.0)
        if i0 <= 1500 < i1:
            mru.apply_external_attitude(np.array([1e-3, -2e-3, 5e-3]), np.eye(3) * 1e-6, np.array([1e-5, 0, 0]),
                                        np.array([1e-3, 0.0, 0.0]), float(t[i1 - 1]))
        out += [b.roll, b.pitch, b.heading, b.rate_b, b.f_n, b.a_down, np.array([s == "NOMINAL" for s in b.status])]
        i0, k = i1, k + 1
    mru.finish_step()
    out += [np.array(mru.q), np.array(mru.bias_b), mru.kf.P.copy(), np.array(list(mru.counters.values()))]
    return out


def flat(outputs: list[np.ndarray]) -> list[np.ndarray]:
    """Per kind (roll, pitch, ... NOMINAL), all blocks joined; then the final state."""
    blocks, state = outputs[:-4], outputs[-4:]
    return [np.concatenate(blocks[j::7]) for j in range(7)] + state


@pytest.mark.filterwarnings("ignore::RuntimeWarning")        # the state after the overflowing sample
@pytest.mark.parametrize("sizes", [[1], [37], [1, 2, 40, 7, 100]])
def test_mru_block_sizes_give_the_bits_of_sample_by_sample(sizes: list[int]) -> None:
    """Blocks of one sample (the daemon), of 37, and mixed: the plain path against :meth:`Mru._step` alone."""
    fast, slow = flat(mru_outputs(sizes)), flat(mru_outputs(sizes, plain_path=False))
    assert len(fast) == len(slow)
    for a, b in zip(fast, slow):
        assert a.shape == b.shape and same(a, b)
    f_n = fast[4]
    assert np.isfinite(f_n[2599]).all() and not np.isfinite(f_n[2600]).all()     # the overflowing sample was run


def _tracker_run(sizes: list[int]) -> list[navigator.NavBlock]:
    """Smoother estimates (with the increments since their epoch, and beyond the horizon),
    a fix, and a restart of the increments by a non-finite sample."""
    rng = np.random.default_rng(12)
    nav = PositionTracker((1.0, 2.0, -10.0), gnss_timeout_s=3.0)
    out = []
    t0, i0, k = 50.0, 0, 0
    n = 2400
    t = t0 + 0.005 * np.arange(n)
    f_n = rng.standard_normal((n, 3)) + np.array([0.0, 0.0, -9.8])
    a_down = f_n[:, 2] + 9.8
    f_n[1700, 0] = math.nan                                # the sums restart
    while i0 < n:
        i1 = min(n, i0 + sizes[k % len(sizes)])
        nav.add_acceleration(t[i0:i1], f_n[i0:i1], a_down[i0:i1])
        if k % 5 == 2 and not 900 <= i0 < 1800:           # an estimate for an epoch of the last block
            te = float(t[max(i0 - 3, 0)])
            nav.set_state(te, 1.0 + 1e-7 * k, 0.3, 12.0 + 0.01 * k, np.array([3.0, -1.0, 0.1 * k]), 0.5)
        if k == 3:
            nav.add_fix(GnssFix(t=float(t[i0]), lat=1.0, lon=0.3, h=12.0, quality=4, sigma_n=0.02,
                                          sigma_e=0.03), np.eye(3))
        out.append(nav.propagate(t[i0:i1], 0.2))
        i0, k = i1, k + 1
    return out


@pytest.mark.parametrize("sizes", [[40], [1, 40, 9, 50, 33, 2]])
def test_position_tracker_block_increments_same_bits(sizes: list[int], monkeypatch: pytest.MonkeyPatch) -> None:
    """The arrays path with the block's sums at once, against the per-epoch path and the float sums."""
    with monkeypatch.context() as m:
        m.setattr(navigator, "SMALL_BLOCK", 10**9)           # every block epoch by epoch
        m.setattr(nav_increments, "BLOCK_MIN_SAMPLES", 10**9)
        ref_small = _tracker_run(sizes)
    with monkeypatch.context() as m:
        m.setattr(navigator, "SMALL_BLOCK", -1)              # every block on arrays
        arrays = _tracker_run(sizes)
    default = _tracker_run(sizes)
    for run in (arrays, default):
        for a, b in zip(ref_small, run):
            for f in navigator.NavBlock.__dataclass_fields__:
                x, y = getattr(a, f), getattr(b, f)
                assert same(x, y) and x.dtype == y.dtype, f
    quality = {int(q) for blk in default for q in blk.quality}
    assert 4 in quality
