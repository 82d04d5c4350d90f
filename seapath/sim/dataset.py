"""Offline datasets from the simulator, in the replay file formats.

Problem: replay, benchmarks and golden tests read sensor logs from files; the
simulator writes the same formats (plus the truth) so that a simulated run
and a recorded one go through exactly the same readers.

Files written into ``out_dir`` (whitespace-separated text; each of the four
replay files starts with one ``#`` line: ``# scenario=<name> seed=<n> columns: ...``):

* ``imu.txt``: ``t dtheta_x dtheta_y dtheta_z dv_x dv_y dv_z temperature_C mag_x mag_y mag_z``
  — s, rad, m/s (increments over ``(t - dt, t]``, sensor ~ body axes), deg C, nT.
* ``gnss.txt``: ``t lat_deg lon_deg h_m sigma_n_m sigma_e_m sigma_d_m`` — antenna,
  ellipsoidal height, 1-sigma.
* ``gnss_vel.txt``: ``t v_n v_e v_d sigma_vn sigma_ve sigma_vd`` — antenna, m/s.
* ``nmea.txt``: ``t <sentence>`` — GGA/RMC/VTG/GST/ZDA, HDT (GP dual antenna,
  HE gyrocompass), VBW (VD), see :mod:`seapath.sim.simulator`.
* ``truth.csv``: one CSV header row, then one row per IMU epoch:

  ======================  =====================================================
  column                  meaning
  ======================  =====================================================
  t                       s
  lat, lon, h             IMU point, deg, deg, m (ellipsoidal)
  vn, ve, vd              IMU-point velocity over ground, NED, m/s
  roll, pitch, heading    deg (ZYX, roll + starboard down, heading [0, 360))
  heave                   IMU point, m, + down, 0 with the ship level at mean draught
  heave_cg                CG heave, m, + down
  wx, wy, wz              omega_nb_b, body rate relative to NED, rad/s (FRD)
  fn, fe, fd              specific force at the IMU point in NED, m/s^2 (level rest: fd = -g)
  lat_cg, lon_cg, h_cg    CG position, deg, deg, m
  bgx, bgy, bgz           true additive gyro bias in sensor axes, rad/s
  bax, bay, baz           true additive accelerometer bias in sensor axes, m/s^2
  ======================  =====================================================

* ``scenario.json``: all scenario parameters, seed, duration, lever arms,
  UTC epoch, geoid separation, the true sensor errors and these column lists.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from seapath.sim.scenarios import Scenario, get_scenario, override
from seapath.sim.simulator import LiveSimulator, SimBlock

IMU_COLUMNS = "t dtheta_x dtheta_y dtheta_z dv_x dv_y dv_z temperature_C mag_x mag_y mag_z".split()
GNSS_COLUMNS = "t lat_deg lon_deg h_m sigma_n_m sigma_e_m sigma_d_m".split()
GNSS_VEL_COLUMNS = "t v_n v_e v_d sigma_vn sigma_ve sigma_vd".split()
NMEA_COLUMNS = ["t", "sentence"]
TRUTH_COLUMNS = ("t lat lon h vn ve vd roll pitch heading heave heave_cg wx wy wz fn fe fd "
                 "lat_cg lon_cg h_cg bgx bgy bgz bax bay baz").split()

_IMU_FMT = " ".join(["%.6f"] + ["%.9e"] * 6 + ["%.3f"] + ["%.3f"] * 3)
_GNSS_FMT = " ".join(["%.6f", "%.9f", "%.9f", "%.4f", "%.4f", "%.4f", "%.4f"])
_VEL_FMT = " ".join(["%.6f"] + ["%.5f"] * 6)
_TRUTH_FMT = ",".join(["%.6f", "%.10f", "%.10f", "%.5f"] + ["%.7f"] * 3 + ["%.8f"] * 3 + ["%.6f"] * 2
                      + ["%.9e"] * 6 + ["%.10f", "%.10f", "%.5f"] + ["%.6e"] * 6)


@dataclass(frozen=True)
class DatasetInfo:
    """What :func:`write_dataset` wrote."""

    out_dir: Path
    n_imu: int
    n_gnss: int
    n_nmea: int
    files: dict[str, Path] = field(default_factory=dict)


def _header(scn: Scenario, seed: int, columns: list[str]) -> str:
    return f"# scenario={scn.name} seed={seed} columns: {' '.join(columns)}\n"


def _write_rows(fh: IO[str], fmt: str, data: np.ndarray) -> None:
    if data.shape[0]:
        fh.write("\n".join(fmt % tuple(row) for row in data.tolist()))
        fh.write("\n")


def _truth_rows(blk: SimBlock) -> np.ndarray:
    tr = blk.truth
    deg = np.degrees
    return np.column_stack([tr.t, deg(tr.lat), deg(tr.lon), tr.h, tr.vel_n, deg(tr.euler), tr.heave,
                            tr.heave_cg, tr.omega_nb_b, tr.f_n, deg(tr.lat_cg), deg(tr.lon_cg), tr.h_cg,
                            blk.gyro_bias, blk.accel_bias])


def _write_block(fhs: dict[str, IO[str]], blk: SimBlock) -> None:
    imu = np.column_stack([blk.t, blk.dtheta, blk.dv, blk.temperature, blk.mag * 1e9])
    _write_rows(fhs["imu.txt"], _IMU_FMT, imu)
    g = blk.gnss
    _write_rows(fhs["gnss.txt"], _GNSS_FMT,
                np.column_stack([g.t, np.degrees(g.lat), np.degrees(g.lon), g.h, g.sigma_ned]))
    _write_rows(fhs["gnss_vel.txt"], _VEL_FMT, np.column_stack([g.t, g.vel_n, g.sigma_vel]))
    if blk.nmea:
        fhs["nmea.txt"].write("".join(f"{t:.6f} {s}\n" for t, s in blk.nmea))
    _write_rows(fhs["truth.csv"], _TRUTH_FMT, _truth_rows(blk))


def _metadata(sim: LiveSimulator, duration_s: float) -> dict[str, object]:
    scn = sim.scenario
    return {
        "scenario": scn.to_dict(), "name": scn.name, "seed": sim.seed, "duration_s": duration_s,
        "imu_rate_hz": scn.imu_rate_hz, "t0_s": scn.t0_s,
        "lever_imu_to_cg_b": list(scn.lever_imu_to_cg_b),
        "lever_imu_to_antenna_b": list(scn.lever_imu_to_antenna_b),
        "lever_cg_to_antenna_b": list(scn.lever_cg_to_antenna_b),
        "utc_epoch": scn.utc_epoch, "utc_epoch_s": scn.utc_epoch_s, "geoid_sep_m": scn.geoid_sep_m,
        "magnetic_field_n_T": scn.magnetic.field_n_T().tolist(),
        "sensor_truth": sim.sensor_truth.to_dict(),
        "columns": {"imu.txt": IMU_COLUMNS, "gnss.txt": GNSS_COLUMNS, "gnss_vel.txt": GNSS_VEL_COLUMNS,
                    "nmea.txt": NMEA_COLUMNS, "truth.csv": TRUTH_COLUMNS},
    }


def write_dataset(out_dir: str | Path, scenario: Scenario | str = "transit", duration_s: float | None = None,
                  seed: int | None = None, block_s: float = 30.0) -> DatasetInfo:
    """Simulate ``scenario`` for ``duration_s`` (default: the scenario's) and write the files.

    ``seed`` overrides the scenario seed. Returns counts and paths.
    """
    scn = get_scenario(scenario)
    if seed is not None:
        scn = override(scn, seed=seed)
    duration = scn.duration_s if duration_s is None else float(duration_s)
    sim = LiveSimulator(scn)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = {"imu.txt": IMU_COLUMNS, "gnss.txt": GNSS_COLUMNS, "gnss_vel.txt": GNSS_VEL_COLUMNS,
             "nmea.txt": NMEA_COLUMNS, "truth.csv": TRUTH_COLUMNS}
    paths = {name: out / name for name in names}
    fhs = {name: open(p, "w", encoding="ascii", newline="\n") for name, p in paths.items()}
    counts = [0, 0, 0]
    try:
        for name, cols in names.items():
            fhs[name].write(",".join(cols) + "\n" if name == "truth.csv" else _header(scn, sim.seed, cols))
        for blk in sim.blocks(duration, block_s):
            _write_block(fhs, blk)
            counts = [counts[0] + blk.t.size, counts[1] + blk.gnss.t.size, counts[2] + len(blk.nmea)]
    finally:
        for fh in fhs.values():
            fh.close()
    meta = out / "scenario.json"
    meta.write_text(json.dumps(_metadata(sim, duration), indent=2) + "\n", encoding="ascii")
    paths["scenario.json"] = meta
    return DatasetInfo(out, counts[0], counts[1], counts[2], paths)
