"""NMEA 0183 input: one line of bytes in, a typed record or a counted rejection out.

Problem: GNSS receivers, gyrocompasses and speed logs send NMEA text that is
often truncated, mis-framed, zero-filled or flagged invalid. The navigation
engines need typed SI records (:mod:`seapath.fusion.types`) and the health
monitor needs to know how many lines were refused and why. Bad bytes never
raise: :meth:`NmeaDecoder.decode` returns :class:`Decoded` or
:class:`Rejection`, and counts every line exactly once.

Pipeline and assumptions:

1. Framing (:mod:`seapath.io.nmea_frame`): IEC 61162-450 ``UdPbC\\0`` header
   and TAG blocks stripped and checked (the TAG dict is returned beside the
   message for source ids and loss counting); sentence checksum mandatory.
2. Routing (:data:`ROUTES`): sentence formatter -> handler with a minimum
   number of data fields (after the address, so ``$PSXN,23,...`` counts ``23``);
   explicit ``None`` rows are ignored sentences. Unknown or short sentences are
   rejected before any decoder runs; extra trailing fields are tolerated
   (newer NMEA versions append fields).
3. Tokenising with pynmea2 1.19 (``parse(check=True)`` on the re-framed
   sentence, then its ``data`` list). pynmea2's typed attributes are not used:
   they raise on malformed fields and read ``nan`` as a number. THS is unknown
   to pynmea2 1.19, so its fields are split here (row flag ``pynmea2=False``).
4. Handlers convert fields with the strict converters of
   :mod:`seapath.io.nmea_fields`: empty field = no data
   (nan / None); ``nan``/``inf`` text is NON_FINITE; anything else that is not
   a plain decimal number, or a letter outside its set, is BAD_FIELD. When
   the quantity a sentence exists for is empty or flagged invalid (GGA quality
   0, RMC/ROT/VBW status V, VTG/RMC mode N, THS mode V, null HDT) the line is
   INVALID_DATA, not a parse error.

Time: the record time ``t`` is the caller's (log time tag or receive time),
never the sentence's; UTC from RMC (date+time) and ZDA becomes
:class:`~seapath.fusion.types.UtcTime`. RMC position is not decoded (GGA
carries position with height and quality). GGA height is ellipsoidal:
``h = altitude + geoid separation``; an empty separation (Seapath 320 style)
uses ``NmeaInputPolicy.geoid_sep_if_empty_m`` (nan by default, so h is nan).
Speeds in knots (or km/h) become m/s; angles become radians, headings in
[0, 2 pi). GST sigmas reach fixes through :class:`NmeaGnssAssembler`.

Default policy (:class:`NmeaInputPolicy`, each item configurable):

* GGA quality 0 is INVALID_DATA; 1-9 are accepted and carried in
  ``GnssFix.quality`` (6 = DR / Seapath free inertial, 7 manual, 8 simulator)
  so that the consumer's gate decides.
* RMC/VTG FAA modes A, D, F, P, R are data; E (dead reckoning), M, S and N
  are INVALID_DATA; an absent mode (pre-2.3 sentences) is accepted. RMC status
  V or navigational status V rejects the whole sentence, its UTC included
  (a receiver without a fix may not yet know the leap seconds).
* THS modes A and E are data; M, S and V are INVALID_DATA; empty is INVALID_DATA
  (IEC 61162-1 ed.5: the mode "should not be null").
* Checksums: see :mod:`seapath.io.nmea_frame` (mandatory, two digits).
"""
from __future__ import annotations

import math
import re
from collections import Counter
from dataclasses import dataclass, replace
from typing import Any, Callable, Mapping, Sequence

import pynmea2

from seapath.fusion.types import CourseOverGround, GnssFix, Heading, SpeedLog, UtcTime
from seapath.io.codec import SentenceTable, decode_rows, wire_width
from seapath.io.nmea import KNOT_MPS
from seapath.io.nmea_fields import (angle_ddmm, ddmmyy, field_at, heading_deg, in_range, integer,
                                    knots_or_kmh, letter, num, required, time_of_day, units,
                                    utc_seconds)
from seapath.io.nmea_frame import Frame, FramingPolicy, Reject, unframe
from seapath.io.nmea_records import (ACCEPTED, Decoded, GnssErrorStats, RateOfTurn, Reason,
                                     Record, Rejection, SxnAttitude, SxnQuality, SxnRates,
                                     frozen_tags)
from seapath.io.psxn import PSXN20, PSXN23, PSXN24

__all__ = ["NmeaInputPolicy", "NmeaDecoder", "NmeaGnssAssembler", "TagSequenceMonitor",
           "Route", "ROUTES", "Reason", "Decoded", "Rejection", "ACCEPTED"]

NAN = math.nan
TWO_PI = 2.0 * math.pi
_ADDRESS = re.compile(r"[A-Z0-9]{5}|P[A-Z0-9]{3,}")


@dataclass(frozen=True)
class NmeaInputPolicy:
    """Tolerances of the decoder. Defaults are strict and documented in the module text."""

    framing: FramingPolicy = FramingPolicy()
    geoid_sep_if_empty_m: float = NAN        # used when GGA field 11 is empty
    reject_gga_quality: frozenset[int] = frozenset({0})
    accept_faa_modes: str = "ADFPR"          # RMC/VTG mode letters taken as valid data
    accept_ths_modes: str = "AE"             # THS: autonomous, estimated


@dataclass(frozen=True)
class _Ctx:
    t: float
    address: str
    policy: NmeaInputPolicy


# ---------------------------------------------------------------- sentence handlers

def _gga(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    """GGA -> GnssFix; quality 0 (or a policy-rejected quality) is INVALID_DATA."""
    time_of_day(f, 0)
    quality = integer(f, 5, "GGA quality")
    if quality is None or quality in c.policy.reject_gga_quality:
        raise Reject(Reason.INVALID_DATA, f"GGA quality {field_at(f, 5)!r}: no fix")
    in_range(quality, 0, 9, "GGA quality")
    letter(f, 9, "M", "altitude unit")
    letter(f, 11, "M", "geoid separation unit")
    lat = required(angle_ddmm(f, 1, "NS", 90, "latitude"), "latitude")
    lon = required(angle_ddmm(f, 3, "EW", 180, "longitude"), "longitude")
    sep = num(f, 10, "geoid separation")
    if field_at(f, 10) == "":
        sep = c.policy.geoid_sep_if_empty_m
    nsat = integer(f, 6, "satellites")
    hdop = in_range(num(f, 7, "HDOP"), 0.0, 1e4, "HDOP")
    fix = GnssFix(t=c.t, lat=lat, lon=lon, h=num(f, 8, "altitude") + sep, quality=quality,
                  nsat=-1 if nsat is None else nsat, hdop=hdop, geoid_sep=sep)
    return (fix,)


def _check_mode(mode: str, c: _Ctx, what: str) -> None:
    if mode and mode not in c.policy.accept_faa_modes:
        raise Reject(Reason.INVALID_DATA, f"{what} mode {mode!r} is not valid data")


def _course_speed(course_deg: float, speed_mps: float, c: _Ctx) -> CourseOverGround:
    if math.isnan(course_deg) and math.isnan(speed_mps):
        raise Reject(Reason.INVALID_DATA, "course and speed are empty (no data)")
    in_range(course_deg, 0.0, 360.0, "course")
    in_range(speed_mps, 0.0, 1e4, "speed over ground")
    return CourseOverGround(t=c.t, course=math.radians(course_deg) % TWO_PI, speed=speed_mps)


def _rmc(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    """RMC (11, 12 or 13 data fields) -> CourseOverGround (+ UtcTime if date and time)."""
    status = letter(f, 1, "AV", "RMC status")
    mode, nav = letter(f, 11, "ADEFMNPRS", "RMC mode"), letter(f, 12, "SCUV", "RMC nav status")
    if status != "A" or nav == "V":
        raise Reject(Reason.INVALID_DATA, f"RMC status {status!r}, nav status {nav!r}: not valid")
    _check_mode(mode, c, "RMC")
    angle_ddmm(f, 2, "NS", 90, "latitude")     # position is checked, not used (GGA has it)
    angle_ddmm(f, 4, "EW", 180, "longitude")
    num(f, 9, "magnetic variation")
    letter(f, 10, "EW", "magnetic variation E/W")
    tod = time_of_day(f, 0)
    cog = _course_speed(num(f, 7, "course"), num(f, 6, "speed [kn]") * KNOT_MPS, c)
    if math.isnan(tod) or field_at(f, 8) == "":
        return (cog,)
    return cog, UtcTime(t=c.t, utc=utc_seconds(*ddmmyy(field_at(f, 8)), tod))


def _vtg(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    """VTG, new form (unit letters, optional mode) or pre-2.3 form of 4 numbers."""
    if field_at(f, 1) == "T":
        if len(f) < 8:
            raise Reject(Reason.TOO_FEW_FIELDS, f"VTG with unit letters needs 8 fields, found {len(f)}")
        _check_mode(letter(f, 8, "ADEFMNPRS", "VTG mode"), c, "VTG")
        num(f, 2, "magnetic course")
        units(f, ((3, "M"), (5, "N"), (7, "K")), "VTG")
        return (_course_speed(num(f, 0, "course"), knots_or_kmh(f, 4, 6, "speed"), c),)
    num(f, 1, "magnetic course")
    return (_course_speed(num(f, 0, "course"), knots_or_kmh(f, 2, 3, "speed"), c),)


def _gst(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    """GST -> GnssErrorStats (merged into fixes by NmeaGnssAssembler)."""
    names = ("rms", "semi-major", "semi-minor", "sigma lat", "sigma lon", "sigma alt")
    vals = [in_range(num(f, i, n), 0.0, 1e7, n) for i, n in zip((1, 2, 3, 5, 6, 7), names)]
    if all(math.isnan(v) for v in vals[3:]):
        raise Reject(Reason.INVALID_DATA, "GST sigmas are empty (no data)")
    orient = math.radians(in_range(num(f, 4, "orientation"), -360.0, 360.0, "orientation"))
    return (GnssErrorStats(c.t, time_of_day(f, 0), *vals[:3], orient % TWO_PI, *vals[3:]),)


def _zda(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    """ZDA -> UtcTime (zone fields describe local time and are not needed for UTC)."""
    tod = required(time_of_day(f, 0), "ZDA time")
    day, month, year = (integer(f, i, n) for i, n in ((1, "day"), (2, "month"), (3, "year")))
    if day is None or month is None or year is None:
        raise Reject(Reason.INVALID_DATA, "ZDA date is empty (no data)")
    return (UtcTime(t=c.t, utc=utc_seconds(year, month, day, tod)),)


def _hdt(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    """HDT -> Heading; the null form ``$--HDT,,T`` is INVALID_DATA."""
    letter(f, 1, "T", "HDT unit")
    heading = required(heading_deg(f, 0, "heading"), "heading")
    return (Heading(t=c.t, heading=heading, source=c.address),)


def _ths(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    """THS -> Heading; mode V (or a mode outside the policy) is INVALID_DATA."""
    mode = letter(f, 1, "AEMSV", "THS mode")
    if mode not in c.policy.accept_ths_modes or mode == "":
        raise Reject(Reason.INVALID_DATA, f"THS mode {mode!r} is not valid data")
    heading = required(heading_deg(f, 0, "heading"), "heading")
    return (Heading(t=c.t, heading=heading, source=c.address),)


def _rot(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    """ROT deg/min (+ bow to starboard) -> RateOfTurn rad/s; status V is INVALID_DATA."""
    if letter(f, 1, "AV", "ROT status") != "A":
        raise Reject(Reason.INVALID_DATA, "ROT status is not A")
    rate = required(num(f, 0, "rate of turn"), "rate of turn")
    return (RateOfTurn(t=c.t, rate=math.radians(rate) / 60.0, source=c.address),)


def _speed_pair(f: Sequence[str], i: int, ground: bool, c: _Ctx) -> tuple[Record, ...]:
    what = "ground" if ground else "water"
    status = letter(f, i + 2, "AV", f"VBW {what} status")
    long_kn = num(f, i, f"{what} longitudinal speed")
    trans_kn = num(f, i + 1, f"{what} transverse speed")
    if status != "A" or math.isnan(long_kn):
        return ()
    return (SpeedLog(t=c.t, longitudinal=long_kn * KNOT_MPS, transverse=trans_kn * KNOT_MPS,
                     ground=ground),)


def _vbw(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    """VBW -> SpeedLog through water, and over ground when that pair is valid.

    Signs as in the sentence: longitudinal + forward, transverse + starboard.
    """
    records = _speed_pair(f, 0, False, c) + _speed_pair(f, 3, True, c)
    if not records:
        raise Reject(Reason.INVALID_DATA, "VBW water and ground speeds are both not valid")
    return records


def _vhw(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    """VHW -> SpeedLog through water (longitudinal only; its heading is not used)."""
    heading_deg(f, 0, "VHW heading")
    num(f, 2, "VHW magnetic heading")
    units(f, ((1, "T"), (3, "M"), (5, "N"), (7, "K")), "VHW")
    speed = required(knots_or_kmh(f, 4, 6, "water speed"), "water speed")
    return (SpeedLog(t=c.t, longitudinal=speed, ground=False),)


def _sxn_message(table: SentenceTable, f: Sequence[str]) -> Any:
    """A ``$PSXN`` row decoded by its table in :mod:`seapath.io.psxn`, the rule it is encoded by
    (``f[0]`` is the sub-address); every value field empty is invalid data."""
    body = f[1:1 + wire_width(table.rows)]
    if all(not x.strip() for x in body):
        raise Reject(Reason.INVALID_DATA, f"PSXN,{f[0]} fields are all empty (no data)")
    return table.message(**decode_rows(table.rows, body))


def _sxn20(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    q = _sxn_message(PSXN20, f)
    if any(v not in (0, 1, 2) for v in (q.horizontal, q.height, q.heading, q.roll_pitch)):
        raise Reject(Reason.BAD_FIELD, f"PSXN,20: expected qualities 0/1/2, found {f[1:5]}")
    return (SxnQuality(c.t, q.horizontal, q.height, q.heading, q.roll_pitch),)


def _sxn23(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    """``$PSXN,23``: roll + port up, pitch + bow up, heave + down (= our conventions)."""
    a = _sxn_message(PSXN23, f)
    return (SxnAttitude(c.t, a.roll, a.pitch, a.heading, a.heave_down),)


def _sxn24(f: Sequence[str], c: _Ctx) -> tuple[Record, ...]:
    """``$PSXN,24``: rad/s about x, y, z (+ port up, + bow up, + to starboard), m/s + down."""
    r = _sxn_message(PSXN24, f)
    return (SxnRates(c.t, r.roll_rate, r.pitch_rate, r.yaw_rate, r.heave_rate_down),)


# ---------------------------------------------------------------- routing table

Handler = Callable[[Sequence[str], _Ctx], "tuple[Record, ...]"]


@dataclass(frozen=True)
class Route:
    """One routing row: handler (None = ignore), minimum data fields, pynmea2 tokenising."""

    handler: Handler | None
    min_fields: int = 0
    pynmea2: bool = True


_IGNORE = Route(None)

ROUTES: Mapping[str, Route] = {
    # key       handler  min data fields  (key: formatter, or proprietary address[,id])
    "GGA": Route(_gga, 12),        # through geoid separation unit; age/station optional
    "RMC": Route(_rmc, 11),        # 11 (pre-2.3), 12 (mode), 13 (nav status, 4.10)
    "VTG": Route(_vtg, 4),         # 4 (old form) or 8-9 (unit letters [+ mode])
    "GST": Route(_gst, 8),
    "ZDA": Route(_zda, 4),         # zone fields optional
    "HDT": Route(_hdt, 2),
    "THS": Route(_ths, 2, pynmea2=False),   # pynmea2 1.19 does not know THS
    "ROT": Route(_rot, 2),
    "VBW": Route(_vbw, 6),         # 6 (NMEA 2) or 10 (stern fields, NMEA 3)
    "VHW": Route(_vhw, 6),
    "PSXN,20": Route(_sxn20, 5),
    "PSXN,23": Route(_sxn23, 5),
    "PSXN,24": Route(_sxn24, 5),
    # explicit ignore rows: known sentences this service does not use
    "GSA": _IGNORE, "GSV": _IGNORE, "GLL": _IGNORE, "GNS": _IGNORE, "GRS": _IGNORE,
    "GBS": _IGNORE, "DTM": _IGNORE, "TXT": _IGNORE, "HDG": _IGNORE, "HDM": _IGNORE,
    "XDR": _IGNORE, "MWV": _IGNORE, "DPT": _IGNORE, "DBT": _IGNORE, "MTW": _IGNORE,
    "VDM": _IGNORE, "VDO": _IGNORE, "PSXN,21": _IGNORE, "PSXN,22": _IGNORE,
    "PASHR": _IGNORE, "PRDID": _IGNORE, "PHTRO": _IGNORE, "PHLIN": _IGNORE,
}

_SUBTYPED = frozenset({"PSXN"})     # proprietary addresses routed by their first field


def _route_key(address: str, fields: Sequence[str]) -> str:
    if not _ADDRESS.fullmatch(address):
        raise Reject(Reason.GARBLED, f"expected a 5-character address or P+maker, found {address[:12]!r}")
    if address.startswith("P"):
        return f"{address},{fields[0]}" if address in _SUBTYPED and fields else address
    return address[2:]


def _tokens(frame: Frame, route: Route) -> list[str]:
    """Data fields of the sentence, tokenised by pynmea2 where it knows the sentence."""
    if not route.pynmea2:
        return frame.body.split(",")[1:]
    try:
        msg = pynmea2.parse(frame.start + frame.body)     # the checksum: verified by unframe
    except pynmea2.ParseError as e:
        raise Reject(Reason.GARBLED, f"pynmea2: {e.args[0][0]}") from None
    data = list(msg.data)
    return data[1:] if isinstance(msg, pynmea2.ProprietarySentence) and data[:1] == [""] else data


# ---------------------------------------------------------------- the decoder

def _as_bytes(line: bytes | str) -> bytes:
    if isinstance(line, (bytes, bytearray, memoryview)):
        return bytes(line)
    try:
        return line.encode("latin-1")          # lossless for text read as latin-1
    except UnicodeEncodeError:
        return line.encode("utf-8", errors="surrogatepass")


class NmeaDecoder:
    """Decode NMEA lines into records; count every line once under ``accepted`` or a Reason.

    ``decode(line, t)`` never raises for any content of ``line``. ``counts`` is a
    Counter keyed by ``"accepted"`` and the Reason values (``"bad_checksum"``, ...).
    """

    def __init__(self, policy: NmeaInputPolicy | None = None,
                 routes: Mapping[str, Route] = ROUTES) -> None:
        self.policy = policy or NmeaInputPolicy()
        self.routes = routes
        self.counts: Counter[str] = Counter()

    @property
    def total(self) -> int:
        """Number of lines decoded so far (accepted + rejected)."""
        return sum(self.counts.values())

    def decode(self, line: bytes | str, t: float) -> Decoded | Rejection:
        """Decode one line received at sensor time ``t`` [s]."""
        raw = _as_bytes(line)
        tags: dict[str, str] = {}
        try:
            frame = unframe(raw, self.policy.framing)
            tags = frame.tags
            result: Decoded | Rejection = self._route(frame, raw, t)
        except Reject as r:
            result = Rejection(t, r.reason, r.message, raw, frozen_tags(r.tags or tags))
        self.counts[ACCEPTED if isinstance(result, Decoded) else result.reason.value] += 1
        return result

    def _route(self, frame: Frame, raw: bytes, t: float) -> Decoded:
        address, *fields = frame.body.split(",")
        key = _route_key(address, fields)
        route = self.routes.get(key)
        if route is None:
            raise Reject(Reason.UNKNOWN_SENTENCE, f"no route for sentence {key!r} ({address})")
        if route.handler is None:
            raise Reject(Reason.IGNORED, f"sentence {key!r} is ignored by the routing table")
        if len(fields) < route.min_fields:
            raise Reject(Reason.TOO_FEW_FIELDS, f"{key} needs at least {route.min_fields} "
                                                f"fields, found {len(fields)}")
        records = route.handler(_tokens(frame, route), _Ctx(t, address, self.policy))
        return Decoded(t, address, records, raw, frozen_tags(frame.tags))


# ---------------------------------------------------------------- stateful helpers

class NmeaGnssAssembler:
    """Merge GST sigmas into the GGA fixes that follow them.

    A receiver sends GST once per epoch, usually after its GGA. The latest GST
    of a source (TAG ``s:`` + talker) is applied to every later GnssFix of that
    source whose time satisfies ``0 <= fix.t - gst.t <= max_age_s``; so a fix
    may carry the sigmas of the previous epoch, never of a future one or of a
    stale one. ``feed`` returns the records to pass on: fixes (with sigmas when
    a fresh GST exists) and every other record unchanged; GST records are
    consumed, rejections give ``()``.
    """

    def __init__(self, max_age_s: float = 1.5) -> None:
        self.max_age_s = max_age_s
        self._gst: dict[tuple[str, str], GnssErrorStats] = {}

    def feed(self, result: Decoded | Rejection) -> tuple[Record, ...]:
        if isinstance(result, Rejection):
            return ()
        key = (result.tags.get("s", ""), result.talker)
        out: list[Record] = []
        for rec in result.records:
            if isinstance(rec, GnssErrorStats):
                self._gst[key] = rec
            elif isinstance(rec, GnssFix):
                out.append(self._with_sigmas(rec, self._gst.get(key)))
            else:
                out.append(rec)
        return tuple(out)

    def _with_sigmas(self, fix: GnssFix, gst: GnssErrorStats | None) -> GnssFix:
        if gst is None or not 0.0 <= fix.t - gst.t <= self.max_age_s:
            return fix
        return replace(fix, sigma_n=gst.sigma_lat, sigma_e=gst.sigma_lon, sigma_d=gst.sigma_alt)


class TagSequenceMonitor:
    """Count lost, repeated and restarted IEC 61162-450 line counts (TAG ``n:``) per source ``s:``.

    A forward gap of k counts k - 1 lost lines; an equal count is a duplicate;
    a smaller count (sender restart or wrap, whose range is not standardised
    in the text available) is counted as a reset and restarts the sequence.
    """

    def __init__(self) -> None:
        self._last: dict[str, int] = {}
        self.lost: Counter[str] = Counter()
        self.duplicates: Counter[str] = Counter()
        self.resets: Counter[str] = Counter()

    def update(self, tags: Mapping[str, str]) -> int:
        """Account for one line's tags; return the number of lines lost just before it."""
        n_text, source = tags.get("n", ""), tags.get("s", "")
        if not n_text.isdigit():
            return 0
        n, last = int(n_text), self._last.get(source)
        self._last[source] = n
        if last is None:
            return 0
        if n == last:
            self.duplicates[source] += 1
        elif n < last:
            self.resets[source] += 1
        elif n > last + 1:
            self.lost[source] += n - last - 1
            return n - last - 1
        return 0
