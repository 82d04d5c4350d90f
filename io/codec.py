"""Declarative field tables for telegram codecs: one table row per field, one generic engine.

Problem: every MRU telegram family (Seatex PSXN, Ashtech PASHR, RDI PRDID,
iXblue PHTRO/PHLIN, TSS1, Kongsberg EM binary) has its own units, signs,
decimals and invalid forms. Writing each encoder and decoder by hand invites
the classic marine failure, a sign slip in one format. Here a family module
only declares a table of :class:`Field` rows (attribute, wire scale with the
sign folded in, format, unit, sign convention in words) and the engine in
this module encodes and decodes it, symmetrically.

Assumptions and conventions:

* Message objects are frozen dataclasses in **SI and the conventions of
  :mod:`seapath.fusion`** (radians, metres; roll + starboard down = port up,
  pitch + bow up, heave + down, yaw + bow to starboard). A row's ``scale``
  converts to the wire: ``wire = value * scale`` (``-100`` writes metres + down
  as centimetres + up). Decoding divides by the same scale.
* Unknown is ``nan`` in the message and an **empty field** on the wire for
  NMEA-style text; binary and fixed-column formats state their own invalid
  representation in their module.
* A printed value is rounded once; a value that rounds to zero is printed
  without a minus sign (``-0.00`` never appears; ``%+`` formats print ``+0.00``).
* Decoders raise :class:`~seapath.io.nmea_frame.Reject` with a
  :class:`~seapath.io.nmea_records.Reason`; :class:`CountingDecoder` turns that
  into counted :class:`Rejection` records and never raises.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Callable, Generic, Sequence, TypeVar

from seapath.io import nmea
from seapath.io.nmea_fields import in_range, num, time_of_day
from seapath.io.nmea_frame import FramingPolicy, Reject, unframe
from seapath.io.nmea_records import ACCEPTED, Reason, Rejection

NAN = math.nan
DEG_PER_RAD = 180.0 / math.pi   # the scale of an angle field: radians -> degrees
M = TypeVar("M")


# ---------------------------------------------------------------- number printing

def fixed(x: float, fmt: str) -> str:
    """``fmt % x`` without ``-0``; ``""`` if ``x`` is not finite."""
    if not math.isfinite(x):
        return ""
    s = fmt % x
    if float(s) == 0.0:
        s = fmt % 0.0
    return s


# ---------------------------------------------------------------- field rows

@dataclass(frozen=True)
class Field:
    """One numeric field: ``wire = getattr(msg, attr) * scale`` printed with ``fmt``.

    ``lo``/``hi`` bound the wire value on decoding (outside: BAD_FIELD).
    ``kind``: ``num`` plain number; ``heading`` degrees wrapped to [0, 360)
    after rounding; ``utc`` seconds since 1970 printed as ``hhmmss.ss``
    (decimals from ``fmt``, e.g. ``%.3f``), decoded as seconds of the UTC day;
    ``int`` an integer flag (``fmt`` such as ``%d``).
    """

    attr: str
    scale: float = 1.0
    fmt: str = "%.2f"
    unit: str = ""
    sign: str = ""
    kind: str = "num"
    lo: float = -math.inf
    hi: float = math.inf


@dataclass(frozen=True)
class Literal:
    """A fixed text field (unit letters such as ``T``); checked on decoding (empty allowed).

    With ``with_attr`` the letter is written only when that attribute is finite
    (the invalid form of a sentence leaves the unit letter empty too).
    """

    text: str
    with_attr: str = ""


@dataclass(frozen=True)
class SignLetter:
    """A magnitude plus a letter for its sign (iXblue ``1.25,P``): two wire fields.

    ``pos``/``neg`` are the letters for a positive/negative *wire* value
    ``getattr(msg, attr) * scale``.
    """

    attr: str
    scale: float
    fmt: str
    pos: str
    neg: str
    unit: str = ""
    sign: str = ""


Row = Field | Literal | SignLetter


def _decimals(fmt: str) -> int:
    return int(fmt.split(".")[1].rstrip("f")) if "." in fmt else 0


def _encode_field(row: Field, value: float) -> str:
    if row.kind == "heading":
        return nmea._angle_deg(value, _decimals(row.fmt))
    if row.kind == "utc":
        return nmea._utc_parts(value, _decimals(row.fmt))[1]
    if row.kind == "int":
        return "" if value is None else row.fmt % value
    return fixed(value * row.scale, row.fmt)


def encode_rows(rows: Sequence[Row], msg: Any) -> list[str]:
    """The wire fields of ``msg`` according to ``rows``."""
    out: list[str] = []
    for row in rows:
        if isinstance(row, Literal):
            known = not row.with_attr or math.isfinite(getattr(msg, row.with_attr))
            out.append(row.text if known else "")
        elif isinstance(row, SignLetter):
            wire = getattr(msg, row.attr) * row.scale
            if not math.isfinite(wire):
                out += ["", ""]
                continue
            mag = fixed(abs(wire), row.fmt)
            out += [mag, row.neg if wire < 0 and float(mag) != 0.0 else row.pos]
        else:
            out.append(_encode_field(row, getattr(msg, row.attr)))
    return out


def _row_encoder(row: Row) -> Callable[[Any], str]:
    """One row's wire text by :func:`encode_rows`' rules, the row's constants bound once (a
    :class:`SignLetter`'s two fields joined by their comma): the 200 Hz telegrams' encoder."""
    if isinstance(row, Literal):
        text, attr = row.text, row.with_attr
        if not attr:
            return lambda msg: text
        return lambda msg: text if math.isfinite(getattr(msg, attr)) else ""
    if isinstance(row, SignLetter):
        sl = row

        def sign_letter(msg: Any) -> str:
            wire = getattr(msg, sl.attr) * sl.scale
            if not math.isfinite(wire):
                return ","
            mag = fixed(abs(wire), sl.fmt)
            return f"{mag},{sl.neg if wire < 0 and float(mag) != 0.0 else sl.pos}"
        return sign_letter
    attr = row.attr
    if row.kind != "num":
        return lambda msg: _encode_field(row, getattr(msg, attr))
    scale, fmt = row.scale, row.fmt
    return lambda msg: fixed(getattr(msg, attr) * scale, fmt)


def _decode_field(row: Field, f: Sequence[str], i: int) -> Any:
    if row.kind == "utc":
        return time_of_day(f, i)
    if row.kind == "int":
        text = f[i] if i < len(f) else ""
        if text == "":
            return None
        if not text.isdigit() or len(text) > 6:
            raise Reject(Reason.BAD_FIELD, f"{row.attr}: expected an integer, found {text!r}")
        return int(text)
    wire = in_range(num(f, i, row.attr), row.lo, row.hi, row.attr)
    if row.kind == "heading":
        wire = in_range(wire, 0.0, 360.0, row.attr) % 360.0
    return wire / row.scale


def decode_rows(rows: Sequence[Row], f: Sequence[str]) -> dict[str, Any]:
    """Attribute values decoded from the wire fields ``f`` (raises Reject)."""
    values: dict[str, Any] = {}
    i = 0
    for row in rows:
        if isinstance(row, Literal):
            text = f[i] if i < len(f) else ""
            if text not in ("", row.text):
                raise Reject(Reason.BAD_FIELD, f"field {i + 1}: expected {row.text!r}, found {text!r}")
            i += 1
        elif isinstance(row, SignLetter):
            mag = in_range(num(f, i, row.attr), 0.0, math.inf, row.attr)
            letter = f[i + 1] if i + 1 < len(f) else ""
            if letter not in (row.pos, row.neg, ""):
                raise Reject(Reason.BAD_FIELD, f"{row.attr}: expected {row.pos} or {row.neg}, found {letter!r}")
            values[row.attr] = (-mag if letter == row.neg else mag) / row.scale
            i += 2
        else:
            values[row.attr] = _decode_field(row, f, i)
            i += 1
    return values


def wire_width(rows: Sequence[Row]) -> int:
    """Number of wire fields the rows occupy."""
    return sum(2 if isinstance(r, SignLetter) else 1 for r in rows)


# ---------------------------------------------------------------- NMEA-framed sentences

@dataclass(frozen=True)
class SentenceTable(Generic[M]):
    """A proprietary NMEA sentence: ``$`` + address + ``prefix`` fields + table rows + ``*hh``."""

    address: str
    prefix: tuple[str, ...]
    rows: tuple[Row, ...]
    message: type
    require_checksum: bool = True

    def encode(self, msg: M) -> str:
        """The sentence without CR LF (checksum upper-case hex); the fields of :func:`encode_rows`."""
        head, encoders = self._encoders
        return nmea.sentence(",".join([head, *[f(msg) for f in encoders]]) if encoders else head)

    @cached_property
    def _encoders(self) -> tuple[str, tuple[Callable[[Any], str], ...]]:
        return ",".join([self.address, *self.prefix]), tuple(_row_encoder(r) for r in self.rows)

    def decode(self, raw: bytes | str) -> M:
        """The message of one sentence line (raises Reject naming what was wrong)."""
        data = raw.encode("latin-1") if isinstance(raw, str) else bytes(raw)
        frame = unframe(data, FramingPolicy(require_checksum=self.require_checksum))
        address, *fields = frame.body.split(",")
        head = fields[:len(self.prefix)]
        if address != self.address or tuple(head) != self.prefix:
            raise Reject(Reason.UNKNOWN_SENTENCE, f"expected ${self.address},{','.join(self.prefix)}, "
                                                  f"found ${frame.body[:16]}")
        body = fields[len(self.prefix):]
        if len(body) < wire_width(self.rows):
            raise Reject(Reason.TOO_FEW_FIELDS, f"{self.address} needs {wire_width(self.rows)} "
                                                f"fields, found {len(body)}")
        return self.message(**decode_rows(self.rows, body))


# ---------------------------------------------------------------- counting front end

class CountingDecoder(Generic[M]):
    """Wrap a ``decode(raw) -> message`` function: never raises, counts every input once.

    ``decode`` returns the message or a :class:`Rejection`; ``counts`` is keyed by
    ``"accepted"`` and the :class:`Reason` values.
    """

    def __init__(self, decode: Callable[[bytes], M], name: str = "") -> None:
        self._decode = decode
        self.name = name
        self.counts: Counter[str] = Counter()
        self.internal_errors = 0           # exceptions other than Reject: decoder bugs (fuzz checks 0)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def decode(self, raw: bytes, t: float = NAN) -> M | Rejection:
        try:
            msg = self._decode(raw)
        except Reject as r:
            self.counts[r.reason.value] += 1
            return Rejection(t, r.reason, r.message, bytes(raw))
        except (ValueError, TypeError, OverflowError, UnicodeError, IndexError) as e:
            # a decoder bug must not stop navigation; it is still counted and explained
            self.counts[Reason.GARBLED.value] += 1
            self.internal_errors += 1
            return Rejection(t, Reason.GARBLED, f"{self.name}: {type(e).__name__}: {e}", bytes(raw))
        self.counts[ACCEPTED] += 1
        return msg
