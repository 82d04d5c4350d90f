"""An IMU gap (lost frames, a forward time jump) in front of the GNSS smoother.

Preintegration cannot bridge a gap whose increments are lost: the smoother starts again
at the next fix (counted), and the replay ends. Before, a gap over a second made the same
coasting state at the last sample before it again and again: the replay never ended.
"""
import threading

import numpy as np

from seapath.service.replay import ReplayInputs, run_replay
from seapath.sim import dataset

LEVER = (-10.0, 2.0, -15.0)       # the transit scenario's antenna


def _without(src, dst, t0, t1):
    with open(src) as fi, open(dst, "w") as fo:
        for line in fi:
            if line.startswith("#") or not (t0 < float(line.split()[0]) <= t1):
                fo.write(line)


def _replay_in_thread(inputs, out, timeout_s=300.0):
    """The replay's report, or None if it had not ended after ``timeout_s`` (a hang; generous for 40 s)."""
    box = {}
    th = threading.Thread(target=lambda: box.update(r=run_replay(inputs, out, lever_arm_antenna=LEVER,
                                                                   progress=False, pipeline=False)), daemon=True)
    th.start()
    th.join(timeout_s)
    return box.get("r")


def test_replay_across_an_imu_gap_ends_and_the_smoother_starts_again(tmp_path):
    d = dataset.write_dataset(tmp_path / "d", "transit", duration_s=40.0)
    _without(d.files["imu.txt"], tmp_path / "imu_gap.txt", 25.0, 26.5)
    r = _replay_in_thread(ReplayInputs(imu=str(tmp_path / "imu_gap.txt"), nmea=str(d.files["nmea.txt"])),
                          tmp_path / "sol.csv")
    assert r is not None, "the replay did not end"
    st = r.smoother
    assert st["imu_gap_restarts"] == 1
    # the smoother works again after the gap: states and estimates on to the end
    assert st["states"] > 0.8 * 5 * 40 - 5 * 1.5 - 20
    rows = np.genfromtxt(tmp_path / "sol.csv", delimiter=",", names=True, usecols=(0,), dtype=float)
    assert rows["t"][-1] > 39.9


def _merged(src, dst, t0, t1):
    """The samples in (t0, t1] summed into the next one: an IMU that sent nothing for a while but
    kept integrating (its increments cover the whole interval, as the replay format says)."""
    acc = None
    with open(src) as fi, open(dst, "w") as fo:
        for line in fi:
            if line.startswith("#"):
                fo.write(line)
                continue
            v = line.split()
            if t0 < float(v[0]) <= t1:
                inc = np.array(v[1:7], dtype=float)
                acc = inc if acc is None else acc + inc
                continue
            if acc is not None:
                v[1:7] = [f"{x:.12e}" for x in acc + np.array(v[1:7], dtype=float)]
                acc = None
            fo.write(" ".join(v) + "\n")


def test_a_short_gap_is_integrated_over_without_a_restart(tmp_path):
    """A gap under ``max_imu_gap_s`` (0.5 s) whose increments span it is one long interval: no restart."""
    d = dataset.write_dataset(tmp_path / "d", "transit", duration_s=30.0)
    _merged(d.files["imu.txt"], tmp_path / "imu_gap.txt", 20.0, 20.3)
    r = _replay_in_thread(ReplayInputs(imu=str(tmp_path / "imu_gap.txt"), nmea=str(d.files["nmea.txt"])),
                          tmp_path / "sol.csv")
    assert r is not None
    assert r.smoother.get("imu_gap_restarts", 0) == 0 and r.smoother.get("restarts", 0) == 0
