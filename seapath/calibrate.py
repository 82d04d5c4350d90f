"""``seapath calibrate``: the factory calibration procedure of the seed paper, section 5.

Problem: guide the burn-in (a plan that makes all 30 parameters per triad observable),
read the recorded session, fit the a-priori compensation (:mod:`seapath.fusion.calfit`),
use the residues for quality control (operator errors, faulty sensors) and write the
calibration file the MRU core loads (:mod:`seapath.calfile`).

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
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray

from .calfile import dump_calibration, load_calibration
from .errors import ConfigError, InputFormatError, SeapathError
from .fusion import calfit, earth, rotation
from .fusion.calibration import ImuCalibration, MagCalibration, TriadCalibration
from .io.textfiles import ImuColumns, read_imu

Array = NDArray[np.float64]
DEG = math.pi / 180.0
SCHEDULE_COLUMNS = "name t_start_s t_end_s setpoint_C roll_deg pitch_deg yaw_deg table_rate_deg_s".split()
FACES = {"+x": (0.0, -90.0, 0.0), "-x": (0.0, 90.0, 0.0), "+y": (90.0, 0.0, 0.0), "-y": (-90.0, 0.0, 0.0),
         "+z": (0.0, 0.0, 0.0), "-z": (180.0, 0.0, 0.0)}
"""Static faces: the named body axis points down; (roll, pitch, yaw) deg."""
CORNER_PITCH_DEG = math.degrees(math.asin(1.0 / math.sqrt(3.0)))
MIN_SAMPLES = 5


# ---------------------------------------------------------------- plan and schedule

@dataclass(frozen=True)
class Segment:
    """One schedule line: the table holds ``table_rate`` about the vertical from the start attitude."""

    name: str
    t_start_s: float
    t_end_s: float
    setpoint_c: float
    euler_rad: tuple[float, float, float]
    table_rate_rad_s: float

    @property
    def C_nb0(self) -> Array:
        return rotation.euler_to_dcm(*self.euler_rad)

    @property
    def rate_b(self) -> Array:
        """Commanded table rate in body axes [rad/s] (Earth rate not included)."""
        return self.table_rate_rad_s * self.C_nb0[2]


@dataclass(frozen=True)
class CalibrationPlan:
    """The burn-in schedule: temperature plateaus, rate magnitudes, timing [s]."""

    temperatures_c: tuple[float, ...] = (-10.0, 5.0, 20.0, 35.0, 50.0)
    rates_deg_s: tuple[float, ...] = (5.0, 20.0, 60.0, 150.0)
    segment_s: float = 30.0
    settle_s: float = 5.0
    soak_s: float = 1800.0


@dataclass(frozen=True)
class Requirements:
    """What a session must cover for every parameter to be observable and checked."""

    min_plateaus: int = 4
    min_span_c: float = 40.0
    min_rate_levels: int = 3          # per axis and direction
    min_accel_levels: int = 5         # distinct gravity components per axis


def _static_positions() -> list[tuple[str, tuple[float, float, float]]]:
    out = [(f"static/{k}", v) for k, v in FACES.items()]
    for sx in (1, -1):
        for sy in (1, -1):
            for sz in (1, -1):
                name = "static/c" + "".join("+" if s > 0 else "-" for s in (sx, sy, sz))
                roll = math.degrees(math.atan2(sy, sz))
                out.append((name, (roll, -sx * CORNER_PITCH_DEG, 0.0)))
    return [(n, (r, p, 90.0 * (i % 4))) for i, (n, (r, p, _)) in enumerate(out)]


def _plateau(plan: CalibrationPlan, temp: float, t: float) -> tuple[list[Segment], float]:
    steps: list[tuple[str, tuple[float, float, float], float]] = []
    for axis in "xyz":
        for rate in plan.rates_deg_s:
            for sign in (1.0, -1.0):
                steps.append((f"rate/{axis}/{sign * rate:+g}", FACES["+" + axis], sign * rate))
    steps += [(name, euler, 0.0) for name, euler in _static_positions()]
    out = []
    for name, euler, rate in steps:
        t += plan.settle_s
        out.append(Segment(f"T{temp:+g}/{name}", t, t + plan.segment_s, temp,
                           tuple(e * DEG for e in euler), rate * DEG))  # type: ignore[arg-type]
        t += plan.segment_s
    return out, t


def plan_segments(plan: CalibrationPlan = CalibrationPlan(), t0_s: float = 0.0) -> list[Segment]:
    """The schedule of ``plan`` starting at ``t0_s``: per plateau a soak, the rates, the static positions."""
    out: list[Segment] = []
    t = t0_s
    for temp in plan.temperatures_c:
        segs, t = _plateau(plan, temp, t + plan.soak_s)
        out += segs
    return out


def schedule_text(segments: list[Segment]) -> str:
    """The schedule file (format in the module docstring)."""
    lines = ["# seapath calibration schedule (seapath/calibrate.py): one segment per line",
             "# attitude: IMU in the table's level frame (NED) at t_start; the table turns about the local",
             "# vertical, + clockwise seen from above",
             "# columns: " + " ".join(SCHEDULE_COLUMNS)]
    for s in segments:
        r, p, y = (x / DEG for x in s.euler_rad)
        lines.append(f"{s.name} {s.t_start_s:.3f} {s.t_end_s:.3f} {s.setpoint_c:g} {r:.6f} {p:.6f} {y:.6f} "
                     f"{s.table_rate_rad_s / DEG:.6f}")
    return "\n".join(lines) + "\n"


def plan_text(plan: CalibrationPlan = CalibrationPlan()) -> str:
    """What ``seapath calibrate plan`` prints: why each step is needed, then the schedule."""
    segs = plan_segments(plan)
    temps = ", ".join(f"{t:g}" for t in plan.temperatures_c)
    rates = ", ".join(f"{r:g}" for r in plan.rates_deg_s)
    hours = (segs[-1].t_end_s - segs[0].t_start_s + plan.soak_s) / 3600.0
    why = f"""\
Factory calibration plan (seed paper section 5): {len(segs)} segments of {plan.segment_s:g} s, \
{len(plan.temperatures_c)} temperature plateaus, {hours:.1f} h.

1. Temperature plateaus {temps} C, each after a {plan.soak_s:g} s soak: f_c is 2nd order in
   temperature (b0 b1 b2, s0 s1 s2); three plateaus determine it, the others check it in the
   residues. Every rate and static step below is repeated on every plateau.
2. Rates about +x, +y and +z (that axis mounted vertical, pointing down) at {rates} deg/s in both
   directions: both directions separate bias and the even term n2 from scale and the odd term
   n3 (linearity errors are symmetric about zero rate, hence the 3rd-order term); several
   magnitudes separate scale from n3. A rotation about one axis shows on the other two axes
   as cross-coupling: the 6 angles of C_sb (LSQ2). The Earth rate the table senses is part of
   the reference.
3. Static positions: 6 faces (+-g on each axis) and 8 corners (+-g/sqrt(3) on all three):
   accelerometer bias, scale, n2 and n3 over five input levels per axis, and its 6 angles from
   gravity on the other axes (gravity magnitude known). The gyros see only Earth rate there.
4. Magnetometer: the rotations sweep the field through full circles in three planes and the
   static positions add 14 directions: soft iron (9) and hard iron (3). The vessel's own hard
   and soft iron need a swing after installation (session kind "swing").

Fit: seapath calibrate fit --input SESSION --out config/calibration-<serial>.toml
"""
    return why + "\n" + schedule_text(segs)


def _fail(source: str, line: int, raw: str, message: str) -> InputFormatError:
    return InputFormatError(message, source, line, raw)


def _parse_schedule_line(tokens: list[str], source: str, number: int, raw: str) -> Segment:
    if len(tokens) != len(SCHEDULE_COLUMNS):
        raise _fail(source, number, raw, f"expected {len(SCHEDULE_COLUMNS)} columns "
                                         f"({' '.join(SCHEDULE_COLUMNS)}), found {len(tokens)}")
    try:
        v = [float(x) for x in tokens[1:]]
    except ValueError:
        raise _fail(source, number, raw, "expected numbers after the segment name") from None
    if not all(math.isfinite(x) for x in v) or v[1] <= v[0]:
        raise _fail(source, number, raw, "expected finite numbers and t_end_s > t_start_s")
    return Segment(tokens[0], v[0], v[1], v[2], (v[3] * DEG, v[4] * DEG, v[5] * DEG), v[6] * DEG)


def read_schedule(path: str | Path) -> list[Segment]:
    """Read a schedule file; segments must not overlap and must be in time order."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise InputFormatError(f"cannot read file: {e.strerror}", source) from None
    out: list[Segment] = []
    for number, raw in enumerate(text.splitlines(), 1):
        tokens = raw.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        seg = _parse_schedule_line(tokens, source, number, raw)
        if out and seg.t_start_s < out[-1].t_end_s:
            raise _fail(source, number, raw, f"expected t_start_s >= {out[-1].t_end_s} (end of the previous "
                                             f"segment), found {seg.t_start_s}")
        out.append(seg)
    if not out:
        raise InputFormatError("expected at least one segment, found none", source)
    return out


# ---------------------------------------------------------------- session files

@dataclass(frozen=True)
class SessionInfo:
    """``session.toml``: location, local gravity and field, and the noise specification."""

    serial: str
    kind: str
    latitude_deg: float
    height_m: float = 0.0
    gravity_m_s2: float = math.nan
    field_n_t: tuple[float, float, float] | None = None    # local field NED [T]; None: no magnetometer fit
    reference_temperature_c: float = 20.0
    gyro_drift: tuple[float, float] = (0.0, 300.0)         # bias instability rad/s, correlation time s
    accel_drift: tuple[float, float] = (0.0, 300.0)        # m/s^2, s

    @property
    def gravity(self) -> float:
        """Local gravity [m/s^2]: the stated one, else normal gravity at the latitude and height."""
        if math.isfinite(self.gravity_m_s2):
            return self.gravity_m_s2
        return float(earth.gravity(self.latitude_deg * DEG, self.height_m))


_KEYS = {"session": {"serial": str, "kind": str, "latitude_deg": float, "height_m": float, "gravity_m_s2": float,
                     "magnetic_field_ned_nT": list, "reference_temperature_C": float},
         "noise": {"gyro_bias_instability_rad_s": float, "gyro_bias_corr_time_s": float,
                   "accel_bias_instability_m_s2": float, "accel_bias_corr_time_s": float}}


def _session_tables(p: Path) -> tuple[dict, dict]:
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise ConfigError(f"{p}: cannot read: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML: {e}") from None
    for section, table in data.items():
        if section not in _KEYS or not isinstance(table, dict):
            raise ConfigError(f"{p}: [{section}]: unknown section (expected [session], [noise])")
        for key, value in table.items():
            kind = _KEYS[section].get(key)
            if kind is None:
                raise ConfigError(f"{p}: [{section}] {key}: unknown key (known: {', '.join(_KEYS[section])})")
            if isinstance(value, bool) or not isinstance(value, (int, float) if kind is float else kind):
                raise ConfigError(f"{p}: [{section}] {key}: expected {kind.__name__}, found {value!r}")
    return data.get("session", {}), data.get("noise", {})


def read_session_info(path: str | Path) -> SessionInfo:
    """Read ``session.toml``; errors name the file, section and key."""
    p = Path(path)
    s, n = _session_tables(p)
    if s.get("kind", "rate_table") not in ("rate_table", "swing"):
        raise ConfigError(f"{p}: [session] kind: expected 'rate_table' or 'swing', found {s['kind']!r}")
    if "latitude_deg" not in s:
        raise ConfigError(f"{p}: [session] latitude_deg: required (the Earth rate the table senses depends on it)")
    field_nt = s.get("magnetic_field_ned_nT")
    if field_nt is not None and (len(field_nt) != 3 or not all(isinstance(x, (int, float)) for x in field_nt)):
        raise ConfigError(f"{p}: [session] magnetic_field_ned_nT: expected [N, E, D] in nT, found {field_nt!r}")
    return SessionInfo(s.get("serial", p.parent.name), s.get("kind", "rate_table"), float(s["latitude_deg"]),
                       float(s.get("height_m", 0.0)), float(s.get("gravity_m_s2", math.nan)),
                       None if field_nt is None else tuple(x * 1e-9 for x in field_nt),  # type: ignore[arg-type]
                       float(s.get("reference_temperature_C", 20.0)),
                       (float(n.get("gyro_bias_instability_rad_s", 0.0)),
                        float(n.get("gyro_bias_corr_time_s", 300.0))),
                       (float(n.get("accel_bias_instability_m_s2", 0.0)),
                        float(n.get("accel_bias_corr_time_s", 300.0))))


@dataclass(frozen=True)
class Session:
    """A calibration session read from its directory."""

    path: Path
    info: SessionInfo
    imu: ImuColumns
    segments: tuple[Segment, ...] = ()
    attitude: Array | None = None          # swing: (N, 4) t, roll, pitch, heading [s, rad]


def read_session(path: str | Path) -> Session:
    """Read a session directory (format in the module docstring)."""
    d = Path(path)
    if not d.is_dir():
        raise SeapathError(f"{d}: expected a calibration session directory (session.toml, imu.txt, schedule.txt)")
    info = read_session_info(d / "session.toml")
    imu = read_imu(d / "imu.txt", max_gap_s=1e9)
    if not np.all(np.isfinite(imu.temperature)):
        raise InputFormatError("expected the 11-column IMU format with temperature_C (section 5 needs "
                               "the sensor temperature), found 7 columns", str(d / "imu.txt"))
    if info.kind == "swing":
        if info.field_n_t is None:
            raise ConfigError(f"{d / 'session.toml'}: [session] magnetic_field_ned_nT: required for a swing")
        return Session(d, info, imu, attitude=_read_attitude(d / "attitude.txt"))
    return Session(d, info, imu, tuple(read_schedule(d / "schedule.txt")))


def _read_attitude(path: Path) -> Array:
    try:
        a = np.loadtxt(path, comments="#", ndmin=2)
    except (OSError, ValueError) as e:
        raise InputFormatError(f"expected rows 't roll_deg pitch_deg heading_deg': {e}", str(path)) from None
    if a.shape[1] != 4 or not np.all(np.isfinite(a)) or np.any(np.diff(a[:, 0]) <= 0):
        raise InputFormatError("expected 4 finite columns (t roll_deg pitch_deg heading_deg), t increasing",
                               str(path))
    return np.column_stack([a[:, 0], np.radians(a[:, 1:])])


# ---------------------------------------------------------------- samples of the segments

@dataclass(frozen=True)
class SegmentSamples:
    """Sample indices (M,) of the segments with data, concatenated; ``kept`` schedule indices (K,)."""

    index: NDArray[np.int64]
    counts: NDArray[np.int64]
    span_s: Array
    kept: NDArray[np.int64]
    empty: tuple[int, ...]


def assign_samples(t: Array, segments: tuple[Segment, ...]) -> SegmentSamples:
    """Samples whose interval ``(t_prev, t]`` lies inside a segment's span."""
    parts, empty = calfit.segment_samples(t, np.array([(s.t_start_s, s.t_end_s) for s in segments]), MIN_SAMPLES)
    if not parts:
        raise SeapathError("no schedule segment has IMU data: the schedule's times do not match imu.txt")
    kept = np.setdiff1d(np.arange(len(segments)), empty)
    return SegmentSamples(np.concatenate(parts), np.array([len(p) for p in parts]),
                          np.array([(t[p[0] - 1], t[p[-1]]) for p in parts]), kept, tuple(empty))


@dataclass(frozen=True)
class TableData:
    """What the fits need from a rate-table session."""

    samples: SegmentSamples
    gyro: calfit.SegmentData
    accel: calfit.SegmentData
    mag_ref_b_t: Array
    mag_t: Array


def table_data(session: Session) -> TableData:
    """Per-sample measured rates, specific forces, fields and their references."""
    imu, info = session.imu, session.info
    ss = assign_samples(imu.t, session.segments)
    seg_of = np.repeat(ss.kept, ss.counts)
    segs = session.segments
    C0 = np.stack([segs[k].C_nb0 for k in ss.kept])[np.repeat(np.arange(len(ss.kept)), ss.counts)]
    rate = np.array([segs[k].table_rate_rad_s for k in seg_of])
    t0 = np.array([segs[k].t_start_s for k in seg_of])
    i = ss.index
    field_n = np.full(3, math.nan) if info.field_n_t is None else np.array(info.field_n_t)
    w_b, f_b, b_b = calfit.table_reference(C0, rate, t0, imu.t[i - 1], imu.t[i],
                                           earth.earth_rate_n(info.latitude_deg * DEG), info.gravity, field_n)
    dt = (imu.t[i] - imu.t[i - 1])[:, None]
    temp = imu.temperature[i]
    gyro = calfit.SegmentData(w_b, imu.dtheta[i] / dt, temp, ss.counts, ss.span_s)
    accel = calfit.SegmentData(f_b, imu.dv[i] / dt, temp, ss.counts, ss.span_s)
    return TableData(ss, gyro, accel, b_b, imu.mag[i])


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


LIMITS = {"gyro": Limits(2.5 * DEG, 0.06, 3.0 * DEG, 0.2), "accel": Limits(0.08 * 9.80665, 0.06, 3.0 * DEG, 0.01)}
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
    from .sim import calsession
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
        err.write(f"wrote {path} (read back by seapath.calfile.load_calibration: identical)\n")
    else:
        err.write("quality control failed: calibration file not written (--force writes it anyway)\n")
    return 0 if fit.passed else 1


def run_command(args: argparse.Namespace, out: IO[str], err: IO[str]) -> int:
    """``seapath calibrate plan|fit|simulate`` for parsed ``args`` (see :mod:`seapath.cli`): the exit status.

    0: done; 1: the session failed quality control; errors raise :class:`SeapathError`.
    """
    commands = {"plan": _plan_command, "simulate": _simulate_command, "fit": _fit_command}
    return commands[args.calibrate_command](args, out, err)
