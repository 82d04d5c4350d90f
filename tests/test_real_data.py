"""Replay of a real recording: car, 100 Hz low-cost MEMS IMU, 4 Hz RTK GNSS (shared/datasets/gnss_imu_drive).

Provenance and licence: ../shared/datasets/gnss_imu_drive/README.md (rtklibexplorer/GNSS_IMU, BSD-3).
The rate is taken from the data (100 Hz, not 200 Hz). There is no attitude reference;
the README's levelling of the first static block (roll -1.75 deg, pitch -6.68 deg: the
mounting tilt) and the RTK fixes are the references.
"""
from pathlib import Path

import numpy as np
import pytest

from benchmarks.car_outages import CONFIG, LEVER, horizontal_error_at_fixes, withheld
from seapath import config
from seapath.io import textfiles
from seapath.outputs.solution import read_solution
from seapath.service.replay import ReplayInputs, run_replay

DATA = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "gnss_imu_drive"
pytestmark = pytest.mark.skipif(not (DATA / "imu.txt").exists(), reason=f"dataset not found at {DATA}")


@pytest.fixture(scope="module")
def replayed(tmp_path_factory):
    out = tmp_path_factory.mktemp("drive") / "solution.csv"
    rep = run_replay(ReplayInputs(str(DATA / "imu.txt"), gnss=str(DATA / "gnss.txt"),
                                  gnss_vel=str(DATA / "gnss_vel.txt")), out, config.load(CONFIG),
                     lever_arm_antenna=LEVER, progress=False)
    return rep, read_solution(out)


def test_real_replay_runs_at_the_data_rate(replayed):
    rep, sol = replayed
    assert rep.samples == 54857 and len(sol["t"]) == rep.samples
    assert rep.aiding_used == ("gnss",)
    dt = np.median(np.diff(sol["t"]))
    assert dt == pytest.approx(0.01, abs=1e-4)


def test_levelling_on_real_data_finds_the_mounting_tilt(replayed):
    _, sol = replayed
    t0 = sol["t"][0]
    static = (sol["t"] > t0 + 12) & (sol["t"] < t0 + 18)       # car still stands; levelled after 10 s
    assert np.nanmean(sol["roll"][static]) == pytest.approx(-1.75, abs=0.3)
    assert np.nanmean(sol["pitch"][static]) == pytest.approx(-6.68, abs=0.3)


def test_smoothed_position_follows_rtk(replayed):
    """With the smoother the position is an estimate, not the fix passed through: it stays
    within decimetres of the RTK fixes (measured median 0.23 m; the dataset README notes the
    IMU time tags may lag 30-50 ms, 0.4 m at 10 m/s)."""
    _, sol = replayed
    _, err, _ = horizontal_error_at_fixes(sol, textfiles.read_gnss_positions(DATA / "gnss.txt"))
    assert np.nanmedian(err) < 0.5
    assert np.nanpercentile(err, 95) < 2.0


def test_withheld_gnss_while_moving_is_dead_reckoning_then_recovers(tmp_path):
    t_gap = (243500.0, 243530.0)                  # 30 s while driving
    gappy, gappy_vel = tmp_path / "gnss_gap.txt", tmp_path / "vel_gap.txt"
    withheld(DATA / "gnss.txt", gappy, *t_gap)
    withheld(DATA / "gnss_vel.txt", gappy_vel, *t_gap)
    out = tmp_path / "s.csv"
    run_replay(ReplayInputs(str(DATA / "imu.txt"), gnss=str(gappy), gnss_vel=str(gappy_vel)), out,
               config.load(CONFIG), lever_arm_antenna=LEVER, progress=False)
    sol = read_solution(out)
    t, err, sig = horizontal_error_at_fixes(sol, textfiles.read_gnss_positions(DATA / "gnss.txt"))
    end = err[np.searchsorted(t, t_gap[1] - 0.3)]
    assert end < 20.0, end          # coasting 30 s on this low-cost car IMU: measured about 5 m
    # the recording has no fixes in the last 8 s of the window: its last one 22 s into it (14 m
    # off). The stated sigma grows with the 20 mg accelerometer bias, with the square of the time:
    # there 52 m, where a linear growth stated 3.8 m
    k = np.flatnonzero(t < t_gap[1])[-1]
    assert sig[k] > err[k] / 3.0 and sig[k] > 20.0
    inside = (sol["t"] > t_gap[0] + 5) & (sol["t"] < t_gap[1])
    after = (sol["t"] > t_gap[1] + 1) & (sol["t"] < t_gap[1] + 5)
    assert set(sol["quality"][inside]) == {6.0}          # GGA 6: estimated (dead reckoning)
    assert set(sol["quality"][after]) == {1.0}
    assert np.nanmedian(err[(t > t_gap[1] + 5) & (t < t_gap[1] + 60)]) < 0.5     # recovered
    assert np.all(np.isfinite(sol["lat"][inside]))
