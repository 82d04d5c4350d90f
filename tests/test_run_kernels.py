"""The run kernels of the replay's blocks give the bits of the one-sample calls they replace.

:meth:`RealtimeHeave.update_run` and :meth:`SurgeSway.update_ne_run` keep the
filter state in locals over a run of samples; the daemon calls :meth:`update`
and :meth:`update_ne` one sample at a time. Both must leave the same outputs,
the same flags and the same state, through skipped samples, gaps, disturbances,
ticks, restarts and manoeuvres.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from seapath.fusion.heave import RealtimeHeave
from seapath.fusion.lever import SurgeSway


def faulty_input(n: int, seed: int) -> tuple[list[float], list[float]]:
    """200 Hz waves: faults in the first quarter (skipped samples, gaps past ``max_gap_s``, 2 g spikes), then
    clean data that settles, then 9 m/s^2 for 6 s (the heave runs away past ``HEAVE_LIMIT_M``)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 200.0
    a = -0.8 * (2 * math.pi / 8.0) ** 2 * np.sin(2 * math.pi * t / 8.0) + rng.normal(0.0, 0.02, n)
    dt = np.full(n, 0.005)
    faulty = np.arange(n) < n // 4
    a[faulty & (rng.random(n) < 0.004)] = math.nan
    a[5000:5030] = math.nan                                   # 0.15 s carried: the output is NaN, then a restart
    dt[faulty & (rng.random(n) < 0.001)] = 0.2                # gaps: restart
    a[faulty & (rng.random(n) < 0.001)] = 20.0                # beyond accel_limit_mps2: settle again
    a[n - 4000:n - 2800] = 9.0
    return a.tolist(), dt.tolist()


def state(f: RealtimeHeave) -> tuple:
    return (f._z, f._k, f._a_prev, f._pending_s, f._run_s, f._next_tick, f._settled, f._out, f.skipped,
            f._corner_s, f._period_s, f._m0, f._m2, f._mm2, f._y, f._lp, f._lp_rate, f._stat_s)


@pytest.mark.parametrize("auto", [False, True])
def test_heave_run_is_update_sample_by_sample(auto: bool) -> None:
    a, dt = faulty_input(80000, 3)
    rng = np.random.default_rng(4)
    again = ((rng.random(len(a)) < 0.01) & (np.arange(len(a)) < 20000)).tolist()
    read = (rng.random(len(a)) < 0.7).tolist()
    one, run = RealtimeHeave(period_s=5.0, auto=auto), RealtimeHeave(period_s=5.0, auto=auto)
    expected = []
    for ai, di, rs, rd in zip(a, dt, again, read):
        x, v = one.update(ai, di)
        if rs:
            one.restart()
        expected.append((x, v, rd and one.settled))
    got, i = [], 0
    for k in rng.integers(1, 300, 1000).tolist():
        got.extend(zip(*run.update_run(a[i:i + k], dt[i:i + k], again[i:i + k], read[i:i + k])))
        i += k
    assert i >= len(a)
    assert np.array_equal(np.array(got, dtype=float), np.array(expected, dtype=float), equal_nan=True)
    assert repr(state(run)) == repr(state(one))
    assert run.skipped > 30 and any(s for _, _, s in got) and any(math.isnan(x) for x, _, _ in got)
    assert max(abs(x) for x, _, _ in got if math.isfinite(x)) > 40.0


def test_surge_sway_run_is_update_ne_sample_by_sample() -> None:
    a_n, dt = faulty_input(80000, 5)
    a_e = (0.3 * np.cos(np.arange(80000) / 300.0)).tolist()
    yaw = np.full(80000, 1e-4)
    yaw[10000:14000] = yaw[70000:71000] = 0.02                # turns: manoeuvres
    one, run = SurgeSway(period_s=5.0), SurgeSway(period_s=5.0)
    expected = []
    for sample in zip(a_n, a_e, yaw.tolist(), dt):
        expected.append((*one.update_ne(*sample), one.settled, one.manoeuvring))
    got, i = [], 0
    for k in np.random.default_rng(6).integers(4, 200, 1000).tolist():
        got.extend(zip(*run.update_ne_run(a_n[i:i + k], a_e[i:i + k], yaw[i:i + k].tolist(), dt[i:i + k])))
        i += k
    assert np.array_equal(np.array(got, dtype=float), np.array(expected, dtype=float), equal_nan=True)
    assert repr((state(run._n), state(run._e), run._yaw_lp, run._acc_lp, run.manoeuvring)) == \
        repr((state(one._n), state(one._e), one._yaw_lp, one._acc_lp, one.manoeuvring))
    assert any(m for *_, m in got) and any(s for *_, s, _ in got)
