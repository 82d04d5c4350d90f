"""Delayed heave: zero-phase design, delay and time-stamp semantics, gaps, divergence alarm.

Signals are exact: the heave ``x(t)`` is a sum of sinusoids and each IMU sample
carries the *interval mean* of ``x''`` over ``(t - dt, t]`` (what the MRU gives),
``(x'(t) - x'(t - dt)) / dt``. Default delayed filter (delay 150 s, cut-off 40 s)
from :func:`frequency_response`:

    wave period [s]    2      4      9      20     25     27     30     40
    |x_hat / x - 1|    0      0      0.0 %  0.09 % 0.6 %  0.6 %  3.4 %  50 %
    phase              0 (the taps are symmetric about the epoch)
"""
import math

import numpy as np
import pytest

from seapath.fusion.heave import RealtimeHeave
from seapath.fusion.heave_delayed import (DIVERGENCE_CLEAR, DelayedHeave, DivergenceMonitor, design_fir,
                                          frequency_response)

FS = 200.0
G0 = 9.80665


def _signal(t: np.ndarray, comps: list[tuple[float, float, float]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heave, heave rate and interval-mean acceleration of ``sum A sin(w t + p)`` for ``comps`` = (A, T, p)."""
    dt = 1.0 / FS
    x, v, a = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
    for amp, period, ph in comps:
        w = 2.0 * math.pi / period
        x += amp * np.sin(w * t + ph)
        v += amp * w * np.cos(w * t + ph)
        a += amp * w * (np.cos(w * t + ph) - np.cos(w * (t - dt) + ph)) / dt
    return x, v, a


def _run(dh: DelayedHeave, t: np.ndarray, a: np.ndarray, block: int = 200):
    parts = [dh.update(t[i:i + block], a[i:i + block]) for i in range(0, t.size, block)]
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(3))


def _sea(hs: float, tp: float, seed: int, n: int = 40) -> list[tuple[float, float, float]]:
    """Pierson-Moskowitz components in [0.6, 3] omega_p scaled to ``hs``."""
    rng = np.random.default_rng(seed)
    wp = 2 * math.pi / tp
    w = np.linspace(0.6 * wp, 3.0 * wp, n) + rng.uniform(-0.01, 0.01, n) * wp
    s = 5 / 16 * hs**2 * wp**4 * w**-5 * np.exp(-1.25 * (wp / w) ** 4)
    amp = np.sqrt(2 * s * (w[1] - w[0]))
    amp *= hs / (4 * np.sqrt(np.sum(amp**2) / 2))
    return [(float(a), float(2 * math.pi / wi), float(p)) for a, wi, p in zip(amp, w, rng.uniform(0, 2 * math.pi, n))]


@pytest.mark.parametrize("period, max_err", [(2, 1e-4), (4, 1e-4), (9, 2e-4), (20, 2e-3), (25, 0.01), (27, 0.01)])
def test_passband_is_within_1_percent_with_zero_phase(period, max_err):
    g = frequency_response(period)
    assert abs(g - 1.0) <= max_err
    assert abs(g.imag) < 1e-9                           # symmetric taps: no phase at all


def test_stopband_halves_at_the_cutoff_and_rejects_long_periods():
    assert abs(frequency_response(40.0) - 0.5) < 0.02     # W(T_lo) = 1/2
    assert abs(frequency_response(80.0)) < 1e-3
    assert abs(frequency_response(300.0)) < 1e-5


def test_taps_reject_bias_and_linear_and_quadratic_drift():
    h_x, h_v = design_fir(150.0)
    j = np.arange(h_x.size) - (h_x.size - 1) // 2
    assert abs(h_x.sum()) < 1e-9 and abs(np.sum(j**2 * h_x)) < 1e-6 * np.sum(j**2 * np.abs(h_x))
    assert np.allclose(h_x, h_x[::-1]) and np.allclose(h_v, -h_v[::-1])
    t = np.arange(1, int(700 * FS)) / FS
    a = 0.3e-3 * G0 + 1e-6 * t + 1e-9 * t**2               # 0.3 mg bias drifting linearly and quadratically
    _, x, v = _run(DelayedHeave(150.0), t, a)
    ok = np.isfinite(x)
    assert ok.sum() > 300 * FS
    assert np.max(np.abs(x[ok])) < 2e-4 and np.max(np.abs(v[ok])) < 1e-4


def test_output_refers_to_t_minus_delay_and_starts_after_two_delays():
    t = np.arange(1, int(600 * FS)) / FS + 0.0037        # not on the bin grid
    x, v, a = _signal(t, [(1.0, 9.0, 0.3)])
    t_del, x_hat, v_hat = _run(DelayedHeave(150.0), t, a)
    assert np.array_equal(t_del, t - 150.0)
    ok = np.isfinite(x_hat)
    first = t[ok][0]
    assert 299.5 <= first - t[0] <= 300.5                  # the window around t - delay must be full
    assert np.all(ok[t >= first])
    x_true, v_true, _ = _signal(t_del[ok], [(1.0, 9.0, 0.3)])
    assert np.max(np.abs(x_hat[ok] - x_true)) < 5e-4     # phase 0: the epoch is t - delay exactly
    assert np.max(np.abs(v_hat[ok] - v_true)) < 5e-4


def test_no_output_depends_on_data_after_its_row():
    t = np.arange(1, int(500 * FS)) / FS
    _, _, a = _signal(t, [(1.0, 7.0, 0.0)])
    b = a.copy()
    cut = int(420 * FS)
    b[cut:] += 5.0                                       # very different data after row ``cut``
    _, xa, _ = _run(DelayedHeave(150.0), t, a)
    _, xb, _ = _run(DelayedHeave(150.0), t, b)
    assert np.array_equal(xa[:cut], xb[:cut], equal_nan=True)
    assert not np.allclose(xa[cut + 400:], xb[cut + 400:])


def test_block_size_does_not_matter():
    t = np.arange(1, int(400 * FS)) / FS
    _, _, a = _signal(t, [(0.7, 6.0, 1.0), (0.3, 14.0, 2.0)])
    ref = _run(DelayedHeave(120.0), t, a, 1000)[1]
    for block in (7, 37):
        assert np.allclose(_run(DelayedHeave(120.0), t, a, block)[1], ref, atol=1e-12, equal_nan=True)


def test_random_sea_with_mems_errors_delayed_beats_realtime():
    """0.3 mg bias, 85 ug/sqrt(Hz) noise (the simulator's MEMS grade): delayed <= 2 cm / 2 %, real time worse."""
    rng = np.random.default_rng(4)
    t = np.arange(1, int(1100 * FS)) / FS
    comps = _sea(1.5, 9.0, seed=2)
    x, _, a = _signal(t, comps)
    a_meas = a + 0.3e-3 * G0 + rng.normal(0.0, 0.05 / 60.0 * math.sqrt(FS), t.size)
    t_del, x_del, _ = _run(DelayedHeave(150.0), t, a_meas)
    ok = np.isfinite(x_del)
    x_true = _signal(t_del[ok], comps)[0]
    err_delayed = math.sqrt(np.mean((x_del[ok] - x_true) ** 2))
    rt = RealtimeHeave(period_s=18.0)
    x_rt = np.array([rt.update(ai, 1.0 / FS)[0] for ai in a_meas.tolist()])
    late = t > 400.0
    err_rt = math.sqrt(np.mean((x_rt[late] - x[late]) ** 2))
    rms = math.sqrt(np.mean(x**2))
    assert err_delayed <= max(0.02, 0.02 * rms)
    assert err_delayed < 0.2 * err_rt


def test_a_few_bad_samples_are_bridged():
    """A bin more than half covered keeps its mean over the covered time: 25 ms of NaN costs nothing."""
    t = np.arange(1, int(700 * FS)) / FS
    x, _, a = _signal(t, [(1.0, 8.0, 0.0)])
    a[int(400 * FS):int(400 * FS) + 5] = np.nan
    t_del, x_hat, _ = _run(DelayedHeave(150.0), t, a)
    ok = np.isfinite(x_hat)
    assert np.all(ok[t > 301.0])
    assert np.max(np.abs(x_hat[ok] - _signal(t_del[ok], [(1.0, 8.0, 0.0)])[0])) < 2e-3


def test_nan_and_gap_give_unknown_then_recover():
    t = np.arange(1, int(1000 * FS)) / FS
    _, _, a = _signal(t, [(1.0, 8.0, 0.0)])
    a[int(400 * FS):int(400 * FS) + 100] = np.nan          # 0.5 s of bad samples at 400 s
    t_del, x_hat, _ = _run(DelayedHeave(150.0), t, a)
    near = np.abs(t_del - 400.25) < 149.0                  # epochs whose window holds the empty bins
    far = (np.abs(t_del - 400.25) > 151.0) & (t_del > 151.0)
    assert np.all(np.isnan(x_hat[near]))
    assert np.all(np.isfinite(x_hat[far]))


def test_long_outage_starts_over():
    dh = DelayedHeave(100.0)
    t1 = np.arange(1, int(300 * FS)) / FS
    _run(dh, t1, _signal(t1, [(1.0, 8.0, 0.0)])[2])
    t2 = t1 + 10_000.0
    _, x, _ = _run(dh, t2, _signal(t2, [(1.0, 8.0, 0.0)])[2])
    ok = np.isfinite(x)
    assert 199.5 <= t2[ok][0] - t2[0] <= 200.5


def test_bad_parameters_raise():
    with pytest.raises(ValueError):
        DelayedHeave(5.0)
    with pytest.raises(ValueError):
        DelayedHeave(150.0, bin_s=1.0)
    with pytest.raises(ValueError):
        DivergenceMonitor(0.0)


def test_divergence_alarm_fires_on_an_injected_fault_and_clears():
    t = np.arange(0.0, 600.0, 0.05)
    delayed = 0.5 * np.sin(2 * math.pi * t / 9.0)
    rt = delayed + 0.02 * np.sin(2 * math.pi * t / 60.0)  # normal disagreement: 1.4 cm RMS
    fault = (t >= 200.0) & (t < 260.0)
    rt[fault] += 0.6                                      # a 0.6 m offset for 60 s
    rt[(t > 400.0) & (t < 410.0)] = np.nan               # not settled: not compared
    mon = DivergenceMonitor(0.25)
    rms, alarm = mon.update(t, rt, delayed)
    assert not alarm[t < 200.0].any()
    on = t[alarm][0]
    assert 200.0 < on < 215.0                            # RMS over 60 s passes 0.25 m within seconds
    assert alarm[(t > 215.0) & (t < 260.0)].all()
    off = t[(t > 260.0) & ~alarm][0]
    assert rms[t == off][0] < DIVERGENCE_CLEAR * 0.25
    assert not alarm[t > off + 1.0].any()
    assert np.all(np.isfinite(rms[t > 10.0]))
