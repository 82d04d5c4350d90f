"""The fast paths of the replay's hot loops give the same bits as the plain functions they replace."""
import math

import numpy as np

from seapath.fusion import earth
from seapath.fusion.smoother import GnssSmoother, SmootherConfig
from seapath.fusion.smoother_terms import RateHistory, cross_rows, lever_velocity_b
from seapath.fusion.strapdown import (attitude_update, coning_rotation, qnormalize, rotate, sculling_dv,
                                      strapdown_step)


def _vec(rng: np.random.Generator, scale: float) -> tuple[float, float, float]:
    return tuple(float(x) for x in scale * rng.standard_normal(3))  # type: ignore[return-value]


def test_strapdown_step_is_the_composition_of_the_kernels_bit_for_bit():
    rng = np.random.default_rng(7)
    for k in range(20000):
        q = qnormalize(tuple(float(x) for x in rng.standard_normal(4)))  # type: ignore[arg-type]
        dth, prev, prev2 = _vec(rng, 0.01), _vec(rng, 0.01), _vec(rng, 0.01)
        dv, dv_prev = _vec(rng, 0.05), _vec(rng, 0.05)
        zeta = (0.0, 0.0, 0.0) if k % 3 == 0 else _vec(rng, 1e-6)
        q_new, dv_n = strapdown_step(q, dth, dv, prev, prev2, dv_prev, zeta)
        assert dv_n == rotate(q, sculling_dv(dth, dv, prev, dv_prev))
        assert q_new == qnormalize(attitude_update(q, coning_rotation(dth, prev, prev2), zeta))


def test_row_cross_product_matches_numpy_bit_for_bit():
    rng = np.random.default_rng(1)
    a, b = rng.standard_normal((500, 3)), rng.standard_normal((500, 3))
    assert np.array_equal(cross_rows(a, b), np.cross(a, b))
    w, R, w_ie, lever = rng.standard_normal(3), rng.standard_normal((3, 3)), rng.standard_normal(3), rng.standard_normal(3)
    assert np.array_equal(lever_velocity_b(w, R, w_ie, lever), np.cross(w - R.T @ w_ie, lever))


def test_rate_history_keeps_the_latest_rates_in_order():
    h = RateHistory(5)
    h.add(np.arange(3.0), np.arange(9.0).reshape(3, 3))
    h.extend(zip([3.0, 4.0, 5.0], np.arange(9.0, 18.0).reshape(3, 3)))
    assert len(h) == 5
    assert np.array_equal(h.t, [1.0, 2.0, 3.0, 4.0, 5.0])
    assert np.array_equal(h.w[-1], [15.0, 16.0, 17.0])


def test_rate_history_starts_again_when_time_goes_back():
    """``_rate_at`` searches the times: they must stay increasing."""
    h = RateHistory(10)
    h.add(np.array([1.0, 2.0, 3.0]), np.ones((3, 3)))
    h.add(np.array([2.5, 3.5]), 2.0 * np.ones((2, 3)))              # before the latest kept
    assert np.array_equal(h.t, [2.5, 3.5]) and np.all(h.w == 2.0)
    h.add(np.array([4.0, 5.0, 0.5, 0.7]), np.arange(12.0).reshape(4, 3))   # back inside the run
    assert np.array_equal(h.t, [0.5, 0.7]) and np.array_equal(h.w, [[6.0, 7.0, 8.0], [9.0, 10.0, 11.0]])
    h.add(np.array([0.9]), np.zeros((1, 3)))
    assert np.array_equal(h.t, [0.5, 0.7, 0.9])


def test_conversions_about_the_kept_origin_match_the_earth_functions():
    sm = GnssSmoother(SmootherConfig())
    ref = (math.radians(63.4), math.radians(10.4), 45.0)
    sm._set_origin(*ref)
    rng = np.random.default_rng(5)
    for _ in range(200):
        lat, lon, h = ref[0] + 1e-3 * rng.standard_normal(), ref[1] + 1e-3 * rng.standard_normal(), 50.0 * rng.random()
        assert np.array_equal(sm._to_n0(lat, lon, h), earth.lla_to_ned(lat, lon, h, ref))
        p = 3000.0 * rng.standard_normal(3)
        lat_p, lon_p, h_p = sm._to_lla(p)                               # libm's atan2 (see ecef_to_lla_point)
        lat_a, lon_a, h_a = (float(x) for x in earth.ned_to_lla(p, ref))
        assert abs(lat_p - lat_a) <= 1e-15 and abs(lon_p - lon_a) <= 1e-15 and abs(h_p - h_a) <= 1e-7
        assert np.array_equal(sm._C_n0_n(lat, lon), earth.C_ne(ref[0], ref[1]) @ earth.C_ne(lat, lon).T)


def test_mru_runs_of_plain_samples_give_the_bits_of_sample_by_sample():
    from test_replay_speed_mru import flat, mru_outputs
    sizes = [37, 40, 100, 1, 2, 63]
    fast, slow = flat(mru_outputs(sizes, overflow=False)), flat(mru_outputs(sizes, plain_path=False, overflow=False))
    assert len(fast) == len(slow)
    for a, b in zip(fast, slow):
        assert np.array_equal(a, b, equal_nan=True)
    assert np.isfinite(fast[4][-1]).all()                  # no sample poisons the state