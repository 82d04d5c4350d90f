"""NMEA 0183 framing and output encoders: SI values in, sentences out.

Problem: the service publishes its solution as NMEA 0183 / IEC 61162-1 text for
echo sounders, ECDIS, DP and logging systems, which compare fields byte by byte
and react badly to a sign slip or an extra decimal. This module turns SI values
(radians, metres, m/s, UTC seconds since 1970-01-01) into sentences.

Assumptions and conventions (NMEA 0183 / IEC 61162-1):

* A sentence is ``"$" + body + "*HH"`` where HH is the XOR of the body
  characters in upper-case hex. Encoders return it **without** CR LF; the
  transport appends ``"\\r\\n"``. The 82-character limit (incl. ``$`` and CR LF)
  is the sender's business: the reference decimals keep every sentence here
  under it (the GGA worked example is exactly 82).
* Unknown is an **empty field**, never 0: a ``nan`` input becomes ``""``.
* Each encoder has a field table in its docstring stating units and signs.
  Angles are degrees at this boundary; speeds are knots (and km/h where the
  sentence has both); rate of turn is deg/min; PSXN rates are deg/s.
* Numbers are rounded once to the printed resolution, then split: latitude
  ``59.999996'`` becomes the next whole degree, time ``12:59:59.996`` becomes
  ``13:00:00.00`` (and the date rolls over with it), heading ``359.996`` is
  ``0.00``. A negative value that rounds to zero prints without the sign.
* Number formats (decimals) are parameters collected in :class:`NmeaDecimals`;
  the defaults reproduce the reference's worked examples byte-exact.
* Invalid-data forms follow the reference §2 and §7: GGA quality 0 with empty
  position fields, RMC status ``V`` / mode ``N`` / nav status ``V``, VTG with
  empty numbers and mode ``N``, ``$INHDT,,T``, ``$INTHS,,V``, ROT ``V``.
"""
from __future__ import annotations

import datetime as _dt
import math
import re
from dataclasses import dataclass
from functools import reduce
from operator import xor

NAN = math.nan
KNOT_MPS = 1852.0 / 3600.0          # 1 international knot in m/s
_EPOCH = _dt.date(1970, 1, 1)
_BODY_OK = re.compile(r"[\x20-\x7e]*")
_FORBIDDEN = set("$!*\\")
_TALKER = re.compile(r"[A-Z0-9]{2}")


# ---------------------------------------------------------------- framing

def checksum(body: str) -> int:
    """8-bit XOR of every character of ``body`` (the text between ``$`` and ``*``).

    Characters above 255 (not NMEA, but a garbled line may hold them) fold in by their code point,
    as ``ord`` gives it; the bytes' XOR runs in C (every sentence read and written passes here).
    """
    try:
        return reduce(xor, body.encode("latin-1"), 0)
    except UnicodeEncodeError:
        return reduce(xor, map(ord, body), 0)


def sentence(body: str) -> str:
    """Frame ``body`` as ``$body*HH`` (upper-case hex, no CR LF).

    Raises ValueError if ``body`` holds a character that would break framing
    (``$ ! * \\``, control characters or non-ASCII).
    """
    if not _BODY_OK.fullmatch(body) or _FORBIDDEN.intersection(body):
        raise ValueError(f"NMEA body must be printable ASCII without $!*\\: {body!r}")
    return f"${body}*{checksum(body):02X}"


def _frame(address: str, fields: list[str]) -> str:
    return sentence(",".join([address, *fields]))


# ---------------------------------------------------------------- number formats

@dataclass(frozen=True)
class NmeaDecimals:
    """Number of decimals printed per quantity (defaults = the reference examples)."""

    time: int = 2          # hhmmss.ss
    minutes: int = 5       # ddmm.mmmmm
    hdop: int = 1
    altitude: int = 2      # GGA altitude and geoid separation, m
    age: int = 1           # GGA age of differential data, s
    speed: int = 2         # knots and km/h
    course: int = 2        # COG, degrees
    heading: int = 2       # HDT/THS/PSXN heading, degrees
    vhw_heading: int = 1   # VHW heading, degrees
    rot: int = 1           # deg/min
    gst_sigma: int = 2     # m
    gst_orient: int = 1    # degrees
    attitude: int = 2      # PSXN roll/pitch (deg), heave (m) and rates


REFERENCE_DECIMALS = NmeaDecimals()


def _fixed(x: float, decimals: int) -> str:
    """``x`` with ``decimals`` decimals; ``""`` if not finite; no ``-0.00``."""
    if not math.isfinite(x):
        return ""
    s = f"{x:.{decimals}f}"
    if s.startswith("-") and float(s) == 0.0:
        s = s[1:]
    return s


def _angle_deg(angle_rad: float, decimals: int) -> str:
    """Angle in degrees wrapped to [0, 360) *after* rounding; ``""`` if not finite."""
    if not math.isfinite(angle_rad):
        return ""
    scale = 10**decimals
    ticks = round(math.degrees(angle_rad) * scale) % (360 * scale)
    return _fixed(ticks / scale, decimals)


def _latlon(angle_rad: float, deg_digits: int, hemis: str, decimals: int) -> tuple[str, str]:
    """(``d..dmm.mmmmm``, hemisphere letter) for an angle in radians; empty if not finite."""
    if not math.isfinite(angle_rad):
        return "", ""
    scale = 10**decimals
    ticks = round(abs(math.degrees(angle_rad)) * 60.0 * scale)   # minutes / 10**decimals
    deg, rem = divmod(ticks, 60 * scale)
    whole, frac = divmod(rem, scale)
    text = f"{deg:0{deg_digits}d}{whole:02d}" + (f".{frac:0{decimals}d}" if decimals else "")
    hemi = hemis[1] if angle_rad < 0 and ticks else hemis[0]
    return text, hemi


def _utc_parts(utc_s: float, decimals: int) -> tuple[_dt.date | None, str]:
    """(UTC date, ``hhmmss.ss``) from seconds since 1970, rounded once; (None, "") if nan."""
    if not math.isfinite(utc_s):
        return None, ""
    scale = 10**decimals
    days, tick = divmod(round(utc_s * scale), 86400 * scale)
    secs, frac = divmod(tick, scale)
    hh, rest = divmod(secs, 3600)
    mm, ss = divmod(rest, 60)
    text = f"{hh:02d}{mm:02d}{ss:02d}" + (f".{frac:0{decimals}d}" if decimals else "")
    return _EPOCH + _dt.timedelta(days=int(days)), text


def _knots(speed_mps: float, decimals: int) -> str:
    return _fixed(speed_mps / KNOT_MPS, decimals)


def _kmh(speed_mps: float, decimals: int) -> str:
    return _fixed(speed_mps * 3.6, decimals)


def _check_talker(talker: str) -> None:
    if not _TALKER.fullmatch(talker):
        raise ValueError(f"talker must be 2 upper-case letters/digits, got {talker!r}")


def _check_letter(value: str, allowed: str, what: str) -> None:
    if len(value) != 1 or value not in allowed:
        raise ValueError(f"{what} must be one of {allowed!r}, got {value!r}")


_FAA_MODES = "ADEFMNPRS"


# ---------------------------------------------------------------- position and time

def encode_gga(utc_s: float, lat: float, lon: float, alt_msl_m: float, geoid_sep_m: float,
               quality: int, nsat: int, hdop: float, age_s: float = NAN,
               station: int | None = None, talker: str = "IN", *,
               decimals: NmeaDecimals = REFERENCE_DECIMALS) -> str:
    """GGA, GNSS fix data.

    ====  =====================  ==========================================
    #     field                  units / sign
    ====  =====================  ==========================================
    1     UTC of fix             hhmmss.ss (``utc_s`` mod 1 day)
    2,3   latitude, N/S          ddmm.mmmmm, + north (``lat`` rad)
    4,5   longitude, E/W         dddmm.mmmmm, + east (``lon`` rad)
    6     quality                0 none, 1 GPS, 2 DGPS, 4 RTK fix, 5 float, 6 DR
    7     satellites used        two or more digits; empty if ``nsat < 0``
    8     HDOP                   -
    9,10  altitude above MSL, M  m (``alt_msl_m``)
    11,12 geoid separation, M    m, ellipsoid height = field 9 + field 11
    13    age of differential    s, empty if nan
    14    station ID             0000-1023, empty if None
    ====  =====================  ==========================================

    Invalid form (``quality == 0`` or lat/lon not finite): quality 0 and empty
    position, altitude, geoid separation, age and station fields, e.g.
    ``$INGGA,123456.00,,,,,0,00,,,M,,M,,*5F``.
    """
    _check_talker(talker)
    if not 0 <= quality <= 9:
        raise ValueError(f"GGA quality must be 0..9, got {quality}")
    if station is not None and not 0 <= station <= 1023:
        raise ValueError(f"GGA station id must be 0..1023, got {station}")
    valid = quality != 0 and math.isfinite(lat) and math.isfinite(lon)
    if not valid:
        quality, lat, lon, alt_msl_m, geoid_sep_m, age_s, station = 0, NAN, NAN, NAN, NAN, NAN, None
    d = decimals
    fields = [
        _utc_parts(utc_s, d.time)[1],
        *_latlon(lat, 2, "NS", d.minutes),
        *_latlon(lon, 3, "EW", d.minutes),
        str(quality),
        f"{nsat:02d}" if nsat >= 0 else "",
        _fixed(hdop, d.hdop),
        _fixed(alt_msl_m, d.altitude), "M",
        _fixed(geoid_sep_m, d.altitude), "M",
        _fixed(age_s, d.age),
        "" if station is None else f"{station:04d}",
    ]
    return _frame(talker + "GGA", fields)


def encode_rmc(utc_s: float, lat: float, lon: float, sog_mps: float, cog_rad: float,
               valid: bool, mode: str = "D", talker: str = "IN",
               nav_status: str | None = "S", *,
               decimals: NmeaDecimals = REFERENCE_DECIMALS) -> str:
    """RMC, recommended minimum data (NMEA 4.10 form; 2.3 form if ``nav_status`` is None).

    ==  ======================  ========================================
    #   field                   units / sign
    ==  ======================  ========================================
    1   UTC                     hhmmss.ss
    2   status                  A valid, V warning
    3,4 latitude, N/S           ddmm.mmmmm, + north
    5,6 longitude, E/W          dddmm.mmmmm, + east
    7   SOG                     knots (``sog_mps`` m/s)
    8   COG                     degrees true [0, 360), clockwise from north
    9   date                    ddmmyy (UTC)
    10  magnetic variation      empty (not computed)
    11  variation E/W           empty
    12  FAA mode                A/D/E/F/M/N/P/R/S
    13  navigational status     S safe, C caution, U unsafe, V not valid
    ==  ======================  ========================================

    Invalid form (``valid`` false or lat/lon not finite): status V, empty
    position/SOG/COG, mode N, nav status V: ``$INRMC,123456.00,V,,,,,,,140524,,,N,V*16``.
    """
    _check_talker(talker)
    _check_letter(mode, _FAA_MODES, "RMC mode")
    if nav_status is not None:
        _check_letter(nav_status, "SCUV", "RMC navigational status")
    if not (valid and math.isfinite(lat) and math.isfinite(lon)):
        lat, lon, sog_mps, cog_rad, mode = NAN, NAN, NAN, NAN, "N"
        nav_status = None if nav_status is None else "V"
    d = decimals
    date, hhmmss = _utc_parts(utc_s, d.time)
    fields = [
        hhmmss,
        "V" if mode == "N" else "A",
        *_latlon(lat, 2, "NS", d.minutes),
        *_latlon(lon, 3, "EW", d.minutes),
        _knots(sog_mps, d.speed),
        _angle_deg(cog_rad, d.course),
        "" if date is None else date.strftime("%d%m%y"),
        "", "",
        mode,
    ]
    if nav_status is not None:
        fields.append(nav_status)
    return _frame(talker + "RMC", fields)


def encode_vtg(cog_rad: float, sog_mps: float, mode: str = "D", talker: str = "IN", *,
               decimals: NmeaDecimals = REFERENCE_DECIMALS) -> str:
    """VTG, course and speed over ground (NMEA 2.3+ form with unit letters).

    ==  ================  ====================================
    #   field             units / sign
    ==  ================  ====================================
    1,2 COG true, T       degrees [0, 360), clockwise from north
    3,4 COG magnetic, M   empty (not computed, as Seapath)
    5,6 SOG, N            knots
    7,8 SOG, K            km/h
    9   FAA mode          A/D/E/F/M/N/P/R/S
    ==  ================  ====================================

    COG may be empty on its own (nan, e.g. at rest). Invalid form (SOG not
    finite or ``mode == "N"``): every number empty and mode N.
    """
    _check_talker(talker)
    _check_letter(mode, _FAA_MODES, "VTG mode")
    if mode == "N" or not math.isfinite(sog_mps):
        cog_rad, sog_mps, mode = NAN, NAN, "N"
    d = decimals
    fields = [_angle_deg(cog_rad, d.course), "T", "", "M",
              _knots(sog_mps, d.speed), "N", _kmh(sog_mps, d.speed), "K", mode]
    return _frame(talker + "VTG", fields)


def encode_gst(utc_s: float, rms_m: float, sigma_major_m: float, sigma_minor_m: float,
               orient_rad: float, sigma_lat_m: float, sigma_lon_m: float, sigma_alt_m: float,
               talker: str = "IN", *, decimals: NmeaDecimals = REFERENCE_DECIMALS) -> str:
    """GST, position error statistics (1 sigma). Invalid form: empty fields (nan inputs).

    ==  ==========================  ===================================
    #   field                       units / sign
    ==  ==========================  ===================================
    1   UTC of the associated GGA   hhmmss.ss
    2   RMS of range residuals      m
    3   semi-major axis             m, 1 sigma
    4   semi-minor axis             m, 1 sigma
    5   orientation of semi-major   degrees from true north, clockwise
    6   sigma latitude              m (north)
    7   sigma longitude             m (east)
    8   sigma altitude              m
    ==  ==========================  ===================================
    """
    _check_talker(talker)
    d = decimals
    sig = [_fixed(x, d.gst_sigma) for x in (sigma_lat_m, sigma_lon_m, sigma_alt_m)]
    fields = [_utc_parts(utc_s, d.time)[1], _fixed(rms_m, d.gst_sigma),
              _fixed(sigma_major_m, d.gst_sigma), _fixed(sigma_minor_m, d.gst_sigma),
              _angle_deg(orient_rad, d.gst_orient), *sig]
    return _frame(talker + "GST", fields)


def encode_zda(utc_s: float, talker: str = "IN", *,
               decimals: NmeaDecimals = REFERENCE_DECIMALS) -> str:
    """ZDA, UTC time and date; local zone written as 00,00 (the service runs on UTC).

    Fields: 1 UTC hhmmss.ss; 2 day dd; 3 month mm; 4 year yyyy; 5 zone hours;
    6 zone minutes. nan ``utc_s`` gives empty time, date and zone fields.
    """
    _check_talker(talker)
    date, hhmmss = _utc_parts(utc_s, decimals.time)
    if date is None:
        return _frame(talker + "ZDA", ["", "", "", "", "", ""])
    fields = [hhmmss, f"{date.day:02d}", f"{date.month:02d}", f"{date.year:04d}", "00", "00"]
    return _frame(talker + "ZDA", fields)


# ---------------------------------------------------------------- heading and rates

def encode_hdt(heading_rad: float, talker: str = "IN", *,
               decimals: NmeaDecimals = REFERENCE_DECIMALS) -> str:
    """HDT, true heading: 1 degrees [0, 360) clockwise from true north; 2 ``T``.

    HDT has no status: nan gives the null form ``$INHDT,,T*0B``.
    """
    _check_talker(talker)
    return _frame(talker + "HDT", [_angle_deg(heading_rad, decimals.heading), "T"])


def encode_ths(heading_rad: float, mode: str = "A", talker: str = "IN", *,
               decimals: NmeaDecimals = REFERENCE_DECIMALS) -> str:
    """THS, true heading and status: 1 degrees [0, 360) clockwise; 2 mode.

    Mode: A autonomous, E estimated (DR), M manual, S simulator, V not valid.
    nan heading or mode V gives the invalid form ``$INTHS,,V*1E``.
    """
    _check_talker(talker)
    _check_letter(mode, "AEMSV", "THS mode")
    if mode == "V" or not math.isfinite(heading_rad):
        return _frame(talker + "THS", ["", "V"])
    return _frame(talker + "THS", [_angle_deg(heading_rad, decimals.heading), mode])


def encode_rot(rate_rad_s: float, valid: bool = True, talker: str = "IN", *,
               decimals: NmeaDecimals = REFERENCE_DECIMALS) -> str:
    """ROT, rate of turn: 1 deg/min, **+ bow turning to starboard** (= + yaw rate
    about body z-down); 2 status A valid / V invalid.

    Not valid or nan: empty value and V (``$INROT,,V``).
    """
    _check_talker(talker)
    if not (valid and math.isfinite(rate_rad_s)):
        return _frame(talker + "ROT", ["", "V"])
    return _frame(talker + "ROT", [_fixed(math.degrees(rate_rad_s) * 60.0, decimals.rot), "A"])


# ---------------------------------------------------------------- speed logs

def _speed_pair(long_mps: float, trans_mps: float, valid: bool, d: int) -> list[str]:
    if not (valid and math.isfinite(long_mps)):
        return ["", "", "V"]
    return [_knots(long_mps, d), _knots(trans_mps, d), "A"]


def encode_vbw(water_long_mps: float, water_trans_mps: float, water_valid: bool,
               ground_long_mps: float = NAN, ground_trans_mps: float = NAN,
               ground_valid: bool = False, talker: str = "VD", *,
               decimals: NmeaDecimals = REFERENCE_DECIMALS) -> str:
    """VBW, dual ground/water speed (NMEA 3 form, stern fields empty and V).

    ==  ==============================  =====================================
    #   field                           units / sign
    ==  ==============================  =====================================
    1   longitudinal water speed        knots, + forward ("-" = astern)
    2   transverse water speed          knots, + starboard ("-" = port)
    3   water status                    A / V
    4   longitudinal ground speed       knots, + forward
    5   transverse ground speed         knots, + starboard
    6   ground status                   A / V
    7,8 stern transverse water, status  empty, V
    9,10 stern transverse ground,status empty, V
    ==  ==============================  =====================================

    A pair that is not valid, or whose longitudinal speed is nan, is written
    empty with status V.
    """
    _check_talker(talker)
    d = decimals.speed
    fields = [*_speed_pair(water_long_mps, water_trans_mps, water_valid, d),
              *_speed_pair(ground_long_mps, ground_trans_mps, ground_valid, d),
              "", "V", "", "V"]
    return _frame(talker + "VBW", fields)


def encode_vhw(heading_true_rad: float, speed_water_mps: float, talker: str = "VW", *,
               decimals: NmeaDecimals = REFERENCE_DECIMALS) -> str:
    """VHW, water speed and heading.

    Fields: 1,2 heading true deg, T; 3,4 heading magnetic (empty), M;
    5,6 speed through water knots (+ forward), N; 7,8 same in km/h, K.
    """
    _check_talker(talker)
    d = decimals
    fields = [_angle_deg(heading_true_rad, d.vhw_heading), "T", "", "M",
              _knots(speed_water_mps, d.speed), "N", _kmh(speed_water_mps, d.speed), "K"]
    return _frame(talker + "VHW", fields)
