"""The solution file: CSV with a header, one row per IMU epoch.

Columns (degrees, metres, m/s; heave + down at the IMU point)::

    t,lat,lon,h,vn,ve,vd,roll,pitch,heading,heave,
    heave_rate,sigma_roll,sigma_pitch,sigma_heading,sigma_horizontal,quality,status,health

``sigma_roll``/``sigma_pitch``/``sigma_heading`` are the 1-sigma attitude errors
about north, east and down in degrees (about the body axes for small tilts);
``sigma_horizontal`` is the horizontal position 1-sigma [m]; ``quality`` is the GGA
quality (0 invalid, 1/2/4/5 GNSS, 6 dead reckoning); ``status`` is the attitude
state (LEVELLING, ALIGNING, NOMINAL); ``health`` the solution's health state
(:mod:`seapath.service.health`: ABSENT, ALIGNING, NOMINAL, DEGRADED, INVALID; on the host
clock live, on sensor time in a replay). Unknown values are empty fields.

Then the motion columns (:mod:`seapath.fusion.lever`; metres, m/s, seconds; heave + down)::

    surge,sway,heave_period,heave_settled,surge_sway_settled,heave_adaptive,
    delayed_t,delayed_heave,delayed_heave_rate,delayed_surge,delayed_sway,
    heave_divergence,heave_divergence_alarm

``surge``/``sway`` at the IMU (+ forward, + starboard, level heading frame);
``heave_period`` the complementary filter's heave period; the flags are 0/1;
``delayed_*`` refer to the epoch ``delayed_t`` (= ``t`` minus the configured
delay), not to ``t``; ``heave_divergence`` is the RMS of real-time minus delayed
heave at ``delayed_t``. Last, per point (``cg`` first, then each
``[[monitoring_point]]`` by name): ``<name>_heave, <name>_heave_rate,
<name>_surge, <name>_sway, <name>_delayed_heave, <name>_delayed_heave_rate,
<name>_vn, <name>_ve, <name>_vd, <name>_lat, <name>_lon, <name>_h``
(degrees for lat/lon). :data:`COLUMNS` is the header with no monitoring point.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import TextIO

import numpy as np

from seapath.fusion import MG
from seapath.fusion.lever import POINT_QUANTITIES, MotionBlock, point_columns
from seapath.fusion.rotation import dcm_to_euler
from seapath.service.processor import SolutionBlock

BASE_COLUMNS = ("t", "lat", "lon", "h", "vn", "ve", "vd", "roll", "pitch", "heading", "heave", "heave_rate",
                "sigma_roll", "sigma_pitch", "sigma_heading", "sigma_horizontal", "quality", "status", "health")
TEXT_COLUMNS = ("status", "health")
_FORMATS = ("%.5f", "%.9f", "%.9f", "%.3f", "%.4f", "%.4f", "%.4f", "%.5f", "%.5f", "%.5f", "%.4f", "%.4f",
            "%.5f", "%.5f", "%.5f", "%.3f")
MOTION_COLUMNS = (("surge", "%.4f"), ("sway", "%.4f"), ("heave_period", "%.2f"), ("heave_settled", "%d"),
                  ("surge_sway_settled", "%d"), ("heave_adaptive", "%d"), ("delayed_t", "%.5f"),
                  ("delayed_heave", "%.4f"), ("delayed_heave_rate", "%.4f"), ("delayed_surge", "%.4f"),
                  ("delayed_sway", "%.4f"), ("heave_divergence", "%.4f"), ("divergence_alarm", "%d"))
RUN_SHARE = 4                 # a column with fewer runs of one value than a quarter of its rows: once per run
_POINT_FORMATS = dict.fromkeys(POINT_QUANTITIES, "%.4f") | {"lat": "%.9f", "lon": "%.9f", "h": "%.3f"}


def motion_header(names: tuple[str, ...] = ("cg",)) -> tuple[str, ...]:
    """The motion columns for points ``names`` (``divergence_alarm`` is written as ``heave_divergence_alarm``)."""
    head = tuple("heave_divergence_alarm" if n == "divergence_alarm" else n for n, _ in MOTION_COLUMNS)
    return head + tuple(f"{p}_{q}" for p in names for q in POINT_QUANTITIES)


COLUMNS = BASE_COLUMNS + motion_header()


def _head_columns(b: SolutionBlock) -> list[np.ndarray]:
    """The numeric columns before ``quality`` (angles in degrees), in the order of ``_FORMATS``."""
    deg = 180.0 / math.pi
    return [b.t, b.lat * deg, b.lon * deg, b.h, *b.vel_n.T, b.roll * deg, b.pitch * deg, b.heading * deg, b.heave,
            b.heave_rate, *(b.sigma_att * deg).T, b.sigma_h]


def _motion_columns(mb: MotionBlock, names: tuple[str, ...]) -> list[tuple[np.ndarray, str]]:
    """The motion columns of a block (lat/lon in degrees) with their formats, in file order."""
    deg = 180.0 / math.pi
    cols = [(np.asarray(getattr(mb, name), dtype=float), fmt) for name, fmt in MOTION_COLUMNS]
    per_point = point_columns(mb)
    for p in names:
        for q in POINT_QUANTITIES:
            col = per_point[f"{p}_{q}"]
            cols.append((col * deg if q in ("lat", "lon") else col, _POINT_FORMATS[q]))
    return cols


def _format_column(col: np.ndarray, fmt: str) -> list[str]:
    """Each value as ``fmt % x``, an empty field where it is not finite (unknown).

    The text is that of formatting value by value; each run of identical values
    (bit for bit: flags, the heave period, an unknown quantity, the attitude sigmas
    of a segment) is formatted once, and a column of distinct values in one ``%``
    operation, since formatting the floats is most of a replay's writing.
    """
    n = col.size
    bits = col.view(np.int64)
    starts = np.flatnonzero(bits[1:] != bits[:-1]) + 1
    if starts.size * RUN_SHARE < n:
        out: list[str] = []
        edges = [0, *starts.tolist(), n]
        for x, i0, i1 in zip(col[edges[:-1]].tolist(), edges[:-1], edges[1:]):
            out += [fmt % x if math.isfinite(x) else ""] * (i1 - i0)
        return out
    values = col.tolist()
    if np.isfinite(col).all():
        return ("\n".join([fmt] * n) % tuple(values)).split("\n")
    return [fmt % x if math.isfinite(x) else "" for x in values]


class _Columns:
    """The text columns of a block, a column of the same format and bits formatted once (the CG's columns
    repeat the IMU's when its lever arm is zero)."""

    def __init__(self) -> None:
        self.texts: list[list[str]] = []
        self._done: dict[tuple[str, bytes], list[str]] = {}

    def add(self, col: np.ndarray, fmt: str) -> None:
        col = np.ascontiguousarray(col, dtype=float)
        key = (fmt, col.tobytes())
        text = self._done.get(key)
        if text is None:
            text = self._done[key] = _format_column(col, fmt)
        self.texts.append(text)


class SolutionWriter:
    """Appends solution blocks to a CSV file; flushes on request and on close."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: TextIO = open(self.path, "w", encoding="ascii", newline="\n")
        self._names: tuple[str, ...] | None = None     # point names: the header is written with the first block
        self.rows = 0

    def _header(self, names: tuple[str, ...]) -> None:
        if self._names is None:
            self._names = names
            self._f.write(",".join(BASE_COLUMNS + motion_header(names)) + "\n")

    def write(self, b: SolutionBlock) -> None:
        self._header(b.motion.names if b.motion is not None else ("cg",))
        n = b.t.size
        if n == 0:
            return
        cols = _Columns()
        for col, fmt in zip(_head_columns(b), _FORMATS):
            cols.add(col, fmt)
        cols.texts += [[str(q) for q in b.quality.tolist()], b.status, b.health if b.health is not None else [""] * n]
        if b.motion is None:
            cols.texts += [[""] * n] * (len(MOTION_COLUMNS) + len(self._names or ()) * len(POINT_QUANTITIES))
        else:
            for col, fmt in _motion_columns(b.motion, self._names or ()):
                cols.add(col, fmt)
        lines = list(map(",".join, zip(*cols.texts)))
        self._f.write("\n".join(lines) + "\n")
        self.rows += len(lines)

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._header(("cg",))                    # an empty solution still has its header
            self._f.close()

    def __enter__(self) -> "SolutionWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_solution(path: str | Path) -> dict[str, np.ndarray]:
    """Read a solution CSV back into columns (numbers as float arrays, nan for empty)."""
    with open(path, encoding="ascii") as f:
        header = f.readline().strip().split(",")
        rows = [line.rstrip("\n").split(",") for line in f if line.strip()]
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        col = [r[j] if j < len(r) else "" for r in rows]
        if name in TEXT_COLUMNS:
            out[name] = np.array(col)
        else:
            out[name] = np.array([float(x) if x else math.nan for x in col])
    return out


DELAYED_COLUMNS = ("t", "lat", "lon", "h", "vn", "ve", "vd", "roll", "pitch", "heading", "sigma_roll",
                   "sigma_pitch", "sigma_heading", "sigma_horizontal", "accel_bias_x_mg", "accel_bias_y_mg",
                   "accel_bias_z_mg", "gyro_bias_x_deg_h", "gyro_bias_y_deg_h", "gyro_bias_z_deg_h")


def delayed_path(solution_path: str | Path) -> Path:
    p = Path(solution_path)
    return p.with_name(p.stem + "-delayed" + p.suffix)


class DelayedWriter:
    """The smoother's lagged estimates (smoothed over the whole lag), one row per GNSS epoch.

    Same units as the solution file (degrees, metres); biases in mg and deg/h. The
    epoch ``t`` is in the past by about the lag when the row is produced.
    """

    FORMATS = ["%.5f", "%.9f", "%.9f", "%.3f"] + ["%.4f"] * 3 + ["%.5f"] * 6 + ["%.3f"] + ["%.4f"] * 6

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._f: TextIO = open(self.path, "w", encoding="ascii", newline="\n")
        self._f.write(",".join(DELAYED_COLUMNS) + "\n")
        self.rows = 0

    def write(self, estimates: list) -> None:
        deg = 180.0 / math.pi
        for e in estimates:
            r, p, h = (float(x) * deg for x in dcm_to_euler(e.C_nb))
            sa = [math.sqrt(e.cov_att_n[i, i]) * deg for i in range(3)] if e.cov_att_n is not None else [math.nan] * 3
            sh = math.sqrt(e.cov_pos_n[0, 0] + e.cov_pos_n[1, 1]) if e.cov_pos_n is not None else math.nan
            row = [e.t, e.lat * deg, e.lon * deg, e.h, *e.vel_n, r, p, h, *sa, sh,
                   *(np.asarray(e.accel_bias_b) / MG), *(np.asarray(e.gyro_bias_b) * deg * 3600.0)]
            self._f.write(",".join("" if not math.isfinite(x) else fm % x for fm, x in zip(self.FORMATS, row)) + "\n")
        self.rows += len(estimates)

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def write_delayed(path: str | Path, estimates: list) -> int:
    """All of ``estimates`` as a delayed solution file (:class:`DelayedWriter`); returns the row count."""
    w = DelayedWriter(path)
    try:
        w.write(estimates)
    finally:
        w.close()
    return w.rows
