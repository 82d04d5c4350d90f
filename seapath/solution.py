"""The solution file: CSV with a header, one row per IMU epoch.

Columns (degrees, metres, m/s; heave + down at the IMU point)::

    t,lat,lon,h,vn,ve,vd,roll,pitch,heading,heave,
    heave_rate,sigma_roll,sigma_pitch,sigma_heading,sigma_horizontal,quality,status,health

``sigma_roll``/``sigma_pitch``/``sigma_heading`` are the 1-sigma attitude errors
about north, east and down in degrees (about the body axes for small tilts);
``sigma_horizontal`` is the horizontal position 1-sigma [m]; ``quality`` is the GGA
quality (0 invalid, 1/2/4/5 GNSS, 6 dead reckoning); ``status`` is the attitude
state (LEVELLING, ALIGNING, NOMINAL); ``health`` the solution's health state
(:mod:`seapath.health`: ABSENT, ALIGNING, NOMINAL, DEGRADED, INVALID; on the host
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
from itertools import compress
from pathlib import Path
from typing import TextIO

import numpy as np

from .fusion.lever import POINT_QUANTITIES, MotionBlock, point_columns
from .processor import SolutionBlock

BASE_COLUMNS = ("t", "lat", "lon", "h", "vn", "ve", "vd", "roll", "pitch", "heading", "heave", "heave_rate",
                "sigma_roll", "sigma_pitch", "sigma_heading", "sigma_horizontal", "quality", "status", "health")
TEXT_COLUMNS = ("status", "health")
_FORMATS = ("%.5f", "%.9f", "%.9f", "%.3f", "%.4f", "%.4f", "%.4f", "%.5f", "%.5f", "%.5f", "%.4f", "%.4f",
            "%.5f", "%.5f", "%.5f", "%.3f")
MOTION_COLUMNS = (("surge", "%.4f"), ("sway", "%.4f"), ("heave_period", "%.2f"), ("heave_settled", "%d"),
                  ("surge_sway_settled", "%d"), ("heave_adaptive", "%d"), ("delayed_t", "%.5f"),
                  ("delayed_heave", "%.4f"), ("delayed_heave_rate", "%.4f"), ("delayed_surge", "%.4f"),
                  ("delayed_sway", "%.4f"), ("heave_divergence", "%.4f"), ("divergence_alarm", "%d"))
MAX_ROW_FORMATS = 4096
_POINT_FORMATS = dict.fromkeys(POINT_QUANTITIES, "%.4f") | {"lat": "%.9f", "lon": "%.9f", "h": "%.3f"}


def motion_header(names: tuple[str, ...] = ("cg",)) -> tuple[str, ...]:
    """The motion columns for points ``names`` (``divergence_alarm`` is written as ``heave_divergence_alarm``)."""
    head = tuple("heave_divergence_alarm" if n == "divergence_alarm" else n for n, _ in MOTION_COLUMNS)
    return head + tuple(f"{p}_{q}" for p in names for q in POINT_QUANTITIES)


COLUMNS = BASE_COLUMNS + motion_header()


def _motion_table(mb: MotionBlock, names: tuple[str, ...]) -> tuple[np.ndarray, tuple[str, ...]]:
    """The motion columns of a block as one (N, M) float table (lat/lon in degrees) and their formats."""
    deg = 180.0 / math.pi
    cols = [np.asarray(getattr(mb, name), dtype=float) for name, _ in MOTION_COLUMNS]
    fmts = [fmt for _, fmt in MOTION_COLUMNS]
    per_point = point_columns(mb)
    for p in names:
        for q in POINT_QUANTITIES:
            col = per_point[f"{p}_{q}"]
            cols.append(col * deg if q in ("lat", "lon") else col)
            fmts.append(_POINT_FORMATS[q])
    return np.column_stack(cols), tuple(fmts)


class _RowFormat:
    """``%``-format strings of a row for each pattern of empty (non-finite) fields, made once each.

    A field is ``fmt % x``, or empty when ``x`` is not finite (unknown); the whole
    row is one ``%`` operation on its finite values, which gives the same text as
    formatting field by field and joining with commas.
    """

    def __init__(self, fmts: tuple[str, ...]) -> None:
        self.fmts = fmts
        self.full = ",".join(fmts)
        self._by_mask: dict[tuple[bool, ...], str] = {}

    def __call__(self, mask: tuple[bool, ...]) -> str:
        fmt = self._by_mask.get(mask)
        if fmt is None:
            if len(self._by_mask) >= MAX_ROW_FORMATS:      # bounded: a long run meets few patterns
                self._by_mask.clear()
            fmt = self._by_mask[mask] = ",".join(f if ok else "" for f, ok in zip(self.fmts, mask))
        return fmt


def _format_rows(table: np.ndarray, fmt: _RowFormat) -> list[str]:
    """Each row of ``table`` (N, M) as text, empty fields where not finite."""
    finite = np.isfinite(table)
    rows, full = table.tolist(), fmt.full
    if finite.all():
        return [full % tuple(r) for r in rows]
    out = []
    for r, ok, mask in zip(rows, finite.all(axis=1).tolist(), finite.tolist()):
        out.append(full % tuple(r) if ok else fmt(tuple(mask)) % tuple(compress(r, mask)))
    return out


class SolutionWriter:
    """Appends solution blocks to a CSV file; flushes on request and on close."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: TextIO = open(self.path, "w", encoding="ascii", newline="\n")
        self._names: tuple[str, ...] | None = None     # point names: the header is written with the first block
        self._head = _RowFormat(_FORMATS)
        self._motion: _RowFormat | None = None
        self.rows = 0

    def _header(self, names: tuple[str, ...]) -> None:
        if self._names is None:
            self._names = names
            self._f.write(",".join(BASE_COLUMNS + motion_header(names)) + "\n")

    def write(self, b: SolutionBlock) -> None:
        deg = 180.0 / math.pi
        cols = np.column_stack([b.t, b.lat * deg, b.lon * deg, b.h, b.vel_n, b.roll * deg, b.pitch * deg,
                                b.heading * deg, b.heave, b.heave_rate, b.sigma_att * deg, b.sigma_h])
        self._header(b.motion.names if b.motion is not None else ("cg",))
        n = b.t.size
        health = b.health if b.health is not None else [""] * n
        heads = _format_rows(cols, self._head)
        if b.motion is None:
            empty = "," * (len(MOTION_COLUMNS) + len(self._names or ()) * len(POINT_QUANTITIES))
            tails = [empty] * n
        else:
            table, fmts = _motion_table(b.motion, self._names or ())
            if self._motion is None or self._motion.fmts != fmts:
                self._motion = _RowFormat(fmts)
            tails = ["," + t for t in _format_rows(table, self._motion)]
        lines = [f"{head},{q},{st},{hs}{tail}"
                 for head, q, st, hs, tail in zip(heads, b.quality.tolist(), b.status, health, tails)]
        if lines:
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
        from .fusion.rotation import dcm_to_euler
        deg = 180.0 / math.pi
        for e in estimates:
            r, p, h = (float(x) * deg for x in dcm_to_euler(e.C_nb))
            sa = [math.sqrt(e.cov_att_n[i, i]) * deg for i in range(3)] if e.cov_att_n is not None else [math.nan] * 3
            sh = math.sqrt(e.cov_pos_n[0, 0] + e.cov_pos_n[1, 1]) if e.cov_pos_n is not None else math.nan
            row = [e.t, e.lat * deg, e.lon * deg, e.h, *e.vel_n, r, p, h, *sa, sh,
                   *(np.asarray(e.accel_bias_b) / 9.80665e-3), *(np.asarray(e.gyro_bias_b) * deg * 3600.0)]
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
