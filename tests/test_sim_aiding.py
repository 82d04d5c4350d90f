"""GNSS, heading and speed-log simulation: lever arms, error statistics and the NMEA they produce."""
from __future__ import annotations

import numpy as np
import pynmea2
import pytest

from seapath.fusion import earth
from seapath.sim import LiveSimulator, SimBlock, override
from seapath.sim.aiding import GnssModel, GnssSpec

PERFECT_GNSS = dict(gnss__sigma_h_m=0.0, gnss__sigma_v_m=0.0, gnss__white_h_m=0.0, gnss__white_v_m=0.0,
                    gnss__vel_sigma_h_mps=0.0, gnss__vel_sigma_v_mps=0.0)


def _ned_between(lat0, lon0, h0, lat, lon, h) -> np.ndarray:
    rm, rn = earth.radii(lat0)
    return np.stack([(lat - lat0) * (rm + h0), (lon - lon0) * (rn + h0) * np.cos(lat0), -(h - h0)], axis=-1)


def test_antenna_sits_at_the_lever_arm() -> None:
    scn = override("static", motion__heading_deg=90.0, **PERFECT_GNSS)
    blk = LiveSimulator(scn).next_block(1.0)
    g, tr = blk.gnss, blk.truth
    k = np.searchsorted(tr.t, g.t - 1e-9)
    off = _ned_between(tr.lat[k], tr.lon[k], tr.h[k], g.lat, g.lon, g.h)
    # heading east: forward -> east, starboard -> south; L = (-10, 2, -15)
    assert np.allclose(off, [[-2.0, -10.0, -15.0]] * g.t.size, atol=1e-6)
    cg = _ned_between(tr.lat, tr.lon, tr.h, tr.lat_cg, tr.lon_cg, tr.h_cg)
    assert np.allclose(cg, [[1.0, -5.0, 3.0]] * tr.t.size, atol=1e-6)      # CG = IMU - (5, 1, -3)
    assert np.allclose(tr.heave, 0.0) and np.allclose(tr.h_cg, scn.start_h_m, atol=1e-9)


def test_antenna_velocity_is_the_derivative_of_its_position() -> None:
    scn = override("circle", gnss__rate_hz=50.0, **PERFECT_GNSS)
    sim = LiveSimulator(scn)
    sim.next_block(70.0)                                    # into the turn
    g = sim.next_block(2.0).gnss
    ned = _ned_between(g.lat[0], g.lon[0], g.h[0], g.lat, g.lon, g.h)
    v_num = (ned[2:] - ned[:-2]) / (g.t[2:] - g.t[:-2])[:, None]
    assert np.abs(v_num - g.vel_n[1:-1]).max() < 2e-3
    assert np.abs(g.vel_n[:, :2]).max() > 5.0


def test_gnss_errors_outliers_and_reported_sigma() -> None:
    spec = GnssSpec(rate_hz=1.0, corr_time_s=5.0, outlier_fraction=0.2, outlier_m=30.0)
    rngs = {k: np.random.default_rng(i) for i, k in enumerate(("gnss_gm", "gnss_white", "gnss_outlier"))}
    model = GnssModel(spec, rngs)
    n = 4000
    lat, lon, h = np.full(n, 1.1), np.full(n, 0.2), np.zeros(n)
    fix = model.measure(np.arange(1.0, n + 1.0), lat, lon, h, np.zeros((n, 3)))
    err = _ned_between(lat, lon, h, fix.lat, fix.lon, fix.h)
    good = ~fix.outlier
    assert fix.outlier.mean() == pytest.approx(0.2, abs=0.03)
    assert np.allclose(np.hypot(err[fix.outlier, 0], err[fix.outlier, 1]), 30.0, atol=5.0)
    assert np.allclose(err[good].std(axis=0), fix.sigma_ned[0], rtol=0.1)
    assert np.allclose(fix.vel_n.std(axis=0), [0.03, 0.03, 0.05], rtol=0.1)


def _decode(blk: SimBlock, kind: str) -> list[tuple[float, pynmea2.NMEASentence]]:
    return [(t, pynmea2.parse(s)) for t, s in blk.nmea if s[3:6] == kind]


@pytest.fixture(scope="module")
def transit_block() -> SimBlock:
    return LiveSimulator("transit", seed=4).next_block(20.0)


def test_gga_rmc_zda_carry_the_fix(transit_block: SimBlock) -> None:
    g = transit_block.gnss
    gga = _decode(transit_block, "GGA")
    assert len(gga) == g.t.size == 100
    t, msg = gga[10]
    assert t == g.t[10] and msg.talker == "GN" and msg.gps_qual == 2
    assert msg.latitude == pytest.approx(np.degrees(g.lat[10]), abs=1e-7)
    assert msg.longitude == pytest.approx(np.degrees(g.lon[10]), abs=1e-7)
    assert float(msg.altitude) + float(msg.geo_sep) == pytest.approx(g.h[10], abs=0.006)
    zda = _decode(transit_block, "ZDA")[0][1]
    assert (zda.day, zda.month, zda.year) == (14, 5, 2024) and zda.timestamp.hour == 12
    rmc = _decode(transit_block, "RMC")[10][1]
    assert rmc.spd_over_grnd * 1852 / 3600 == pytest.approx(np.hypot(*g.vel_n[10, :2]), abs=0.01)
    cog = np.degrees(np.arctan2(g.vel_n[10, 1], g.vel_n[10, 0])) % 360
    assert rmc.true_course == pytest.approx(cog, abs=0.01)


def test_heading_sentences_match_truth(transit_block: SimBlock) -> None:
    tr = transit_block.truth
    for talker, tol in (("GP", 0.25), ("HE", 2.0)):
        hdts = [(t, m) for t, m in _decode(transit_block, "HDT") if m.talker == talker]
        assert len(hdts) == 100
        t = np.array([x[0] for x in hdts])
        k = np.searchsorted(tr.t, t - 1e-9)
        err = np.array([float(m.heading) for _, m in hdts]) - np.degrees(tr.euler[k, 2])
        assert np.abs((err + 180) % 360 - 180).max() < tol


def test_speed_log_measures_water_speed_in_body_axes(transit_block: SimBlock) -> None:
    vbw = _decode(transit_block, "VBW")
    assert len(vbw) == 20 and vbw[0][1].talker == "VD"
    tr = transit_block.truth
    k = np.searchsorted(tr.t, np.array([t for t, _ in vbw]) - 1e-9)
    water_n = np.column_stack([tr.vel_n[k, 0] - 0.3, tr.vel_n[k, 1] + 0.2])   # current (0.3, -0.2)
    psi = tr.euler[k, 2]
    long = np.cos(psi) * water_n[:, 0] + np.sin(psi) * water_n[:, 1]
    trans = -np.sin(psi) * water_n[:, 0] + np.cos(psi) * water_n[:, 1]
    kn = 3600.0 / 1852.0
    meas = np.array([[float(m.lon_water_spd), float(m.trans_water_spd)] for _, m in vbw]) / kn
    # truth here is at the IMU point, the log sees the CG: allow the lever-arm velocity and noise
    assert np.abs(meas[:, 0] - long).max() < 0.5 and np.abs(meas[:, 1] - trans).max() < 0.7
    assert meas[:, 0].mean() == pytest.approx(11.0 * np.cos(np.radians(1.0)) - 0.3 * np.cos(psi[0])
                                              + 0.2 * np.sin(psi[0]), abs=0.1)
