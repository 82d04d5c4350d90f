"""Increment quadrature accuracy, block-size independence and determinism of the simulator."""
from __future__ import annotations

import numpy as np
import pytest

from seapath.sim import LiveSimulator, SimBlock, get_scenario, override
from seapath.sim.imu import ImuTruthGenerator
from seapath.sim.motion import VesselMotion

START = (np.radians(63.44), np.radians(10.39), 0.0)


@pytest.mark.parametrize("rate_hz", [200.0, 100.0])
def test_increments_are_exact_to_quadrature_precision(rate_hz: float) -> None:
    """Default 5-node Gauss-Legendre against 8 nodes x 4 sub-steps, fast craft with vibration."""
    prof = get_scenario("fastcraft").motion
    out = []
    for nodes, sub in ((5, 1), (8, 4)):
        gen = ImuTruthGenerator(VesselMotion(prof, np.random.default_rng(4)), (2.0, 0.5, -1.5), rate_hz,
                                START, t0_s=55.0, n_nodes=nodes, n_sub=sub)
        truth, dth, dv = gen.next(int(10 * rate_hz))
        out.append((dth, dv, truth.lat))
    assert np.abs(out[0][0] - out[1][0]).max() < 1e-12
    assert np.abs(out[0][1] - out[1][1]).max() < 1e-12
    assert np.abs(out[0][2] - out[1][2]).max() < 1e-14


def _run(scn, seed: int, sizes: list[int]) -> list[SimBlock]:
    sim = LiveSimulator(scn, seed=seed)
    return [sim.next_samples(n) for n in sizes]


def _cat(blocks: list[SimBlock], name: str) -> np.ndarray:
    return np.concatenate([getattr(b, name) for b in blocks])


NOISY = override("transit", gnss__outlier_fraction=0.1, gnss__outages_s=((3.0, 5.0),), gnss__rate_hz=7.0,
                 imu_grade="raw_mems", speed_log__scale_error=0.01, gyrocompass__rate_hz=3.0)


def test_result_does_not_depend_on_block_size() -> None:
    one = _run(NOISY, 5, [2000])
    many = _run(NOISY, 5, [1, 7, 0, 333, 59, 600, 1000])
    for name in ("t", "temperature"):
        assert np.array_equal(_cat(one, name), _cat(many, name))
    for name in ("dtheta", "dv", "mag", "gyro_bias", "accel_bias"):
        assert np.allclose(_cat(one, name), _cat(many, name), rtol=1e-12, atol=1e-18), name
    lat = np.concatenate([b.truth.lat for b in many])
    assert np.allclose(one[0].truth.lat, lat, rtol=0.0, atol=1e-14)
    g1, gm = one[0].gnss, [b.gnss for b in many]
    assert np.array_equal(g1.t, np.concatenate([g.t for g in gm]))
    assert np.allclose(g1.lat, np.concatenate([g.lat for g in gm]), rtol=0.0, atol=1e-14)
    assert np.array_equal(g1.outlier, np.concatenate([g.outlier for g in gm]))
    assert one[0].nmea == [e for b in many for e in b.nmea]


def test_same_seed_same_data_other_seed_other_data() -> None:
    a = _run(NOISY, 9, [400])[0]
    b = _run(NOISY, 9, [400])[0]
    c = _run(NOISY, 10, [400])[0]
    assert np.array_equal(a.dtheta, b.dtheta) and a.nmea == b.nmea
    assert np.array_equal(a.truth.euler, b.truth.euler)
    assert not np.allclose(a.dtheta, c.dtheta)
    assert not np.allclose(a.truth.heave_cg, c.truth.heave_cg)


def test_aiding_epochs_rates_and_outages() -> None:
    blk = _run(NOISY, 5, [2000])[0]          # 10 s
    talkers = [s[1:6] for _, s in blk.nmea]
    assert talkers.count("GNGGA") == 70 - 14          # 7 Hz, 2 s outage
    assert not np.any((blk.gnss.t >= 3.0) & (blk.gnss.t < 5.0))
    assert talkers.count("GPHDT") == 50 and talkers.count("HEHDT") == 30
    assert talkers.count("VDVBW") == 10
    times = [t for t, _ in blk.nmea]
    assert times == sorted(times) and times[0] > 0.0 and times[-1] <= 10.0


def test_100_hz_imu_and_time_grid() -> None:
    scn = override("dp", imu_rate_hz=100.0, t0_s=1000.0, duration_s=5.0)
    blk = LiveSimulator(scn).next_block(5.0)
    assert blk.t.size == 500
    assert blk.t[0] == pytest.approx(1000.01) and blk.t[-1] == pytest.approx(1005.0)
    assert np.allclose(np.diff(blk.t), 0.01)
    assert np.abs(blk.dv[:, 2] / 0.01 + 9.82).max() < 1.0


def test_imu_samples_records() -> None:
    blk = LiveSimulator("transit").next_block(0.05)
    recs = blk.imu_samples()
    assert len(recs) == 10 and recs[3].t == blk.t[3]
    assert np.array_equal(recs[3].dtheta, blk.dtheta[3]) and np.array_equal(recs[3].mag, blk.mag[3])
    empty = LiveSimulator("transit").next_samples(0)
    assert empty.t.size == 0 and empty.nmea == [] and empty.imu_samples() == []
