"""Strict field converters for NMEA 0183 input: one field of text in, one SI value out.

Problem: NMEA fields are text, and Python's ``float`` accepts far more than
NMEA allows (``nan``, ``inf``, ``1e5``, ``1_000``). These converters accept
plain decimal notation only and raise :class:`~seapath.io.nmea_frame.Reject`
with the reason a decoder counts:

* empty (or absent trailing) field -> ``nan`` / ``None`` / ``""``: no data;
* ``nan``/``inf`` text or a number that overflows -> NON_FINITE;
* anything else malformed or out of range -> BAD_FIELD;
* :func:`required` turns "no data" for an essential quantity into INVALID_DATA.

Units at this boundary: degrees -> radians, knots/km/h -> m/s, ``hhmmss.ss``
-> seconds of the UTC day, dates -> UTC seconds since 1970-01-01.
"""
from __future__ import annotations

import datetime as _dt
import math
import re
from typing import Sequence

from seapath.io.nmea import KNOT_MPS
from seapath.io.nmea_frame import Reject
from seapath.io.nmea_records import Reason

NAN = math.nan
TWO_PI = 2.0 * math.pi
_EPOCH_ORDINAL = _dt.date(1970, 1, 1).toordinal()
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)")
_NONFINITE_WORDS = {"nan", "inf", "infinity"}
_INT = re.compile(r"[+-]?\d+")
_TIME = re.compile(r"(\d\d)(\d\d)(\d\d(?:\.\d*)?)")
_DDMM = re.compile(r"(\d*)(\d\d(?:\.\d*)?)")
_DDMMYY = re.compile(r"\d{6}")


def field_at(f: Sequence[str], i: int) -> str:
    """Field ``i`` as text; ``""`` when the sentence is shorter (optional trailing fields)."""
    return f[i] if i < len(f) else ""


def num(f: Sequence[str], i: int, name: str) -> float:
    """Field ``i`` as a float; nan if empty. Strict: plain decimal notation only."""
    s = field_at(f, i)
    if s == "":
        return NAN
    if not _NUMBER.fullmatch(s):
        if s.lstrip("+-").lower() in _NONFINITE_WORDS:
            raise Reject(Reason.NON_FINITE, f"{name}: non-finite value {s!r}")
        raise Reject(Reason.BAD_FIELD, f"{name}: expected a decimal number, found {s!r}")
    x = float(s)
    if not math.isfinite(x):
        raise Reject(Reason.NON_FINITE, f"{name}: {s[:20]!r}... overflows")
    return x


def integer(f: Sequence[str], i: int, name: str) -> int | None:
    """Field ``i`` as an integer of at most 6 characters; None if empty."""
    s = field_at(f, i)
    if s == "":
        return None
    if not _INT.fullmatch(s) or len(s) > 6:
        raise Reject(Reason.BAD_FIELD, f"{name}: expected an integer, found {s!r}")
    return int(s)


def letter(f: Sequence[str], i: int, allowed: str, name: str) -> str:
    """Field ``i`` as one letter of ``allowed``; ``""`` if empty or absent."""
    s = field_at(f, i)
    if s and (len(s) != 1 or s not in allowed):
        raise Reject(Reason.BAD_FIELD, f"{name}: expected one of {','.join(allowed)}, found {s!r}")
    return s


def required(x: float, name: str) -> float:
    """``x`` unless it is nan: an empty essential field means the sentence carries no data."""
    if math.isnan(x):
        raise Reject(Reason.INVALID_DATA, f"{name} is empty (no data)")
    return x


def in_range(x: float, lo: float, hi: float, name: str) -> float:
    """``x`` if ``lo <= x <= hi`` or nan (unknown); otherwise BAD_FIELD."""
    if not math.isnan(x) and not lo <= x <= hi:   # nan passes (unknown)
        raise Reject(Reason.BAD_FIELD, f"{name}: expected {lo:g}..{hi:g}, found {x:g}")
    return x


def heading_deg(f: Sequence[str], i: int, name: str) -> float:
    """Degrees true [0, 360] -> radians [0, 2 pi); nan if empty."""
    deg = in_range(num(f, i, name), 0.0, 360.0, name)
    return math.radians(deg) % TWO_PI


def knots_or_kmh(f: Sequence[str], i_kn: int, i_kmh: int, name: str) -> float:
    """Speed [m/s] from the knots field, or from the km/h field when knots is empty."""
    kn, kmh = num(f, i_kn, name + " [kn]"), num(f, i_kmh, name + " [km/h]")
    return kn * KNOT_MPS if not math.isnan(kn) else kmh / 3.6


def angle_ddmm(f: Sequence[str], i: int, hemis: str, max_deg: int, name: str) -> float:
    """``ddmm.mmmm`` + hemisphere letter -> radians (+ N / + E); nan if both empty."""
    s, hemi = field_at(f, i), field_at(f, i + 1)
    if s == "" and hemi == "":
        return NAN
    m = _DDMM.fullmatch(s)
    if m is None or len(hemi) != 1 or hemi not in hemis:
        raise Reject(Reason.BAD_FIELD, f"{name}: expected d..dmm.mmm and {'/'.join(hemis)}, "
                                       f"found {s!r},{hemi!r}")
    deg, minutes = int(m.group(1) or "0"), float(m.group(2))
    if minutes >= 60.0 or deg + minutes / 60.0 > max_deg:
        raise Reject(Reason.BAD_FIELD, f"{name}: {s!r} out of range")
    sign = 1.0 if hemi == hemis[0] else -1.0
    return sign * math.radians(deg + minutes / 60.0)


def time_of_day(f: Sequence[str], i: int) -> float:
    """``hhmmss.ss`` -> seconds of the UTC day; nan if empty (second 60 allowed)."""
    s = field_at(f, i)
    if s == "":
        return NAN
    m = _TIME.fullmatch(s)
    if m is None or int(m.group(1)) > 23 or int(m.group(2)) > 59 or float(m.group(3)) >= 61.0:
        raise Reject(Reason.BAD_FIELD, f"UTC time: expected hhmmss.ss, found {s!r}")
    return int(m.group(1)) * 3600.0 + int(m.group(2)) * 60.0 + float(m.group(3))


def utc_seconds(year: int, month: int, day: int, tod: float) -> float:
    """UTC seconds since 1970-01-01 (leap seconds ignored, as POSIX time)."""
    try:
        days = _dt.date(year, month, day).toordinal() - _EPOCH_ORDINAL
    except ValueError:
        raise Reject(Reason.BAD_FIELD, f"date: {year:04d}-{month:02d}-{day:02d} is not a date") from None
    return days * 86400.0 + tod


def ddmmyy(s: str) -> tuple[int, int, int]:
    """RMC date ``ddmmyy`` -> (year, month, day); two-digit years map to 1980..2079."""
    if not _DDMMYY.fullmatch(s):
        raise Reject(Reason.BAD_FIELD, f"date: expected ddmmyy, found {s!r}")
    yy = int(s[4:])
    return (1900 + yy if yy >= 80 else 2000 + yy), int(s[2:4]), int(s[:2])


def units(f: Sequence[str], letters: tuple[tuple[int, str], ...], what: str) -> None:
    """Check unit-letter fields (``T``, ``M``, ``N``, ``K``): each must be that letter or empty."""
    for i, unit in letters:
        letter(f, i, unit, f"{what} unit field {i + 1}")
