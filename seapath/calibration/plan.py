"""Factory calibration, part 1: the plan, the schedule and the session files.

See :mod:`seapath.calibration.fit` for the procedure (seed paper section 5) and the session
directory format; this module builds the rate/temperature plan, reads and writes the
schedule, reads session directories and cuts the IMU record into segments.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from seapath.errors import ConfigError, InputFormatError, SeapathError
from seapath.fusion import DEG, calfit, earth, rotation
from seapath.io.textfiles import ImuColumns, read_imu

Array = NDArray[np.float64]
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
    lines = ["# seapath calibration schedule (seapath/calibration/fit.py): one segment per line",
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
    imu = read_imu(d / "imu.txt", max_gap_s=1e9, motion_limits=False)    # repositioning between segments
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
