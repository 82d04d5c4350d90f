"""Real-time heave: design pins, simulation against truth, bad input, cost.

Signals are built here from exact sinusoids (heave ``x``, + down, and its
acceleration ``a_d = x''``), so truth is known exactly. Default filter
(heave period 25 s, damping 0.9, corner T_c = 96.8 s) from
:func:`frequency_response` -- the numbers pinned in ``test_frequency_response_table``:

    wave period [s]   gain      phase [deg]   |G - 1| (RMS error / RMS heave)
     4               0.99996   -0.0004        0.004 %
     8               0.99946   -0.013         0.06 %
    12               0.99762   -0.097         0.29 %
    20               0.98903   -1.06          2.1 %
    25               0.98667   -2.78          5.0 %  (the heave period, by definition)
"""
import cmath
import math
import time

import numpy as np
import pytest

from seapath.fusion import heave as hv
from seapath.fusion.heave import RealtimeHeave, frequency_response

G0 = 9.80665
BIAS_03MG = 0.3e-3 * G0


def _run(filt: RealtimeHeave, acc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Push ``acc`` through ``filt``; heave, heave rate and settled flag per sample."""
    n = len(acc)
    x, v, ok = np.empty(n), np.empty(n), np.zeros(n, dtype=bool)
    up = filt.update
    for i, a in enumerate(acc.tolist()):
        x[i], v[i] = up(a, dt)
        ok[i] = filt.settled
    return x, v, ok


def _sea(hs: float, tp: float, fs: float, dur: float, seed: int, n: int = 60):
    """Pierson-Moskowitz sea, ``n`` random-phase components in [0.5, 3.5] omega_p, scaled to ``hs``."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(dur * fs))) / fs
    wp = 2 * np.pi / tp
    w = np.linspace(0.5 * wp, 3.5 * wp, n)
    dw = w[1] - w[0]
    w = w + rng.uniform(-dw / 2, dw / 2, n)
    s = 5 / 16 * hs**2 * wp**4 * w**-5 * np.exp(-1.25 * (wp / w) ** 4)
    amp = np.sqrt(2 * s * dw)
    amp *= hs / (4 * np.sqrt(np.sum(amp**2) / 2))
    ph = rng.uniform(0, 2 * np.pi, n)
    arg = w[:, None] * t[None, :] + ph[:, None]
    x = (amp[:, None] * np.sin(arg)).sum(0)
    acc = -(amp[:, None] * w[:, None] ** 2 * np.sin(arg)).sum(0)
    return t, x, acc, rng


def _spec(rms_true: float) -> float:
    """5 cm or 5 % of the RMS heave, whichever is greater."""
    return max(0.05, 0.05 * rms_true)


# -- the transfer function of the docstring -------------------------------------------
def test_denominator_is_the_cube_of_the_section():
    d = hv.denominator(0.37, 0.9)
    ref = (np.poly1d([1.0, 2 * 0.9 * 0.37, 0.37**2]) ** 3).coeffs[::-1]   # d0 .. d6
    assert np.allclose(d, ref[:6], rtol=1e-13) and ref[6] == 1.0


def test_transfer_function_slopes_and_state_space_agree():
    # G ~ s^3 at low frequency (bias rejection), G - 1 ~ s^-4 at high frequency
    g1, g2 = frequency_response(2000.0), frequency_response(4000.0)
    assert math.log2(abs(g1) / abs(g2)) == pytest.approx(3.0, abs=0.01)
    e1, e2 = abs(frequency_response(5.0) - 1), abs(frequency_response(2.5) - 1)
    assert math.log2(e1 / e2) == pytest.approx(4.0, abs=0.05)
    # the realisation (A, B) has exactly this G: -omega^2 [(jw I - A)^-1 B]_x
    omega_c = 2 * math.pi / (hv.cutoff_ratio(0.9) * 25.0)
    a, b = hv._state_matrices(omega_c, 0.9)
    for period in (3.0, 25.0, 97.0, 300.0):
        w = 2 * math.pi / period
        g_ss = -w * w * np.linalg.solve(1j * w * np.eye(6) - a, b)[0]
        assert g_ss == pytest.approx(frequency_response(period), rel=1e-9)
    # and the poles are the roots of D: |lambda| = omega_c
    assert np.allclose(np.abs(np.linalg.eigvals(a)), omega_c, rtol=1e-3)


def test_heave_period_is_where_the_error_reaches_5_percent():
    for zeta in (0.7, 0.9, 1.0):
        for period in (8.0, 25.0):
            assert abs(frequency_response(period, period, zeta) - 1) == pytest.approx(0.05, abs=1e-9)
            for shorter in (0.9 * period, 0.5 * period, 0.1 * period):
                assert abs(frequency_response(shorter, period, zeta) - 1) < 0.05


@pytest.mark.parametrize("period, gain, phase_deg", [
    (4.0, 0.99996, -0.0004), (8.0, 0.99946, -0.0134), (12.0, 0.99762, -0.0970), (20.0, 0.98903, -1.060)])
def test_frequency_response_table(period, gain, phase_deg):
    g = frequency_response(period)
    assert abs(g) == pytest.approx(gain, abs=1e-5)
    assert math.degrees(cmath.phase(g)) == pytest.approx(phase_deg, abs=2e-3 + 1e-3 * abs(phase_deg))
    # the implemented recursion at 100 Hz is the design to < 1e-4
    assert abs(frequency_response(period, dt_s=0.01) - g) < 1e-4


# -- simulation against truth ---------------------------------------------------------
@pytest.mark.parametrize("period", [4.0, 8.0, 12.0, 20.0])
def test_sinusoid_default_setting_within_spec(period):
    fs, amp = 200.0, 1.0
    filt = RealtimeHeave()
    settle = filt.settling_time_s
    t = np.arange(int((settle + 210.0) * fs)) / fs
    w = 2 * np.pi / period
    x_true = amp * np.sin(w * t)                       # starts at maximum rate: worst start-up
    x, v, ok = _run(filt, -w * w * x_true, 1 / fs)
    assert not ok[t < settle - 1.0].any() and ok[t > settle + 1.0].all()
    err = x[ok] - x_true[ok]
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms <= _spec(amp / math.sqrt(2)), f"T={period}: RMS error {rms:.4f} m"
    rate_err = v[ok] - amp * w * np.cos(w * t[ok])
    assert np.sqrt(np.mean(rate_err**2)) <= _spec(amp * w / math.sqrt(2))
    # steady state: fitted gain/phase equal the stated frequency response of the recursion
    late = t > settle + 110.0
    basis = np.column_stack([np.sin(w * t[late]), np.cos(w * t[late])])
    (c_s, c_c), *_ = np.linalg.lstsq(basis, x[late], rcond=None)
    assert complex(c_s, c_c) == pytest.approx(frequency_response(period, dt_s=1 / fs), abs=2e-4)


@pytest.mark.parametrize("auto, period_s", [(True, 25.0), (False, 12.0)])
def test_random_sea_with_bias_and_noise_within_spec(auto, period_s):
    fs = 200.0
    t, x_true, acc, rng = _sea(2.0, 9.0, fs, 900.0, seed=7)
    acc_meas = acc + BIAS_03MG + rng.normal(0.0, 0.01, len(t))
    filt = RealtimeHeave(period_s=period_s, auto=auto)
    x, _, ok = _run(filt, acc_meas, 1 / fs)
    assert ok[-1] and ok.sum() > 0.5 * len(t)
    rms_true = float(np.std(x_true[ok]))
    assert rms_true == pytest.approx(0.5, rel=0.1)      # Hs = 4 sigma = 2 m
    rms = float(np.sqrt(np.mean((x[ok] - x_true[ok]) ** 2)))
    assert rms <= _spec(rms_true), f"RMS error {rms:.4f} m, auto period {filt.period_s:.1f} s"
    if auto:
        assert 10.0 < filt.period_s < 14.0             # 1.5 T_-2, T_-2 = 0.89 Tp


def test_constant_bias_gives_bounded_heave_that_decays_to_zero():
    fs = 100.0
    filt = RealtimeHeave()
    t = np.arange(int(900 * fs)) / fs
    x, v, ok = _run(filt, np.full(len(t), BIAS_03MG), 1 / fs)
    assert np.abs(x).max() < 0.05                      # pure double integration: 4 km after 900 s
    assert np.abs(x[ok]).max() < 1e-3
    assert abs(x[-1]) < 1e-9 and abs(v[-1]) < 1e-9
    assert filt.accel_bias_mps2 == pytest.approx(BIAS_03MG, rel=1e-6)


def _auto(acc: np.ndarray, fs: float) -> tuple[RealtimeHeave, np.ndarray, np.ndarray]:
    filt = RealtimeHeave(auto=True)
    x, _, ok = _run(filt, acc, 1 / fs)
    return filt, x, ok


def test_auto_mode_follows_swell_and_sea():
    fs, dur = 50.0, 900.0
    t = np.arange(int(dur * fs)) / fs
    w = 2 * np.pi / 15.0
    swell, _, _ = _auto(-w * w * 1.0 * np.sin(w * t), fs)
    _, _, acc_sea, _ = _sea(1.5, 5.0, fs, dur, seed=3)
    sea, _, _ = _auto(acc_sea, fs)
    assert swell.long_period_s == pytest.approx(15.0, rel=0.02)
    assert swell.zero_crossing_period_s == pytest.approx(15.0, rel=0.02)
    assert swell.period_s == pytest.approx(hv.AUTO_PERIOD_FACTOR * 15.0, rel=0.03)
    assert sea.long_period_s == pytest.approx(0.89 * 5.0, rel=0.1)   # T_-2 of PM: 0.89 Tp
    assert 3.0 < sea.zero_crossing_period_s < 4.0                  # T_z of PM: ~0.71 Tp
    assert sea.period_s < 8.0
    assert swell.cutoff_period_s > 2.5 * sea.cutoff_period_s
    assert abs(frequency_response(15.0, swell.period_s) - 1) < 0.02   # the swell is in spec


def test_auto_mode_keeps_a_swell_under_a_wind_sea():
    fs, dur = 50.0, 1000.0
    t, x_sea, acc_sea, _ = _sea(1.5, 6.0, fs, dur, seed=2)
    w = 2 * np.pi / 15.0
    x_true = x_sea + 0.5 * np.sin(w * t)                            # half the variance in the swell
    filt, x, ok = _auto(acc_sea - w * w * 0.5 * np.sin(w * t), fs)
    assert filt.zero_crossing_period_s < 7.0                       # T_z would cut the swell
    assert filt.period_s > 15.0
    late = ok & (t > 600.0)
    rms = float(np.sqrt(np.mean((x[late] - x_true[late]) ** 2)))
    assert rms <= _spec(float(np.std(x_true[late])))


def test_100hz_and_200hz_agree():
    out = {}
    for fs in (100.0, 200.0):
        t, x_true, acc, _ = _sea(2.0, 9.0, fs, 420.0, seed=11)
        filt = RealtimeHeave()
        x, v, ok = _run(filt, acc, 1 / fs)
        step = int(fs / 10)                            # compare at 10 Hz epochs
        out[fs] = (x[::step], v[::step], ok[::step])
    (x1, v1, ok1), (x2, v2, ok2) = out[100.0], out[200.0]
    both = ok1 & ok2
    assert both.sum() > 500
    assert np.abs(x1[both] - x2[both]).max() < 1e-3
    assert np.abs(v1[both] - v2[both]).max() < 1e-3


def test_vessel_dropping_gives_positive_heave_and_rate():
    fs, depth, dur = 100.0, 0.5, 6.0                   # drop 0.5 m and come back in 6 s
    filt = RealtimeHeave(period_s=10.0)
    quiet = np.zeros(int(filt.settling_time_s * fs) + 10)
    _run(filt, quiet, 1 / fs)
    assert filt.settled
    t = np.arange(int(dur * fs)) / fs + 1 / fs
    w = 2 * np.pi / dur
    a_true = depth / 2 * w * w * np.cos(w * t)         # x = depth/2 (1 - cos wt), + down
    f_d = a_true - G0                                  # specific force down component f = a - g
    x, v, _ = _run(filt, f_d + G0, 1 / fs)             # the input is a_d = f_d + g
    assert x[len(t) // 2] == pytest.approx(depth, abs=0.02)   # bottom of the drop: +0.5 m
    assert v[len(t) // 4] == pytest.approx(depth / 2 * w, abs=0.02) and v[len(t) // 4] > 0


# -- bad input, restarts --------------------------------------------------------------
def test_non_finite_sample_is_skipped_and_its_interval_carried():
    fs = 100.0
    _, _, acc, _ = _sea(2.0, 9.0, fs, 60.0, seed=5)
    ref, cut = RealtimeHeave(), RealtimeHeave()
    last = (math.nan, math.nan)
    for i, a in enumerate(acc.tolist()):
        if i % 50 == 25:                               # ref never sees this sample ...
            assert cut.update(math.nan, 1 / fs) == last   # ... cut sees a nan: output held
            continue
        dt = 2 / fs if i % 50 == 26 else 1 / fs
        last = cut.update(a, 1 / fs)
        assert ref.update(a, dt) == last               # bit-identical: the interval was carried
    assert cut.skipped == len(acc) // 50 and ref.skipped == 0
    assert cut.update(math.inf, 1 / fs) == last


def test_long_nan_run_gives_nan_then_restarts():
    filt = RealtimeHeave(period_s=5.0)
    _run(filt, np.zeros(int(filt.settling_time_s * 100) + 100), 0.01)
    assert filt.settled
    outs = [filt.update(math.nan, 0.01) for _ in range(20)]   # 0.2 s > max_gap_s
    assert not math.isnan(outs[5][0]) and all(math.isnan(h) and math.isnan(r) for h, r in outs[-5:])
    assert not filt.settled
    assert filt.update(0.1, 0.01) == (0.0, 0.0)        # restart: heave and rate zeroed
    assert not filt.settled


def test_gap_restarts_and_settles_again():
    filt = RealtimeHeave(period_s=5.0)
    n = int(filt.settling_time_s * 100) + 100
    _run(filt, np.full(n, 0.01), 0.01)
    assert filt.settled and filt.accel_bias_mps2 == pytest.approx(0.01, rel=1e-3)
    assert filt.update(0.01, 0.5) == (0.0, 0.0) and not filt.settled
    assert filt.accel_bias_mps2 == pytest.approx(0.01, rel=1e-3)   # the bias survives a gap
    _, _, ok = _run(filt, np.full(n, 0.01), 0.01)
    assert not ok[: n - 200].all() and ok[-1]


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan, math.inf])
def test_bad_dt_raises(dt):
    with pytest.raises(ValueError, match="dt_s"):
        RealtimeHeave().update(0.0, dt)


def test_bad_parameters_raise():
    for kwargs in ({"period_s": 0.0}, {"damping": 0.0}, {"damping": 1.5}, {"period_s": math.nan},
                   {"max_gap_s": -1.0}):
        with pytest.raises(ValueError, match="expected a number"):
            RealtimeHeave(**kwargs)


def test_large_disturbance_and_reset_flag_settling():
    filt = RealtimeHeave(period_s=5.0)
    n = int(filt.settling_time_s * 100) + 100
    _run(filt, np.zeros(n), 0.01)
    assert filt.settled
    filt.update(30.0, 0.01)                             # 3 g: not ship motion
    assert not filt.settled and filt.cutoff_period_s > filt._corner_s
    _run(filt, np.zeros(n), 0.01)
    assert filt.settled
    filt.reset()
    assert not filt.settled and filt.update(0.0, 0.01) == (0.0, 0.0)
    assert math.isnan(RealtimeHeave().zero_crossing_period_s)


def test_settling_time_is_a_few_corner_periods():
    filt = RealtimeHeave()
    assert 2.0 < filt.settling_time_s / filt.cutoff_period_s < 4.0
    assert filt.time_constant_s == pytest.approx(filt.cutoff_period_s / (2 * math.pi * 0.9))
    assert filt.period_s == 25.0 and filt.cutoff_period_s == pytest.approx(3.871 * 25.0, rel=1e-3)


def test_update_costs_less_than_10_us():
    filt = RealtimeHeave(auto=True)
    acc = (0.5 * np.sin(np.arange(20000) * 0.005)).tolist()
    best = math.inf
    for _ in range(3):
        up = filt.update
        t0 = time.perf_counter()
        for a in acc:
            up(a, 0.005)
        best = min(best, (time.perf_counter() - t0) / len(acc))
    assert best < 10e-6, f"{best * 1e6:.2f} us per call"
