"""Simulated factory-calibration sessions (seed paper section 5): rate table, chamber, swing.

Problem: ``seapath calibrate fit`` must be tested against known parameters. This module
runs a calibration plan (:func:`seapath.calibration.fit.plan_segments`) on a simulated
rate table inside a temperature chamber and records what the rate-table software
would: ``imu.txt`` (replay format with temperature and magnetometer), ``schedule.txt``,
``session.toml``, plus ``truth.json`` (the drawn :class:`~seapath.sim.sensors.SensorTruth`).
It can also break the session on purpose (:data:`FAULTS`) and write a ship's swing.

Assumptions:

* The IMU sits on the table axis, which is the local vertical; during a segment the
  table turns at a constant rate from the segment's start attitude; between segments
  the fixture rests at the next segment's start attitude (the moves are not simulated).
* Truth is computed independently of the fit's kinematics: the body increment from the
  attitude change (axis-angle of ``C(t_prev)^T C(t)``), the Earth rate by 3-point
  Gauss-Legendre quadrature, on a non-moving table at ``latitude_deg``.
* Sensor errors are those of :class:`~seapath.sim.sensors.ImuErrorModel` for the grade
  (f_c, C_sb, bias instability, white noise; magnetometer soft and hard iron).
* Sensor temperature: first-order lag (``thermal_tau_s``) behind the chamber setpoint,
  0.5 K of self-heating; exact (no temperature-sensor noise).
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from seapath.calibration.plan import FACES, CalibrationPlan, Segment, SessionInfo, plan_segments, schedule_text
from seapath.fusion import DEG, earth, rotation
from seapath.sim.sensors import GRADES, G0, ImuErrorModel, ImuGrade, MagneticField, SensorTruth, TriadTruth, \
    draw_sensor_truth
from seapath.sim.simulator import random_streams

Array = NDArray[np.float64]
T0_S = 1000.0
SELF_HEATING_K = 0.5
FAULTS = {
    "scale-x": "the schedule states the x-axis table rates 10 % higher than the table turned",
    "missing-temperature": "the chamber stays at the previous plateau instead of stepping to the last one",
    "swapped-axis": "at the middle plateau the x-rate segments ran with body y vertical (schedule: x)",
    "wrong-rate": "one segment (middle plateau, rate/z/+60) turned at 90 % of the scheduled rate",
    "faulty-gyro-y": "the y gyro has a 12 % scale error (a faulty sensor, not an operator error)",
}


@dataclass(frozen=True)
class SimulatedSession:
    """What :func:`write_session` wrote."""

    out_dir: Path
    truth: SensorTruth
    n_samples: int
    scheduled: tuple[Segment, ...]
    executed: tuple[Segment, ...]


def _rz(theta: Array) -> Array:
    return rotation.euler_to_dcm(np.zeros_like(theta), np.zeros_like(theta), theta)


def _attitude(t: Array, segs: tuple[Segment, ...]) -> Array:
    """``C_nb`` (N, 3, 3) at times ``t``: turning inside segments, resting at the next start between them."""
    starts = np.array([s.t_start_s for s in segs])
    ends = np.array([s.t_end_s for s in segs])
    k = np.searchsorted(starts, t, "right") - 1
    inside = (k >= 0) & (t <= ends[np.maximum(k, 0)] + 1e-9)
    nxt = np.where(inside, k, np.minimum(k + 1, len(segs) - 1))
    C0 = np.stack([s.C_nb0 for s in segs])[nxt]
    rate = np.array([s.table_rate_rad_s for s in segs])[nxt]
    theta = np.where(inside, rate * (t - starts[nxt]), 0.0)
    return _rz(theta) @ C0


def _rotvec(C: Array) -> Array:
    """Rotation vectors (N, 3) of DCMs (N, 3, 3), angle < pi."""
    cos = np.clip((np.trace(C, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    vee = np.stack([C[:, 2, 1] - C[:, 1, 2], C[:, 0, 2] - C[:, 2, 0], C[:, 1, 0] - C[:, 0, 1]], axis=1)
    factor = np.where(angle > 1e-12, angle / (2.0 * np.sin(np.maximum(angle, 1e-12))), 0.5)
    return vee * factor[:, None]


def _increments(t: Array, dt: float, segs: tuple[Segment, ...], omega_ie_n: Array,
                g: float) -> tuple[Array, Array, Array]:
    """Exact gyro and accelerometer increments over ``(t - dt, t]`` and ``C_nb(t)``."""
    C_a, C_b = _attitude(t - dt + 1e-9, segs), _attitude(t, segs)
    body = _rotvec(np.swapaxes(C_a, 1, 2) @ C_b)
    earth_part = np.zeros_like(body)
    for node, weight in ((-math.sqrt(0.6), 5.0 / 9.0), (0.0, 8.0 / 9.0), (math.sqrt(0.6), 5.0 / 9.0)):
        C = _attitude(t - dt / 2.0 + node * dt / 2.0, segs)
        earth_part += 0.5 * weight * np.einsum("nji,j->ni", C, omega_ie_n) * dt
    f_b = np.einsum("nji,j->ni", _attitude(t - dt / 2.0, segs), np.array([0.0, 0.0, -g]))
    return body + earth_part, f_b * dt, C_b


def _temperature(t: Array, executed: tuple[Segment, ...], plan: CalibrationPlan, tau_s: float) -> Array:
    """Sensor temperature: lag behind the chamber setpoint, which steps at each plateau's soak start."""
    steps: list[tuple[float, float]] = []
    for s in executed:
        if not steps or s.setpoint_c != steps[-1][1]:
            steps.append((s.t_start_s - plan.settle_s - plan.soak_s, s.setpoint_c))
    out = np.full_like(t, 20.0)
    temp_at_step = 20.0
    for j, (t_step, setpoint) in enumerate(steps):
        t_next = steps[j + 1][0] if j + 1 < len(steps) else np.inf
        sel = (t > t_step) & (t <= t_next)
        out[sel] = setpoint + (temp_at_step - setpoint) * np.exp(-(t[sel] - t_step) / tau_s)
        temp_at_step = setpoint + (temp_at_step - setpoint) * math.exp(-(min(t_next, 1e12) - t_step) / tau_s)
    return out + SELF_HEATING_K


def _broken(segs: list[Segment], fault: str | None) -> tuple[list[Segment], list[Segment]]:
    """(scheduled, executed) segments for ``fault`` (:data:`FAULTS`)."""
    if fault is not None and fault not in FAULTS:
        raise ValueError(f"unknown fault {fault!r}; expected one of {', '.join(FAULTS)}")
    if fault is None or fault == "faulty-gyro-y":
        return segs, segs
    temps = sorted({s.setpoint_c for s in segs})
    middle = temps[len(temps) // 2]
    sched, exe = list(segs), list(segs)
    for k, s in enumerate(segs):
        if fault == "scale-x" and "/rate/x/" in s.name:
            sched[k] = dataclasses.replace(s, table_rate_rad_s=1.1 * s.table_rate_rad_s)
        elif fault == "missing-temperature" and s.setpoint_c == temps[-1]:
            exe[k] = dataclasses.replace(s, setpoint_c=temps[-2])
        elif fault == "swapped-axis" and s.setpoint_c == middle and "/rate/x/" in s.name:
            exe[k] = dataclasses.replace(s, euler_rad=tuple(e * DEG for e in FACES["+y"]))  # type: ignore[arg-type]
        elif fault == "wrong-rate" and s.name == f"T{middle:+g}/rate/z/+60":
            exe[k] = dataclasses.replace(s, table_rate_rad_s=0.9 * s.table_rate_rad_s)
    return sched, exe


def _truth(grade: ImuGrade, seed: int, fault: str | None) -> SensorTruth:
    truth = draw_sensor_truth(grade, random_streams(seed)["sensor_truth"])
    if fault != "faulty-gyro-y":
        return truth
    poly = truth.gyro.poly.copy()
    poly[1, 3] += 0.12
    return dataclasses.replace(truth, gyro=TriadTruth(truth.gyro.C_sb, truth.gyro.misalignment_rad, poly))


def _info(serial: str, grade: ImuGrade, lat_deg: float, h_m: float, field: MagneticField) -> SessionInfo:
    return SessionInfo(serial, "rate_table", lat_deg, h_m, float(earth.gravity(lat_deg * DEG, h_m)),
                       tuple(field.field_n_T()), 20.0,  # type: ignore[arg-type]
                       (grade.gyro_bias_instability_deg_s * DEG, grade.gyro_bias_corr_time_s),
                       (grade.accel_bias_instability_mg * 1e-3 * G0, grade.accel_bias_corr_time_s))


def session_toml(info: SessionInfo) -> str:
    """The text of ``session.toml`` (format: :mod:`seapath.calibration.fit`) for ``info``."""
    f = ", ".join(f"{x * 1e9:.3f}" for x in info.field_n_t or ())
    return (f'[session]\nserial = "{info.serial}"\nkind = "{info.kind}"\nlatitude_deg = {info.latitude_deg!r}\n'
            f"height_m = {info.height_m!r}\ngravity_m_s2 = {info.gravity!r}\nmagnetic_field_ned_nT = [{f}]\n"
            f"reference_temperature_C = {info.reference_temperature_c!r}\n\n[noise]\n"
            f"gyro_bias_instability_rad_s = {info.gyro_drift[0]!r}\ngyro_bias_corr_time_s = {info.gyro_drift[1]!r}\n"
            f"accel_bias_instability_m_s2 = {info.accel_drift[0]!r}\n"
            f"accel_bias_corr_time_s = {info.accel_drift[1]!r}\n")


def _write_imu(path: Path, t: Array, dth: Array, dv: Array, temp: Array, mag_t: Array, header: str) -> None:
    data = np.column_stack([t, dth, dv, temp, mag_t * 1e9])
    fmt = " ".join(["%.4f"] + ["%.12e"] * 6 + ["%.4f"] + ["%.3f"] * 3)
    np.savetxt(path, data, fmt=fmt, header=header + "\ncolumns: t dtheta_x dtheta_y dtheta_z dv_x dv_y dv_z "
               "temperature_C mag_x mag_y mag_z (s, rad, m/s, deg C, nT)", comments="# ")


def write_session(out_dir: str | Path, plan: CalibrationPlan = CalibrationPlan(), *, seed: int = 1,
                  noise_seed: int | None = None, grade: str | ImuGrade = "raw_mems", rate_hz: float = 10.0,
                  fault: str | None = None, thermal_tau_s: float | None = None, latitude_deg: float = 63.43,
                  height_m: float = 30.0, serial: str | None = None) -> SimulatedSession:
    """Simulate ``plan`` on a rate table for the sensor drawn from ``seed`` and write the session.

    ``noise_seed`` (default ``seed``) seeds the noise only: the same sensor, an independent session.
    """
    g = grade if isinstance(grade, ImuGrade) else GRADES[grade]
    truth = _truth(g, seed, fault)
    sched, exe = _broken(plan_segments(plan, T0_S), fault)
    dt = 1.0 / rate_hz
    t = T0_S + dt * np.arange(1, int(round((exe[-1].t_end_s + plan.settle_s - T0_S) * rate_hz)) + 1)
    field = MagneticField()
    info = _info(serial or f"SIM-{seed:04d}", g, latitude_deg, height_m, field)
    dth, dv, C_nb = _increments(t, dt, tuple(exe), earth.earth_rate_n(latitude_deg * DEG), info.gravity)
    temp = _temperature(t, tuple(exe), plan, thermal_tau_s or plan.soak_s / 5.0)
    model = ImuErrorModel(g, truth, rate_hz, field, random_streams(seed if noise_seed is None else noise_seed))
    m_th, m_dv, _, _ = model.measure(dth, dv, temp)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _write_imu(out / "imu.txt", t, m_th, m_dv, temp, model.magnetometer(C_nb),
               f"simulated calibration session: grade={g.name} seed={seed} noise_seed={noise_seed} fault={fault}")
    (out / "schedule.txt").write_text(schedule_text(sched), encoding="ascii")
    (out / "session.toml").write_text(session_toml(info), encoding="ascii")
    (out / "truth.json").write_text(json.dumps({"grade": g.name, "seed": seed, "fault": fault,
                                                "fault_description": FAULTS.get(fault or "", ""),
                                                "sensor_truth": truth.to_dict()}, indent=1) + "\n")
    return SimulatedSession(out, truth, len(t), tuple(sched), tuple(exe))


def write_swing_session(out_dir: str | Path, *, seed: int = 1, noise_seed: int | None = None,
                        grade: str = "raw_mems", rate_hz: float = 10.0, duration_s: float = 240.0,
                        turn_rate_deg_s: float = 3.0, roll_amplitude_deg: float = 5.0,
                        pitch_amplitude_deg: float = 3.0) -> SimulatedSession:
    """A ship's swing: steady turns through ``duration * rate`` degrees while rolling and pitching.

    Writes imu.txt (increments from the attitude change, specific force of gravity only),
    attitude.txt (the exact reference attitude) and session.toml with kind "swing".
    """
    g = GRADES[grade]
    truth = draw_sensor_truth(g, random_streams(seed)["sensor_truth"])
    dt = 1.0 / rate_hz
    t = T0_S + dt * np.arange(0, int(round(duration_s * rate_hz)) + 1)
    roll = roll_amplitude_deg * DEG * np.sin(2 * np.pi * (t - T0_S) / 8.0)
    pitch = pitch_amplitude_deg * DEG * np.sin(2 * np.pi * (t - T0_S) / 6.5 + 1.0)
    heading = np.mod(turn_rate_deg_s * DEG * (t - T0_S), 2 * np.pi)
    C_nb = rotation.euler_to_dcm(roll, pitch, heading)
    field = MagneticField()
    model = ImuErrorModel(g, truth, rate_hz, field, random_streams(seed if noise_seed is None else noise_seed))
    dth = np.vstack([np.zeros((1, 3)), _rotvec(np.swapaxes(C_nb[:-1], 1, 2) @ C_nb[1:])])
    dv = np.einsum("nji,j->ni", C_nb, np.array([0.0, 0.0, -G0])) * dt
    temp = np.full_like(t, 20.0 + SELF_HEATING_K)
    m_th, m_dv, _, _ = model.measure(dth, dv, temp)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _write_imu(out / "imu.txt", t, m_th, m_dv, temp, model.magnetometer(C_nb),
               f"simulated swing: grade={grade} seed={seed} noise_seed={noise_seed}")
    np.savetxt(out / "attitude.txt", np.column_stack([t, np.degrees(np.c_[roll, pitch, heading])]),
               fmt="%.4f %.9f %.9f %.9f", header="reference attitude: t roll_deg pitch_deg heading_deg",
               comments="# ")
    info = dataclasses.replace(_info(f"SIM-{seed:04d}", g, 63.43, 0.0, field), kind="swing")
    (out / "session.toml").write_text(session_toml(info), encoding="ascii")
    (out / "truth.json").write_text(json.dumps({"grade": grade, "seed": seed, "sensor_truth": truth.to_dict()},
                                               indent=1) + "\n")
    return SimulatedSession(out, truth, len(t), (), ())
