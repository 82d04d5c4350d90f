"""``seapath calibrate``: the factory calibration procedure of the seed paper, section 5.

Problem: guide the burn-in (a plan that makes all 30 parameters per triad observable),
read the recorded session, fit the a-priori compensation (:mod:`seapath.fusion.calfit`),
use the residues for quality control (operator errors, faulty sensors) and write the
calibration file the MRU core loads (:mod:`seapath.calibration.calfile`).

Session directory (written by the rate-table software, or by :mod:`seapath.sim.calsession`):

* ``session.toml``: ``[session]`` serial, kind (``rate_table`` or ``swing``), latitude_deg,
  height_m, gravity_m_s2 (default: normal gravity there), magnetic_field_ned_nT (local field),
  reference_temperature_C; ``[noise]`` the sensor specification used in the weights:
  gyro_bias_instability_rad_s, gyro_bias_corr_time_s, accel_bias_instability_m_s2,
  accel_bias_corr_time_s (the white noise is measured from the data).
* ``imu.txt``: the replay format with temperature (and magnetometer) columns.
* ``schedule.txt`` (rate_table): one segment per line,
  ``name t_start_s t_end_s setpoint_C roll_deg pitch_deg yaw_deg table_rate_deg_s``:
  the IMU attitude in the table's level frame (NED) at ``t_start``; the table turns about
  the local vertical (+ clockwise seen from above), so the commanded rate in body axes is
  ``table_rate * (third row of C_nb)`` and the Earth rate the table senses follows.
* ``attitude.txt`` (swing): ``t roll_deg pitch_deg heading_deg``, the reference attitude.

Assumptions: the IMU sits on the table axis; time spans between segments are ignored.
"""
from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray

from seapath.calibration.calfile import dump_calibration, load_calibration
from seapath.errors import SeapathError
from seapath.fusion import DEG, G0, calfit, rotation
from seapath.fusion.calibration import ImuCalibration, MagCalibration, TriadCalibration
from seapath.sim import calsession

Array = NDArray[np.float64]

from seapath.calibration.plan import (  # noqa: F401 - the plan and session API, re-exported
    SCHEDULE_COLUMNS,
    FACES,
    CORNER_PITCH_DEG,
    MIN_SAMPLES,
    Segment,
    CalibrationPlan,
    Requirements,
    plan_segments,
    schedule_text,
    plan_text,
    read_schedule,
    SessionInfo,
    read_session_info,
    Session,
    read_session,
    SegmentSamples,
    assign_samples,
    TableData,
    table_data,
)


# ---------------------------------------------------------------- fitting a session

@dataclass(frozen=True)
class Finding:
    """One quality-control result: ``where`` names the triad/axis/segment."""

    severity: str          # "error": the session fails; "warning"
    where: str
    message: str

    def __str__(self) -> str:
        return f"{self.severity.upper()}: {self.where}: {self.message}"


@dataclass(frozen=True)
class SessionFit:
    """All results of ``seapath calibrate fit``."""

    session: Session
    data: TableData | None
    gyro: calfit.TriadFit | None
    accel: calfit.TriadFit | None
    mag: calfit.MagFit | None
    mag_sigma_t: Array
    calibration: ImuCalibration
    findings: tuple[Finding, ...] = field(default_factory=tuple)

    @property
    def passed(self) -> bool:
        return not any(f.severity == "error" for f in self.findings)


def fit_session(path: str | Path, base: ImuCalibration | None = None) -> SessionFit:
    """Read, fit and check a session: rate table (gyro, accel, mag) or swing (mag, on top of ``base``)."""
    session = read_session(path)
    if session.info.kind == "swing":
        return fit_swing(session, base or ImuCalibration(serial=session.info.serial))
    return fit_table(session, table_data(session))


def write_calibration(fit: SessionFit, out: str | Path) -> Path:
    """Write the calibration file and verify that :func:`load_calibration` reads back the same numbers."""
    p = Path(out)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(f"# factory calibration fitted by 'seapath calibrate fit' from {fit.session.path}\n"
                 + dump_calibration(fit.calibration), encoding="utf-8")
    back = load_calibration(p)
    for name in ("gyro", "accel"):
        a, b = getattr(fit.calibration, name), getattr(back, name)
        if not all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("bias", "scale", "nonlinearity", "angles")):
            raise SeapathError(f"{p}: [{name}] does not read back identically")
    m, n = fit.calibration.mag, back.mag
    if not (np.array_equal(m.soft_iron, n.soft_iron) and np.array_equal(m.hard_iron_t, n.hard_iron_t)):
        raise SeapathError(f"{p}: [mag] does not read back identically")
    return p


# ---------------------------------------------------------------- quality control

@dataclass(frozen=True)
class Limits:
    """Acceptance limits of one triad over the tested temperature range (a faulty sensor exceeds them)."""

    bias: float                 # |b(T)| [unit]
    scale: float                # |s(T)|, fraction
    misalignment_rad: float
    nonlinearity: float         # |n2 x + n3 x^2| at full scale, fraction of the reading


LIMITS = {"gyro": Limits(2.5 * DEG, 0.06, 3.0 * DEG, 0.2), "accel": Limits(0.08 * G0, 0.06, 3.0 * DEG, 0.01)}
"""About 6 sigma of a raw MEMS unit (:data:`seapath.sim.sensors.GRADES` ``raw_mems``) over -10..50 C."""
UNITS = {"gyro": "rad/s", "accel": "m/s^2"}
PARAM_UNITS = {"gyro": ("rad/s", "rad/s/K", "rad/s/K^2", "-", "1/K", "1/K^2", "s/rad", "s^2/rad^2", "rad", "rad"),
               "accel": ("m/s^2", "m/s^2/K", "m/s^2/K^2", "-", "1/K", "1/K^2", "s^2/m", "s^4/m^2", "rad", "rad")}
OUTLIER_SIGMA = 6.0
CHI2_PER_DOF_MAX = 3.0
TEMPERATURE_TOLERANCE_C = 3.0


def _noise(data: calfit.SegmentData, drift: tuple[float, float]) -> calfit.NoiseModel:
    return calfit.NoiseModel(calfit.white_sigma(data.m_s, data.counts), drift[0], drift[1])


def _n(count: int, word: str) -> str:
    return f"{count} {word}{'' if count == 1 else 's'}"


def _names(session: Session, samples: SegmentSamples, ks: NDArray[np.int64]) -> str:
    names = [session.segments[samples.kept[k]].name for k in ks]
    return ", ".join(names) if len(names) <= 4 else f"{names[0]}, {names[1]}, ... {names[-1]}"


def _check_temperatures(session: Session, data: TableData) -> list[Finding]:
    """Each segment's measured temperature against its setpoint; a whole plateau off is a missing step."""
    seg_t = data.gyro.means(data.gyro.temperature_c)
    setpoint = np.array([session.segments[k].setpoint_c for k in data.samples.kept])
    bad = np.abs(seg_t - setpoint) > TEMPERATURE_TOLERANCE_C
    out = []
    for sp in np.unique(setpoint[bad]):
        ks = np.flatnonzero(bad & (setpoint == sp))
        whole = len(ks) == int(np.sum(setpoint == sp))
        what = (f"temperature step {sp:g} C missing: all {len(ks)} segments" if whole
                else f"{_n(len(ks), 'segment')} ({_names(session, data.samples, ks)})")
        out.append(Finding("error", f"temperature {sp:g} C",
                           f"{what} scheduled at {sp:g} C measured {np.mean(seg_t[ks]):.1f} C "
                           f"(tolerance {TEMPERATURE_TOLERANCE_C:g} K): the chamber did not reach the setpoint"))
    return out


def _check_coverage(session: Session, data: TableData, req: Requirements = Requirements()) -> list[Finding]:
    """Segments without data, temperature plateaus, rate and gravity levels (observability)."""
    out = []
    if data.samples.empty:
        names = [session.segments[k].name for k in data.samples.empty]
        out.append(Finding("error", "schedule", f"{_n(len(names), 'segment')} without IMU data ({', '.join(names[:3])}"
                                                f"{' ...' if len(names) > 3 else ''}): recording incomplete"))
    plateaus = calfit.plateaus(data.gyro.means(data.gyro.temperature_c))
    span = plateaus[-1] - plateaus[0]
    if len(plateaus) < req.min_plateaus or span < req.min_span_c:
        listed = ", ".join(f"{p:.0f}" for p in plateaus)
        out.append(Finding("error", "temperature", f"{len(plateaus)} plateaus ({listed} C) spanning {span:.0f} K; "
                           f"the 2nd-order temperature terms and their check need >= {req.min_plateaus} "
                           f"spanning >= {req.min_span_c:g} K: temperature step(s) missing"))
    for name, dat, need, res in (("gyro", data.gyro, req.min_rate_levels, 0.02),
                                 ("accel", data.accel, req.min_accel_levels, 0.05)):
        ref = dat.means(dat.x_b)
        for i, axis in enumerate("xyz"):
            pos, neg = calfit.levels(ref[:, i], res), calfit.levels(-ref[:, i], res)
            if (name == "gyro" and min(pos, neg) < need) or (name == "accel" and pos + neg + 1 < need):
                out.append(Finding("error", f"{name} axis {axis}", f"only {pos} positive and {neg} negative input "
                                   "levels: scale, n2 and n3 are not separable (plan: rates both ways, faces, "
                                   "corners)"))
    return out


def _diagnosis(name: str, fit: calfit.TriadFit, dat: calfit.SegmentData, k: int) -> str:
    """Why segment ``k`` does not fit: compare the compensated measurement with the schedule."""
    ref = dat.means(dat.x_b)[k]
    est = fit.calibration.compensate(dat.means(dat.m_s)[k][None], dat.means(dat.temperature_c)[k:k + 1])[0]
    fmt = ", ".join
    text = (f"{name} residual ({fmt(f'{r:+.3g}' for r in fit.residual[k])}) {UNITS[name]} = "
            f"({fmt(f'{z:+.3g}' for z in fit.z[k])}) sigma; measured ({fmt(f'{x:+.4f}' for x in est)}), "
            f"scheduled ({fmt(f'{x:+.4f}' for x in ref)}) {UNITS[name]}")
    n_est, n_ref = np.linalg.norm(est), np.linalg.norm(ref)
    if n_ref > 0.01 and n_est > 0.01 and np.dot(est, ref) < math.cos(20 * DEG) * n_est * n_ref:
        wrong = "swapped axis or wrong mounting" if name == "gyro" else "wrong orientation in the schedule"
        return text + (f": the measured direction is body {calfit.nearest_axis(est)}, the schedule's "
                       f"{calfit.nearest_axis(ref)} ({wrong})")
    if n_ref > 0.01:
        wrong = "wrong commanded rate" if name == "gyro" else "wrong orientation"
        return text + f": the measured magnitude is {n_est / n_ref:.4f} of the scheduled ({wrong})"
    return text + ": a reference of zero does not fit (table not at rest?)"


def _check_segments(name: str, fit: calfit.TriadFit, dat: calfit.SegmentData, session: Session,
                    samples: SegmentSamples) -> list[Finding]:
    bad = np.flatnonzero(~fit.used | (np.max(np.abs(fit.z), axis=1) > OUTLIER_SIGMA))
    return [Finding("error", f"segment {session.segments[samples.kept[k]].name} (#{samples.kept[k] + 1})",
                    _diagnosis(name, fit, dat, int(k)) + ("; excluded from the fit" if not fit.used[k] else ""))
            for k in bad]


def _check_fit(name: str, fit: calfit.TriadFit, dat: calfit.SegmentData) -> list[Finding]:
    """Residue statistics, observability and the acceptance limits of the parameters."""
    out = []
    if fit.unobservable:
        out.append(Finding("error", name, f"parameters not determined by the session: {', '.join(fit.unobservable)}"))
    lim, temps = LIMITS[name], dat.means(dat.temperature_c)[fit.used]
    full = np.max(np.abs(dat.x_b @ fit.calibration.C_sb.T), axis=0)
    ext = calfit.parameter_extremes(fit.params, (float(temps.min()), float(temps.max())), full,
                                    fit.calibration.t_ref_c)
    for i, axis in enumerate("xyz"):
        where = f"{name} axis {axis}"
        if fit.chi2[i] > CHI2_PER_DOF_MAX * fit.dof[i]:
            out.append(Finding("error", where, f"chi-square per degree of freedom {fit.chi2[i] / fit.dof[i]:.2f} "
                               f"(expected ~1): residues exceed the sensor noise (faulty sensor or electronics, "
                               f"or a noise specification in session.toml that is too optimistic)"))
        for key, value, limit, unit in (("bias", ext["bias"][i], lim.bias, UNITS[name]),
                                        ("scale error", ext["scale"][i], lim.scale, ""),
                                        ("non-linearity at full scale", ext["nonlinearity"][i], lim.nonlinearity, ""),
                                        ("misalignment", np.max(np.abs(fit.params[i, 8:])) / DEG,
                                         lim.misalignment_rad / DEG, "deg")):
            if abs(value) > limit:
                show = (f"{value:+.2%} (limit {limit:.2%})" if not unit else f"{value:+.4g} {unit} (limit {limit:.4g})")
                out.append(Finding("error", where, f"{key} {show} over the tested temperatures: faulty sensor, "
                                   f"or wrong commanded {'rates' if name == 'gyro' else 'orientations'} for the "
                                   f"{axis}-axis segments in the schedule"))
    return out


def _fit_mag(session: Session, data: TableData) -> tuple[calfit.MagFit | None, Array, list[Finding]]:
    """Soft and hard iron from the rotations and static positions; noise from the static segments."""
    if not (np.all(np.isfinite(data.mag_t)) and np.all(np.isfinite(data.mag_ref_b_t))):
        what = "no magnetometer data" if not np.all(np.isfinite(data.mag_t)) else "no magnetic_field_ned_nT"
        return None, np.full(3, math.nan), [Finding("warning", "mag", f"{what}: [mag] left as identity")]
    counts = data.samples.counts
    static = np.array([session.segments[k].table_rate_rad_s == 0.0 for k in data.samples.kept])
    if static.any():
        sigma = calfit.white_sigma(data.mag_t[np.repeat(static, counts)], counts[static])
    else:
        sigma = np.sqrt(np.mean(calfit.fit_magnetometer(data.mag_ref_b_t, data.mag_t, np.ones(3)).residual ** 2, 0))
    fit, used, z = calfit.fit_magnetometer_robust(data.mag_ref_b_t, data.mag_t, sigma, counts, OUTLIER_SIGMA)
    bad = np.flatnonzero(~used | (z > OUTLIER_SIGMA))
    if not bad.size:
        return fit, sigma, []
    worst = int(bad[np.argmax(z[bad])])
    return fit, sigma, [Finding("error", "mag", f"{_n(bad.size, 'segment')} ({_names(session, data.samples, bad)}) "
                                f"not fitted (worst {session.segments[data.samples.kept[worst]].name}: chi-square "
                                f"{z[worst]:.0f} sigma above the noise): the field does not follow the scheduled "
                                f"attitude (wrong orientation or table rate in the schedule, or a magnetic "
                                f"disturbance); {int((~used).sum())} excluded")]


def fit_table(session: Session, data: TableData) -> SessionFit:
    """Gyro and accelerometer (30 parameters each) and magnetometer fits of a rate-table session, checked."""
    info, t_ref = session.info, session.info.reference_temperature_c
    gyro = calfit.fit_triad_robust(data.gyro, _noise(data.gyro, info.gyro_drift), t_ref, outlier_sigma=OUTLIER_SIGMA)
    accel = calfit.fit_triad_robust(data.accel, _noise(data.accel, info.accel_drift), t_ref,
                                    outlier_sigma=OUTLIER_SIGMA)
    mag, mag_sigma, findings = _fit_mag(session, data)
    findings = _check_temperatures(session, data) + _check_coverage(session, data) + findings
    for name, fit, dat in (("gyro", gyro, data.gyro), ("accel", accel, data.accel)):
        findings += _check_segments(name, fit, dat, session, data.samples) + _check_fit(name, fit, dat)
    if mag is not None and mag.unobservable:
        findings.append(Finding("error", "mag", f"not determined: {', '.join(mag.unobservable)}"))
    mag_cal = (MagCalibration(TriadCalibration(t_ref_c=t_ref), mag.hard_iron_t, mag.soft_iron) if mag is not None
               else MagCalibration(TriadCalibration(t_ref_c=t_ref)))
    cal = ImuCalibration(info.serial, gyro.calibration, accel.calibration, mag_cal)
    return SessionFit(session, data, gyro, accel, mag, mag_sigma, cal, tuple(findings))


def fit_swing(session: Session, base: ImuCalibration) -> SessionFit:
    """Vessel soft and hard iron from a swing; what the swing does not determine stays at ``base``."""
    imu, att = session.imu, session.attitude
    assert att is not None
    inside = (imu.t >= att[0, 0]) & (imu.t <= att[-1, 0])
    t = imu.t[inside]
    heading = np.interp(t, att[:, 0], np.unwrap(att[:, 3]))
    C_nb = rotation.euler_to_dcm(np.interp(t, att[:, 0], att[:, 1]), np.interp(t, att[:, 0], att[:, 2]), heading)
    b_ref = np.einsum("nji,j->ni", C_nb, np.array(session.info.field_n_t))
    m = imu.mag[inside]
    prior = (base.mag.soft_iron, base.mag.hard_iron_t)
    first = calfit.fit_magnetometer(b_ref, m, np.ones(3), *prior)
    sigma = np.sqrt(np.mean(first.residual**2, axis=0) * len(m) / np.maximum(first.dof, 1))
    fit = calfit.fit_magnetometer(b_ref, m, sigma, *prior)
    findings = [Finding("warning", "mag", f"the swing determines only combinations of {', '.join(fit.unobservable)}"
                                          f" (each a+b): the rest stays at the base calibration (least squares)")
                ] if fit.unobservable else []
    mag = MagCalibration(base.mag.triad, fit.hard_iron_t, fit.soft_iron)
    cal = ImuCalibration(base.serial if base.serial != "identity" else session.info.serial, base.gyro, base.accel, mag)
    return SessionFit(session, None, None, None, fit, sigma, cal, tuple(findings))


# ---------------------------------------------------------------- report

def _triad_text(name: str, fit: calfit.TriadFit, session: Session, samples: SegmentSamples) -> list[str]:
    u = UNITS[name]
    hist = " ".join(f"{c / max(fit.dof.sum(), 1):.4g}" for c in fit.chi2_history)
    lines = [f"{name} [{u}]: {len(fit.chi2_history)} passes of (b) LSQ1 + (c) LSQ2, chi2/dof per pass {hist}; "
             f"joint step {fit.joint_step_sigma:.2g} sigma; {int(fit.used.sum())} of {len(fit.used)} segments used",
             "  axis  chi2/dof  rms residual   worst segment"]
    for i, axis in enumerate("xyz"):
        k = int(np.argmax(np.where(fit.used, np.abs(fit.z[:, i]), -1.0)))
        rms = float(np.sqrt(np.mean(fit.residual[fit.used, i] ** 2)))
        lines.append(f"  {axis}     {fit.chi2[i] / max(fit.dof[i], 1):8.3f}  {rms:12.3e}   "
                     f"{session.segments[samples.kept[k]].name} ({fit.z[k, i]:+.2f} sigma)")
    lines.append("  param  unit      " + "".join(f"{a:>26s}" for a in "xyz"))
    for j, p in enumerate(calfit.PARAMS):
        cells = "".join(f"{fit.params[i, j]:>+13.5e} +-{fit.sigma[i, j]:9.2e} " for i in range(3))
        lines.append(f"  {p:5s}  {PARAM_UNITS[name][j]:10s}{cells}")
    return lines


def report_text(fit: SessionFit) -> str:
    """The human-readable fit report: parameters with sigmas, residue statistics, findings."""
    s = fit.session
    lines = [f"session {s.path}: serial {s.info.serial}, kind {s.info.kind}, {len(s.imu)} IMU samples"]
    if fit.data is not None:
        temps = calfit.plateaus(fit.data.gyro.means(fit.data.gyro.temperature_c))
        lines.append(f"{len(fit.data.samples.kept)} of {len(s.segments)} segments with data; temperature plateaus "
                     + ", ".join(f"{x:.1f}" for x in temps) + " C")
        for name in ("gyro", "accel"):
            lines += _triad_text(name, getattr(fit, name), s, fit.data.samples)
    if fit.mag is not None:
        m = fit.mag
        how = "from the static segments" if fit.data is not None else "from the residuals: chi2/dof = 1 by construction"
        lines.append(f"mag [T]: chi2/dof {', '.join(f'{c / d:.3f}' for c, d in zip(m.chi2, m.dof))}; "
                     f"noise {', '.join(f'{x:.3g}' for x in fit.mag_sigma_t)} T per sample ({how})")
        for i, axis in enumerate("xyz"):
            row = "  ".join(f"{m.soft_iron[i, j]:+.6f}+-{m.sigma_soft_iron[i, j]:.1e}" for j in range(3))
            lines.append(f"  S[{axis}] {row}   h {m.hard_iron_t[i]:+.4e} +-{m.sigma_hard_iron_t[i]:.1e}")
    errors = sum(f.severity == "error" for f in fit.findings)
    lines.append(f"quality control: {'PASSED' if fit.passed else 'FAILED'} ({errors} errors, "
                 f"{len(fit.findings) - errors} warnings)")
    return "\n".join(lines + [f"  {f}" for f in fit.findings]) + "\n"


def report_dict(fit: SessionFit) -> dict[str, object]:
    """Machine-readable report (JSON-friendly): parameters, sigmas, residues per segment, findings."""
    out: dict[str, object] = {"session": str(fit.session.path), "serial": fit.session.info.serial,
                              "passed": fit.passed, "findings": [vars(f) for f in fit.findings]}
    for name in ("gyro", "accel"):
        t = getattr(fit, name)
        if t is not None and fit.data is not None:
            names = [fit.session.segments[k].name for k in fit.data.samples.kept]
            out[name] = {"params": dict(zip(calfit.PARAMS, t.params.T.tolist())),
                         "sigma": dict(zip(calfit.PARAMS, t.sigma.T.tolist())),
                         "chi2": t.chi2.tolist(), "dof": t.dof.tolist(), "chi2_history": list(t.chi2_history),
                         "segments": [{"name": n, "used": bool(u), "residual": r.tolist(), "z": z.tolist()}
                                      for n, u, r, z in zip(names, t.used, t.residual, t.z)]}
    if fit.mag is not None:
        m = fit.mag
        out["mag"] = {"soft_iron": m.soft_iron.tolist(), "sigma_soft_iron": m.sigma_soft_iron.tolist(),
                      "hard_iron_T": m.hard_iron_t.tolist(), "sigma_hard_iron_T": m.sigma_hard_iron_t.tolist(),
                      "chi2": m.chi2.tolist(), "dof": m.dof.tolist(), "unobservable": list(m.unobservable)}
    return out


# ---------------------------------------------------------------- command

def _plan_command(args: argparse.Namespace, out: IO[str], err: IO[str]) -> int:
    out.write(plan_text())
    if args.out:
        Path(args.out).write_text(schedule_text(plan_segments()), encoding="utf-8")
        err.write(f"wrote {args.out}\n")
    return 0


def _simulate_command(args: argparse.Namespace, out: IO[str], err: IO[str]) -> int:
    if args.fault is not None and args.fault not in calsession.FAULTS:
        raise SeapathError(f"--fault: expected one of {', '.join(calsession.FAULTS)}, found {args.fault!r}")
    sim = (calsession.write_swing_session(args.out, seed=args.seed) if args.swing
           else calsession.write_session(args.out, seed=args.seed, fault=args.fault))
    err.write(f"wrote {sim.n_samples} IMU samples to {sim.out_dir}; fit with:\n"
              f"  seapath calibrate fit --input {sim.out_dir} --out {sim.out_dir / 'calibration.toml'}\n")
    return 0


def _fit_command(args: argparse.Namespace, out: IO[str], err: IO[str]) -> int:
    fit = fit_session(args.input, load_calibration(args.base) if args.base else None)
    out.write(report_text(fit))
    if args.report:
        Path(args.report).write_text(json.dumps(report_dict(fit), indent=1) + "\n", encoding="utf-8")
    if fit.passed or args.force:
        path = write_calibration(fit, args.out or Path("config") / f"calibration-{fit.calibration.serial}.toml")
        err.write(f"wrote {path} (read back by seapath.calibration.calfile.load_calibration: identical)\n")
    else:
        err.write("quality control failed: calibration file not written (--force writes it anyway)\n")
    return 0 if fit.passed else 1


def run_command(args: argparse.Namespace, out: IO[str], err: IO[str]) -> int:
    """``seapath calibrate plan|fit|simulate`` for parsed ``args`` (see :mod:`seapath.cli`): the exit status.

    0: done; 1: the session failed quality control; errors raise :class:`SeapathError`.
    """
    commands = {"plan": _plan_command, "simulate": _simulate_command, "fit": _fit_command}
    return commands[args.calibrate_command](args, out, err)
