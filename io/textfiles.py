"""Readers for seapath's replay text files (IMU increments, GNSS position and velocity, NMEA logs).

Problem: replay and golden tests feed recorded sensor data through the same
engines as the live service. The files are large (an IMU file of a 9-minute
drive has 55 000 lines) and hand-edited, so they must load fast and, when
wrong, say exactly where and what was expected.

Common rules for all formats
----------------------------
* One record per line, fields separated by whitespace (spaces or tabs,
  LF, CR LF or CR-only line ends; a UTF-8 byte order mark is dropped). A file
  without a data line is an error. Lines that are blank or whose first non-blank
  character is ``#`` are comments and may appear anywhere (no trailing
  comments after data on the same line).
* ``t`` is the sensor time [s] (e.g. GPST seconds of week), within +-1e10 s; it must strictly
  increase from one data line to the next (NMEA logs: must not decrease).
  A forward jump larger than ``max_gap_s`` is allowed but reported in the
  ``warnings`` of the result.
* Numbers are decimal or scientific notation; the physical limits are those of
  :mod:`seapath.fusion.plausible`. Any error raises
  :class:`~seapath.io.errors.InputFormatError` naming the file, the 1-based line
  number and what was expected versus found, with the raw line.

Formats
-------
IMU increments (:func:`read_imu`), 7 or 11 columns, all finite::

    t dtheta_x dtheta_y dtheta_z dv_x dv_y dv_z [temperature_C mag_x mag_y mag_z]

  rad and m/s accumulated over (t_prev, t] in the body frame FRD; temperature
  in deg C; magnetic flux density in **nT** (converted to tesla on reading).
  Increments beyond 50 rad/s or 50 g over their interval are errors.
  Without the optional columns, temperature and mag are nan.

GNSS position (:func:`read_gnss_positions`), 7 columns::

    t lat_deg lon_deg h_m sigma_n_m sigma_e_m sigma_d_m

  geodetic latitude [-89.9, 89.9] and longitude [-180, 360) in degrees (converted to
  radians), ellipsoidal height [-1e4, 1e5] m, 1-sigma NED in [1e-4, 1e4] m or ``nan``
  (unknown); t, lat, lon, h must be finite.

GNSS velocity (:func:`read_gnss_velocities`), 7 columns::

    t v_n v_e v_d sigma_vn sigma_ve sigma_vd

  NED velocity [m/s], speed at most 100 m/s, and 1-sigma in [1e-4, 100] m/s or ``nan``.

Time-tagged NMEA log (:func:`iter_nmea_log`)::

    t <NMEA sentence, possibly with an IEC 61162-450 header or TAG block>

  The time tag must be a finite number (else InputFormatError); the rest of
  the line is passed on verbatim (latin-1 text, CR LF removed) and decoded by
  :class:`~seapath.io.nmea_in.NmeaDecoder`, where a bad sentence is a counted
  rejection, not an error: real logs contain garbage.
"""
from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass
from warnings import catch_warnings, simplefilter
from typing import BinaryIO, Iterable, Iterator, Sequence

import numpy as np

from seapath.io.errors import InputFormatError
from seapath.fusion import plausible
from seapath.fusion.types import GnssFix, GnssVelocity, ImuSample
from seapath.io.nmea_in import NmeaDecoder
from seapath.io.nmea_records import Decoded, Rejection

PathLike = str | os.PathLike
NT_TO_T = 1e-9
IMU_COLUMNS = ("t", "dtheta_x", "dtheta_y", "dtheta_z", "dv_x", "dv_y", "dv_z",
               "temperature_C", "mag_x", "mag_y", "mag_z")
GNSS_COLUMNS = ("t", "lat_deg", "lon_deg", "h_m", "sigma_n_m", "sigma_e_m", "sigma_d_m")
VEL_COLUMNS = ("t", "v_n", "v_e", "v_d", "sigma_vn", "sigma_ve", "sigma_vd")
_MAX_WARNINGS = 20


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


# ---------------------------------------------------------------- generic table reader

@dataclass(frozen=True)
class _Spec:
    """What one table format looks like: column names, allowed counts, text for messages."""

    names: tuple[str, ...]
    counts: tuple[int, ...]
    layout: str                       # e.g. "t dtheta_x ... [temperature_C mag_x mag_y mag_z]"

    def expected(self) -> str:
        counts = " or ".join(str(n) for n in self.counts)
        return f"expected {counts} numeric columns ({self.layout})"


class _Where:
    """Where the data rows of a file came from: file name, 1-based line numbers, raw lines.

    Only an error or a warning needs the lines: from the file's bytes they are found the
    first time they are asked for.
    """

    def __init__(self, source: str, blob: bytes, lines: tuple[list[int], list[bytes]] | None = None) -> None:
        self.source = source
        self._blob = blob
        self._lines = lines

    def _found(self) -> tuple[list[int], list[bytes]]:
        if self._lines is None:
            _, numbers, raws = _data_lines(self._blob)
            self._lines = (numbers, raws)
        return self._lines

    @property
    def numbers(self) -> list[int]:
        return self._found()[0]

    @property
    def raws(self) -> list[bytes]:
        return self._found()[1]

    def fail(self, row: int, message: str) -> InputFormatError:
        return InputFormatError(message, self.source, self.numbers[row], self.raws[row])


@dataclass(frozen=True)
class _Table:
    where: _Where
    values: np.ndarray                # (N, ncols) float

    @property
    def source(self) -> str:
        return self.where.source

    def line(self, row: int) -> int:
        return self.where.numbers[row]

    def fail(self, row: int, message: str) -> InputFormatError:
        return self.where.fail(int(row), message)


BOM = b"\xef\xbb\xbf"


def _plain_lines(blob: bytes) -> bytes:
    """The file with a UTF-8 byte order mark (as some Windows editors write) dropped and
    CR-only line ends (old Macs, some loggers) made LF; CR LF stays (CR is stripped per line)."""
    if blob.startswith(BOM):
        blob = blob[len(BOM):]
    if b"\r" in blob and b"\n" not in blob:
        blob = blob.replace(b"\r", b"\n")
    return blob


def _data_lines(blob: bytes) -> tuple[list[list[bytes]], list[int], list[bytes]]:
    """Split a file into token lists, 1-based line numbers and raw lines, skipping comments."""
    rows, numbers, raws = [], [], []
    for number, line in enumerate(blob.split(b"\n"), 1):
        tokens = line.split()
        if tokens and not tokens[0].startswith(b"#"):
            rows.append(tokens)
            numbers.append(number)
            raws.append(line.rstrip(b"\r"))
    return rows, numbers, raws


def _check_counts(rows: list[list[bytes]], spec: _Spec, where: _Where) -> int:
    """Common column count of all rows (first row decides between the allowed counts)."""
    if not rows:
        return spec.counts[0]
    lengths = set(map(len, rows))
    ncols = len(rows[0])
    if lengths == {ncols} and ncols in spec.counts:
        return ncols
    for i, row in enumerate(rows):
        if len(row) not in spec.counts:
            raise where.fail(i, f"{spec.expected()}, found {len(row)}")
        if len(row) != ncols:
            raise where.fail(i, f"expected {ncols} columns as on line {where.numbers[0]}, "
                                f"found {len(row)}")
    raise AssertionError("unreachable")


def _first_bad_token(rows: list[list[bytes]], spec: _Spec, where: _Where) -> InputFormatError:
    for i, row in enumerate(rows):
        for j, tok in enumerate(row):
            try:
                if b"_" in tok:
                    raise ValueError(tok)
                float(tok)
            except ValueError:
                return where.fail(i, f"column {j + 1} ({spec.names[j]}): expected a number, "
                                     f"found {tok.decode('latin-1')!r}")
    raise AssertionError("no bad token found")


def _fast_values(blob: bytes, spec: _Spec) -> np.ndarray | None:
    """The table by numpy's C reader (about 4x faster), or None where the careful path
    must decide: non-ASCII bytes, ``_`` (which float() accepts), ``#`` inside a line, an
    unexpected column count, a token that is not a number, no data."""
    body = blob
    if b"#" in blob:
        body = b"\n".join(line for line in blob.split(b"\n") if not line.lstrip().startswith(b"#"))
    if not body.isascii() or b"_" in body or b"#" in body:
        return None
    try:
        with catch_warnings():
            simplefilter("ignore")                          # "input contained no data"
            values = np.loadtxt(io.BytesIO(body), dtype=float, ndmin=2, comments=None)
    except ValueError:
        return None
    if values.shape[0] == 0 or values.shape[1] not in spec.counts:
        return None
    return values


def _read_table(path: PathLike, spec: _Spec) -> _Table:
    source = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            blob = fh.read()
    except OSError as e:
        raise InputFormatError(f"cannot read file: {e.strerror}", source) from None
    blob = _plain_lines(blob)
    values = _fast_values(blob, spec)
    if values is not None:
        return _Table(_Where(source, blob), values)
    rows, numbers, raws = _data_lines(blob)
    where = _Where(source, blob, (numbers, raws))
    if not rows:
        raise InputFormatError(f"no data lines ({'an empty file' if not blob.strip() else 'only comments'}); "
                               f"{spec.expected()}", source)
    ncols = _check_counts(rows, spec, where)
    try:
        values = np.array(rows, dtype=float).reshape(len(rows), ncols)
    except ValueError:
        raise _first_bad_token(rows, spec, where) from None
    if any(b"_" in line for line in raws):      # numpy, like float(), accepts "1_0"
        raise _first_bad_token(rows, spec, where)
    return _Table(where, values)


# ---------------------------------------------------------------- value checks

def _require_finite(table: _Table, cols: Iterable[int], names: Sequence[str]) -> None:
    cols = list(cols)
    bad = ~np.isfinite(table.values[:, cols])
    if bad.any():
        row, k = np.argwhere(bad)[0]
        value = table.values[row, cols[k]]
        raise table.fail(row, f"column {cols[k] + 1} ({names[cols[k]]}): expected a finite "
                              f"number, found {float(value)!r}")


def _require_sigma(table: _Table, cols: Iterable[int], names: Sequence[str], lo_hi: tuple[float, float]) -> None:
    """Sigma columns: in ``lo_hi`` (:mod:`seapath.fusion.plausible`) or nan (unknown)."""
    lo, hi = lo_hi
    for c in cols:
        col = table.values[:, c]
        bad = ~(np.isnan(col) | ((col >= lo) & (col <= hi)))
        if bad.any():
            row = int(np.argmax(bad))
            raise table.fail(row, f"column {c + 1} ({names[c]}): expected a sigma in [{lo:g}, {hi:g}] or nan, "
                                  f"found {col[row]}")


def _require_range(table: _Table, col: int, lo: float, hi: float, names: Sequence[str],
                   hi_open: bool = False) -> None:
    v = table.values[:, col]
    bad = (v < lo) | ((v >= hi) if hi_open else (v > hi))
    if bad.any():
        row = int(np.argmax(bad))
        interval = f"[{lo:g}, {hi:g}{')' if hi_open else ']'}"
        raise table.fail(row, f"column {col + 1} ({names[col]}): expected a value in {interval}, "
                              f"found {v[row]}")


def _check_time(table: _Table, max_gap_s: float) -> tuple[str, ...]:
    """Raise if t does not strictly increase; return warnings for forward jumps > max_gap_s."""
    t = table.values[:, 0]
    far = np.abs(t) > plausible.MAX_ABS_T_S
    if far.any():
        row = int(np.argmax(far))
        raise table.fail(row, f"column 1 (t): expected a time within +-{plausible.MAX_ABS_T_S:g} s, found {float(t[row])!r}")
    dt = np.diff(t)
    back = np.nonzero(~(dt > 0))[0]
    if back.size:
        k = int(back[0]) + 1
        raise table.fail(k, f"expected time to increase, found t = {float(t[k])!r} after "
                            f"t = {float(t[k - 1])!r} on line {table.line(k - 1)}")
    jumps = np.nonzero(dt > max_gap_s)[0]
    warnings = [f"{table.source}:{table.line(k + 1)}: time jumps forward {dt[k]:.3f} s "
                f"(> {max_gap_s:g} s) after line {table.line(k)}" for k in jumps[:_MAX_WARNINGS]]
    if jumps.size > _MAX_WARNINGS:
        warnings.append(f"{table.source}: ... and {jumps.size - _MAX_WARNINGS} more time jumps")
    return tuple(warnings)


# ---------------------------------------------------------------- IMU

_IMU_SPEC = _Spec(IMU_COLUMNS, (7, 11), "t dtheta_x dtheta_y dtheta_z dv_x dv_y dv_z "
                                        "[temperature_C mag_x mag_y mag_z]")


@dataclass(frozen=True)
class ImuColumns:
    """IMU increments as read-only columns (N rows).

    t (N,) [s]; dtheta (N, 3) [rad]; dv (N, 3) [m/s], body FRD over (t_prev, t];
    temperature (N,) [deg C] and mag (N, 3) [T], nan when the file has 7 columns.
    """

    source: str
    t: np.ndarray
    dtheta: np.ndarray
    dv: np.ndarray
    temperature: np.ndarray
    mag: np.ndarray
    warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.t)

    def samples(self) -> Iterator[ImuSample]:
        """The rows as :class:`ImuSample` records (slow path; engines may use the arrays)."""
        for i in range(len(self.t)):
            yield ImuSample(float(self.t[i]), self.dtheta[i], self.dv[i],
                            float(self.temperature[i]), self.mag[i])


def read_imu(path: PathLike, *, max_gap_s: float = 0.1, motion_limits: bool = True) -> ImuColumns:
    """Read an IMU increment file (format in the module docstring).

    ``motion_limits=False`` (a factory calibration session, whose samples between segments
    carry the repositioning of the unit and are not used) skips the rate and force limits.
    """
    table = _read_table(path, _IMU_SPEC)
    v = table.values
    _require_finite(table, range(v.shape[1]), IMU_COLUMNS)
    warnings = _check_time(table, max_gap_s)
    bad = plausible.imu_problems(v[:, 0], v[:, 1:4], v[:, 4:7]) if motion_limits else np.zeros(len(v), bool)
    if bad.any():
        row = int(np.argmax(bad))
        dt = float(v[row, 0] - v[row - 1, 0]) if row else float(v[1, 0] - v[0, 0])
        raise table.fail(row, f"increments beyond what an IMU can give over {dt:g} s: dtheta "
                              f"{v[row, 1:4].tolist()} rad (at most {plausible.MAX_RATE_RAD_S:g} rad/s), "
                              f"dv {v[row, 4:7].tolist()} m/s (at most {plausible.MAX_ACCEL_M_S2:g} m/s^2)")
    n = len(v)
    temperature = v[:, 7].copy() if v.shape[1] == 11 else np.full(n, math.nan)
    mag = v[:, 8:11] * NT_TO_T if v.shape[1] == 11 else np.full((n, 3), math.nan)
    return ImuColumns(table.source, _readonly(v[:, 0].copy()), _readonly(v[:, 1:4].copy()),
                      _readonly(v[:, 4:7].copy()), _readonly(temperature), _readonly(mag),
                      warnings)


# ---------------------------------------------------------------- GNSS position and velocity

_GNSS_SPEC = _Spec(GNSS_COLUMNS, (7,), " ".join(GNSS_COLUMNS))
_VEL_SPEC = _Spec(VEL_COLUMNS, (7,), " ".join(VEL_COLUMNS))


@dataclass(frozen=True)
class GnssPositions:
    """GNSS antenna positions: t (N,) [s], lat/lon (N,) [rad], h (N,) [m], sigma (N, 3) NED [m]."""

    source: str
    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    h: np.ndarray
    sigma: np.ndarray
    warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.t)

    def fixes(self) -> list[GnssFix]:
        """The rows as :class:`GnssFix` records (quality, nsat, hdop unknown: defaults)."""
        return [GnssFix(float(t), float(la), float(lo), float(h), *map(float, s))
                for t, la, lo, h, s in zip(self.t, self.lat, self.lon, self.h, self.sigma)]


def read_gnss_positions(path: PathLike, *, max_gap_s: float = 2.0) -> GnssPositions:
    """Read a GNSS position file (format in the module docstring)."""
    table = _read_table(path, _GNSS_SPEC)
    _require_finite(table, range(4), GNSS_COLUMNS)
    lat = math.degrees(plausible.MAX_ABS_LAT_RAD)           # the NED frame needs an east: not at the pole
    _require_range(table, 1, -lat, lat, GNSS_COLUMNS)
    _require_range(table, 2, -180.0, 360.0, GNSS_COLUMNS, hi_open=True)
    _require_range(table, 3, *plausible.H_RANGE_M, GNSS_COLUMNS)
    _require_sigma(table, range(4, 7), GNSS_COLUMNS, plausible.POS_SIGMA_RANGE_M)
    warnings = _check_time(table, max_gap_s)
    v = table.values
    return GnssPositions(table.source, _readonly(v[:, 0].copy()), _readonly(np.radians(v[:, 1])),
                         _readonly(np.radians(v[:, 2])), _readonly(v[:, 3].copy()),
                         _readonly(v[:, 4:7].copy()), warnings)


@dataclass(frozen=True)
class GnssVelocities:
    """GNSS antenna velocities: t (N,) [s], vel_n (N, 3) NED [m/s], sigma (N, 3) [m/s]."""

    source: str
    t: np.ndarray
    vel_n: np.ndarray
    sigma: np.ndarray
    warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.t)

    def velocities(self) -> list[GnssVelocity]:
        """The rows as :class:`GnssVelocity` records."""
        return [GnssVelocity(float(t), v, s) for t, v, s in zip(self.t, self.vel_n, self.sigma)]


def read_gnss_velocities(path: PathLike, *, max_gap_s: float = 2.0) -> GnssVelocities:
    """Read a GNSS velocity file (format in the module docstring)."""
    table = _read_table(path, _VEL_SPEC)
    _require_finite(table, range(4), VEL_COLUMNS)
    _require_sigma(table, range(4, 7), VEL_COLUMNS, plausible.VEL_SIGMA_RANGE_M_S)
    warnings = _check_time(table, max_gap_s)
    v = table.values
    speed = np.hypot(np.hypot(v[:, 1], v[:, 2]), v[:, 3])          # no overflow: a 1e300 stays 1e300
    fast = speed > plausible.MAX_SPEED_M_S
    if fast.any():
        row = int(np.argmax(fast))
        raise table.fail(row, f"columns 2-4 (v_n v_e v_d): expected a speed of at most "
                              f"{plausible.MAX_SPEED_M_S:g} m/s, found {speed[row]:g}")
    return GnssVelocities(table.source, _readonly(v[:, 0].copy()), _readonly(v[:, 1:4].copy()),
                          _readonly(v[:, 4:7].copy()), warnings)


# ---------------------------------------------------------------- NMEA logs

def _time_tag(token: bytes, source: str, number: int, line: bytes) -> float:
    try:
        t = float(token) if b"_" not in token else math.nan
    except ValueError:
        t = math.nan
    if not math.isfinite(t):
        raise InputFormatError(f"expected a finite time tag [s] then an NMEA sentence, "
                               f"found {token[:20].decode('latin-1')!r}", source, number, line)
    return t


def iter_nmea_log(log: PathLike | BinaryIO) -> Iterator[tuple[float, str]]:
    """Yield ``(t, sentence)`` per data line of a time-tagged NMEA log (path or binary file).

    The sentence is the rest of the line after the time tag and its whitespace,
    without CR LF, as latin-1 text (so ``sentence.encode("latin-1")`` gives the
    bytes back). It may be empty or garbage: the decoder counts it.
    """
    if isinstance(log, (str, os.PathLike)):
        with open(log, "rb") as fh:
            yield from _iter_log_lines(fh, os.fspath(log))
    else:
        yield from _iter_log_lines(log, str(getattr(log, "name", "<stream>")))


def _log_lines(fh: BinaryIO) -> Iterator[bytes]:
    """The lines of a log without their ends: LF, CR LF or CR-only, a UTF-8 BOM dropped."""
    first = True
    for chunk in fh:
        if first and chunk.startswith(BOM):
            chunk = chunk[len(BOM):]
        first = False
        chunk = chunk.rstrip(b"\r\n")
        yield from chunk.split(b"\r") if b"\r" in chunk else (chunk,)


def _iter_log_lines(fh: BinaryIO, source: str) -> Iterator[tuple[float, str]]:
    last = -math.inf
    comments = False
    for number, line in enumerate(_log_lines(fh), 1):
        parts = line.lstrip(b" \t").split(None, 1)
        if not parts or parts[0].startswith(b"#"):
            comments = comments or bool(parts)
            continue
        t = _time_tag(parts[0], source, number, line)
        if t < last:
            raise InputFormatError(f"expected a time tag >= {last!r} (previous line), found {t!r}",
                                   source, number, line)
        last = t
        yield t, (parts[1].decode("latin-1") if len(parts) > 1 else "")
    if last == -math.inf:
        raise InputFormatError(f"no data lines ({'only comments' if comments else 'an empty file'}); "
                               "expected a time tag [s] then an NMEA sentence per line", source)


def decode_nmea_log(log: PathLike | BinaryIO,
                    decoder: NmeaDecoder | None = None) -> Iterator[Decoded | Rejection]:
    """Decode every sentence of a time-tagged NMEA log; counts accumulate in ``decoder.counts``."""
    decoder = decoder or NmeaDecoder()
    for t, text in iter_nmea_log(log):
        yield decoder.decode(text, t)
