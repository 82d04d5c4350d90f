"""Auto mode: sea spectrum from the delayed heave, best complementary period, adaptive causal heave.

Exact synthetic seas (interval-mean accelerations, see ``test_heave_delayed``)
plus the simulator's MEMS accelerometer errors: 0.3 mg bias, 0.05 mg bias
instability (Gauss-Markov, 300 s) and 85 ug/sqrt(Hz) white noise. The adaptive
filter must hold the 5 cm / 5 % real-time specification where the fixed
complementary filter cannot (a long sea: its inversion zone amplifies the bias
drift).
"""
import math

import numpy as np
import pytest

from seapath.fusion.heave import RealtimeHeave
from seapath.fusion.heave_auto import AUTO_SEGMENT_S, AutoHeave, wiener_taps
from seapath.fusion.heave_delayed import DelayedHeave

from test_heave_delayed import FS, G0, _sea, _signal

VRW = 0.05 / 60.0
ACCEL_PSD = 2.0 * VRW**2


def _mems(a: np.ndarray, seed: int) -> np.ndarray:
    """Bias, Gauss-Markov bias instability and white noise of the simulator's MEMS grade."""
    rng = np.random.default_rng(seed)
    n, dt, tau, sigma = a.size, 1.0 / FS, 300.0, 0.05e-3 * G0
    phi = math.exp(-dt / tau)
    drive = rng.normal(0.0, sigma * math.sqrt(1 - phi * phi), n)
    gm = np.empty(n)
    b = rng.normal(0.0, sigma)
    for i, d in enumerate(drive.tolist()):
        b = phi * b + d
        gm[i] = b
    return a + 0.3e-3 * G0 + gm + rng.normal(0.0, VRW * math.sqrt(FS), n)


def _complementary(a: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    rt = RealtimeHeave(period_s=period_s)
    out = np.array([rt.update(ai, 1.0 / FS) for ai in a.tolist()])
    return out[:, 0], out[:, 1]


def _adaptive(t: np.ndarray, a: np.ndarray, fb_x: np.ndarray, fb_v: np.ndarray):
    dh, auto = DelayedHeave(150.0), AutoHeave(0.9, ACCEL_PSD)
    xs, vs, flags, periods = [], [], [], []
    for i in range(0, t.size, 200):
        sl = slice(i, i + 200)
        dh.update(t[sl], a[sl])
        auto.add_delayed(dh.new_outputs, dh.new_outputs_k0, dh.m)
        x, v, ok = auto.update(t[sl], a[sl], dh.new_bins, dh.new_bins_k0, fb_x[sl], fb_v[sl])
        xs.append(x), vs.append(v), flags.append(ok), periods.append(np.full(x.size, auto.period_s))
    return np.concatenate(xs), np.concatenate(vs), np.concatenate(flags), np.concatenate(periods), auto


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x)))


@pytest.fixture(scope="module")
def long_sea():
    t = np.arange(1, int(1300 * FS)) / FS
    comps = _sea(3.0, 14.0, seed=5)
    x, v, a = _signal(t, comps)
    a_meas = _mems(a, seed=6)
    fb_x, fb_v = _complementary(a_meas, 18.0)
    return t, x, v, a_meas, fb_x, fb_v


def test_taps_are_causal_and_reject_a_bias():
    f = np.fft.rfftfreq(512, 0.5)[1:]
    psd = np.exp(-0.5 * ((f - 0.1) / 0.02) ** 2)
    h_x, h_v = wiener_taps(f, psd, ACCEL_PSD, 0.1)
    assert h_x.size == h_v.size == 3000
    assert abs(h_x.sum()) < 1e-9 and abs(h_v.sum()) < 1e-9
    w = 2 * math.pi * 0.1                                  # the peak is passed with little error
    j = np.arange(h_x.size)
    b = -w**2 * np.sinc(w * 0.1 / (2 * math.pi)) * np.exp(-0.5j * w * 0.1)
    assert abs(np.sum(h_x * np.exp(-1j * w * j * 0.1)) * b - 1.0) < 0.05


def test_adaptive_holds_5_cm_in_a_long_sea_where_the_complementary_filter_cannot(long_sea):
    t, x, v, a, fb_x, fb_v = long_sea
    x_hat, v_hat, ok, periods, auto = _adaptive(t, a, fb_x, fb_v)
    first = t[ok][0]
    assert 2 * 150.0 + AUTO_SEGMENT_S - 1.0 < first < 2 * 150.0 + AUTO_SEGMENT_S + 30.0
    late = t > first + 60.0
    spec = max(0.05, 0.05 * _rms(x[late]))
    err = _rms(x_hat[late] - x[late])
    best_fixed = min(_rms(_complementary(a, p)[0][late] - x[late]) for p in (12.0, 14.0, 18.0))
    assert err <= spec and err < 0.6 * best_fixed
    assert _rms(v_hat[late] - v[late]) < 0.03
    assert 10.0 <= auto.period_s <= 20.0 and auto.predicted_error_m > 0.0


def test_switch_to_adaptive_is_smooth(long_sea):
    t, x, v, a, fb_x, fb_v = long_sea
    x_hat, _, ok, _, _ = _adaptive(t, a, fb_x, fb_v)
    i = int(np.argmax(ok))
    window = slice(i - 200, i + int(30 * FS))
    steps = np.abs(np.diff(x_hat[window]))
    assert steps.max() < np.abs(np.diff(x[window])).max() + 2e-3


def test_complementary_period_follows_the_sea():
    t = np.arange(1, int(800 * FS)) / FS
    periods = {}
    for tp in (5.0, 14.0):
        _, _, a = _signal(t, _sea(1.0, tp, seed=8))
        a = _mems(a, seed=9)
        fb = _complementary(a, 18.0)
        periods[tp] = _adaptive(t, a, *fb)[4].period_s
    assert periods[5.0] < 8.0 < periods[14.0]


def test_restart_forgets_the_sea_and_skips_the_contaminated_delayed_data(long_sea):
    t, x, v, a, fb_x, fb_v = long_sea
    n = int(700 * FS)
    _, _, ok, _, auto = _adaptive(t[:n], a[:n], fb_x[:n], fb_v[:n])
    assert ok[-1] and auto.active
    k = int(t[n] / 0.1)
    auto.restart(k, 1497)
    assert not auto.active and auto.spectrum() is None
    auto.add_delayed(np.zeros(2000), k - 500, 1497)        # values of bins up to k + 1497: all skipped
    assert auto.spectrum() is None
    auto.add_delayed(np.zeros(3000), k + 1500, 1497)
    assert auto.spectrum() is not None                   # later bins are used again
    x2, _, ok2 = auto.update(t[n:n + 400], a[n:n + 400], np.zeros(0), 0, fb_x[n:n + 400], fb_v[n:n + 400])
    after = np.floor(t[n:n + 400] / 0.1) - 1 >= k            # epochs whose last complete bin is >= k
    assert after.sum() > 300 and not ok2[after].any() and np.array_equal(x2[after], fb_x[n:n + 400][after])


def test_block_size_does_not_change_the_adaptive_heave(long_sea):
    """The daemon (50 ms blocks) and a replay (any blocks) must agree: designs apply from data-defined bins."""
    t, x, v, a, fb_x, fb_v = long_sea
    n = int(720 * FS)

    def run(block: int) -> np.ndarray:
        dh, auto = DelayedHeave(150.0), AutoHeave(0.9, ACCEL_PSD)
        out = []
        for i in range(0, n, block):
            sl = slice(i, min(i + block, n))
            dh.update(t[sl], a[sl])
            auto.add_delayed(dh.new_outputs, dh.new_outputs_k0, dh.m)
            out.append(auto.update(t[sl], a[sl], dh.new_bins, dh.new_bins_k0, fb_x[sl], fb_v[sl])[0])
        return np.concatenate(out)

    ref = run(200)                                         # equal but for the summation order of the FIR
    assert np.isfinite(ref[-1]) and np.allclose(run(10), ref, rtol=0.0, atol=1e-12, equal_nan=True)
    assert np.allclose(run(1733), ref, rtol=0.0, atol=1e-12, equal_nan=True)


def test_bad_parameters_raise():
    with pytest.raises(ValueError):
        AutoHeave(0.9, 0.0)
