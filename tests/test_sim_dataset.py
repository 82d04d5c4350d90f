"""Dataset writer: files exist, parse, have the documented columns and agree with the live source."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from seapath.io.nmea import checksum
from seapath.sim import LiveSimulator, override, write_dataset
from seapath.sim.dataset import GNSS_COLUMNS, GNSS_VEL_COLUMNS, IMU_COLUMNS, TRUTH_COLUMNS


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ds")
    info = write_dataset(out, "transit", duration_s=6.0, seed=3, block_s=1.3)
    assert info.n_imu == 1200 and info.n_gnss == 30
    return out


def _table(path: Path, columns: list[str]) -> np.ndarray:
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# scenario=transit seed=3 columns: ")
    assert lines[0].split("columns: ")[1].split() == columns
    data = np.loadtxt(path, comments="#")
    assert data.shape[1] == len(columns)
    return data


def test_replay_files_parse_with_documented_columns(dataset: Path) -> None:
    imu = _table(dataset / "imu.txt", IMU_COLUMNS)
    assert imu.shape[0] == 1200 and np.allclose(np.diff(imu[:, 0]), 0.005)
    assert np.abs(imu[:, 6] / 0.005 + 9.8).max() < 1.5                  # dv_z ~ -g dt
    assert np.linalg.norm(imu[:, 8:11], axis=1).mean() == pytest.approx(50e3, rel=0.1)   # nT
    gnss = _table(dataset / "gnss.txt", GNSS_COLUMNS)
    assert gnss.shape[0] == 30 and gnss[0, 1] == pytest.approx(63.44, abs=0.01)
    vel = _table(dataset / "gnss_vel.txt", GNSS_VEL_COLUMNS)
    assert np.array_equal(vel[:, 0], gnss[:, 0])


def test_nmea_log_lines_are_valid_sentences(dataset: Path) -> None:
    lines = (dataset / "nmea.txt").read_text().splitlines()
    assert lines[0].startswith("# scenario=transit seed=3 columns: t sentence")
    kinds = set()
    times = []
    for line in lines[1:]:
        t, sentence = line.split(" ", 1)
        body, cs = sentence[1:].split("*")
        assert sentence[0] == "$" and int(cs, 16) == checksum(body)
        kinds.add(body[:5])
        times.append(float(t))
    assert kinds == {"GNGGA", "GNRMC", "GNVTG", "GNGST", "GNZDA", "GPHDT", "HEHDT", "VDVBW"}
    assert times == sorted(times)


def test_truth_csv_and_metadata(dataset: Path) -> None:
    with open(dataset / "truth.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == TRUTH_COLUMNS and len(rows) == 1201
    assert all(len(r) == len(TRUTH_COLUMNS) for r in rows[1:])
    truth = np.array(rows[1:], dtype=float)
    col = {c: i for i, c in enumerate(TRUTH_COLUMNS)}
    assert np.all((truth[:, col["heading"]] >= 0) & (truth[:, col["heading"]] < 360))
    assert truth[:, col["fd"]].mean() == pytest.approx(-9.82, abs=0.5)     # heave accelerations in 6 s
    meta = json.loads((dataset / "scenario.json").read_text())
    assert meta["seed"] == 3 and meta["name"] == "transit"
    assert meta["lever_imu_to_antenna_b"] == [-10.0, 2.0, -15.0]
    assert meta["scenario"]["motion"]["sea"]["hs_m"] == 2.0
    assert len(meta["sensor_truth"]["gyro"]["poly_b0_b1_b2_s0_s1_s2_n2_n3"]) == 3


def test_files_agree_with_the_live_source(dataset: Path) -> None:
    blk = LiveSimulator(override("transit", seed=3)).next_block(6.0)
    imu = np.loadtxt(dataset / "imu.txt", comments="#")
    assert np.allclose(imu[:, 1:4], blk.dtheta, rtol=1e-9, atol=1e-17)
    assert np.allclose(imu[:, 8:11], blk.mag * 1e9, atol=1e-3)
    lines = (dataset / "nmea.txt").read_text().splitlines()[1:]
    assert lines == [f"{t:.6f} {s}" for t, s in blk.nmea]
