"""The smoother's window policy: key stamps for the fixed lag, and the states held for the next update."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from seapath.fusion.smoother import GnssSmoother, _Epoch
from seapath.fusion.smoother_types import SmootherConfig
from seapath.fusion.types import GnssFix
from seapath.fusion.smoother_window import WindowPolicy


def _held_pattern(policy: WindowPolicy, times: list[float], fix_sigma_m: float = 0.5) -> list[bool]:
    """hold() along states at ``times``, counting the states waiting as the smoother does."""
    out, waiting = [], 0
    for prev, t in zip(times[:-1], times[1:]):
        held = policy.hold(t, t - prev, waiting + 1, fix_sigma_m)
        out.append(held)
        waiting = waiting + 1 if held else 0
    return out


def test_at_5_hz_a_seconds_first_state_goes_alone_and_the_next_four_together():
    times = [10.0 + 0.2 * k for k in range(16)]                        # 10.0 .. 13.0
    pattern = _held_pattern(WindowPolicy(SmootherConfig()), times)
    # states 10.2 .. 13.0: .2 .4 .6 held, .8 updates them, .0 alone
    assert pattern == [True, True, True, False, False] * 3


def test_an_update_never_takes_states_of_two_slots_whatever_the_jitter():
    """A state is made at the last IMU sample at or before its epoch: up to a sample early.
    An update with a new slot's first state beside others was the slow kind (3-5 ms)."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        times = [10.0 + 0.2 * k - 0.005 * rng.integers(0, 2) for k in range(51)]   # 200 Hz samples
        pattern = _held_pattern(WindowPolicy(SmootherConfig()), times)
        batch: list[float] = []
        for t, held in zip(times[1:], pattern):
            batch.append(t)
            if not held:
                assert len(batch) <= 4 and len({np.floor(x) for x in batch}) == 1, batch
                batch = []


def test_nothing_is_held_after_coasting_or_without_grouping():
    cfg = SmootherConfig()
    policy = WindowPolicy(cfg)
    policy.last_coast_t = 100.0
    times = [100.0 + 0.2 * k for k in range(int(cfg.hold_after_coast_s / 0.2) + 1)]
    assert not any(_held_pattern(policy, times))
    assert any(_held_pattern(policy, [t + cfg.hold_after_coast_s for t in times]))
    ungrouped = WindowPolicy(replace(cfg, marginalize_every_s=0.0))
    assert not any(_held_pattern(ungrouped, [10.0 + 0.2 * k for k in range(20)]))


def test_stamps_are_whole_seconds_that_never_decrease_except_around_an_outage():
    cfg = SmootherConfig()
    policy = WindowPolicy(cfg)
    stamps = [policy.stamp(10.0 + 0.2 * k) for k in range(20)]
    assert stamps == sorted(stamps) and all(s == int(s) for s in stamps)
    policy.last_coast_t = 20.0
    assert policy.stamp(20.2) == 20.2                                  # outage states in the window: exact
    assert policy.stamp(20.0 + cfg.lag_s + 2.0 * cfg.marginalize_every_s + 0.2) == 27.0


def test_states_with_an_rtk_fix_are_updated_at_once():
    """The output is anchored at each update: with centimetre fixes every update counts."""
    times = [10.0 + 0.2 * k for k in range(16)]
    policy = WindowPolicy(SmootherConfig())
    assert not any(_held_pattern(policy, times, fix_sigma_m=0.014))
    assert any(_held_pattern(policy, times, fix_sigma_m=math.inf))         # velocity-only epochs
    sm = GnssSmoother(SmootherConfig())
    nan = math.nan
    assert sm._fix_sigma_h(_Epoch(1.0, GnssFix(1.0, 0.1, 0.2, 3.0, 0.01, 0.01, 0.02, quality=4))) < 0.1
    assert sm._fix_sigma_h(_Epoch(1.0, GnssFix(1.0, 0.1, 0.2, 3.0, nan, nan, nan, quality=4))) == 0.0
    assert sm._fix_sigma_h(_Epoch(1.0, GnssFix(1.0, 0.1, 0.2, 3.0, nan, nan, nan, quality=2))) == math.inf
    assert sm._fix_sigma_h(_Epoch(1.0)) == math.inf
