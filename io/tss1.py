"""TSS1 (Teledyne TSS "sounder" format): fixed-column ASCII attitude and heave, field table and codec.

Problem: echo sounders and motion compensators read TSS1 by column position,
with no checksum, so a single shifted character or a wrong sign corrupts
every sounding. Reference: the TSS1 descriptions of NovAtel, UHDAS and the Seapath
320 manual (App. A.12).

Line: 25 printable characters + CR LF (the transport adds CR LF)::

    :XXAAAA MHHHHQMRRRR MPPPP

=====  =====  ==================================================================
cols   width  content
=====  =====  ==================================================================
1      1      ``:``
2-3    2      horizontal acceleration, unsigned hex, 3.83 cm/s^2 per bit
4-7    4      vertical acceleration, two's-complement hex, 0.0625 cm/s^2 per bit, + up
8      1      space
9-13   5      heave, sign (space = +, ``-``) + 4 digits cm, **+ up** (= − ours)
14     1      status: ``F`` normal, ``f`` invalid or reduced (Seapath usage)
15-19  5      roll, sign + 4 digits 0.01 deg, + port up, **TSS roll** asin(sin φ cos θ)
20     1      space
21-25  5      pitch, sign + 4 digits 0.01 deg, + bow up
=====  =====  ==================================================================

The message carries the roll *as written* (``roll_tss``); the composer
applies the definition. Accelerations are zeros, as Seapath writes them
(``:000000``). Unknown (nan) or unrepresentable values (|heave| > 99.99 m,
|angle| > 99.99 deg) are written as zero digits with the status set to ``f``.
Worked example: ``:000000 -0032F 0250 -0125``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from seapath.io.codec import DEG_PER_RAD
from seapath.io.nmea_frame import Reject
from seapath.io.nmea_records import Reason

LINE_CHARS = 25


@dataclass(frozen=True)
class Tss1:
    """Accelerations [m/s^2], heave [m, + down, ours], status letter, roll_tss/pitch [rad]."""

    h_accel: float
    v_accel_up: float
    heave_down: float
    status: str
    roll_tss: float
    pitch: float


@dataclass(frozen=True)
class Col:
    """One column group: attribute, width, kind (lit, hex_u, hex_s, signed, letter), wire scale."""

    attr: str
    width: int
    kind: str
    scale: float = 1.0
    unit: str = ""


COLUMNS: tuple[Col, ...] = (
    Col(":", 1, "lit"),
    Col("h_accel", 2, "hex_u", 100.0 / 3.83, "3.83 cm/s^2"),
    Col("v_accel_up", 4, "hex_s", 100.0 / 0.0625, "0.0625 cm/s^2, + up"),
    Col(" ", 1, "lit"),
    Col("heave_down", 5, "signed", -100.0, "cm, + up"),
    Col("status", 1, "letter"),
    Col("roll_tss", 5, "signed", DEG_PER_RAD * 100.0, "0.01 deg, + port up"),
    Col(" ", 1, "lit"),
    Col("pitch", 5, "signed", DEG_PER_RAD * 100.0, "0.01 deg, + bow up"),
)
STATUS_LETTERS = "UuGgHhFf"
_LIMIT = {"hex_u": (0, 0xFF), "hex_s": (-0x8000, 0x7FFF), "signed": (-9999, 9999)}


def _ticks(col: Col, value: float) -> int | None:
    """Wire integer, or None if unknown or out of range."""
    if not math.isfinite(value):
        return None
    n = round(value * col.scale)
    lo, hi = _LIMIT[col.kind]
    return n if lo <= n <= hi else None


def _column(col: Col, n: int) -> str:
    if col.kind == "hex_u":
        return f"{n:02X}"
    if col.kind == "hex_s":
        return f"{n & 0xFFFF:04X}"
    return ("-" if n < 0 else " ") + f"{abs(n):04d}"


def encode(msg: Tss1) -> str:
    """The 25-character line (no CR LF). Unknown values -> zeros and status ``f``."""
    out, status_ok = [], True
    for col in COLUMNS:
        if col.kind == "lit":
            out.append(col.attr)
        elif col.kind == "letter":
            out.append("")                     # filled in below
        else:
            n = _ticks(col, getattr(msg, col.attr))
            status_ok &= n is not None or col.kind != "signed"
            out.append(_column(col, 0 if n is None else n))
    status = msg.status if status_ok else msg.status.lower()
    if len(status) != 1 or status not in STATUS_LETTERS:
        raise ValueError(f"TSS1 status must be one of {STATUS_LETTERS}, got {msg.status!r}")
    out[[c.kind for c in COLUMNS].index("letter")] = status
    return "".join(out)


def _parse(col: Col, text: str) -> float | str:
    if col.kind == "lit":
        if text != col.attr:
            raise Reject(Reason.GARBLED, f"TSS1: expected {col.attr!r}, found {text!r}")
        return ""
    if col.kind == "letter":
        if text not in STATUS_LETTERS:
            raise Reject(Reason.BAD_FIELD, f"TSS1 status: expected one of {STATUS_LETTERS}, found {text!r}")
        return text
    if col.kind in ("hex_u", "hex_s"):
        if any(c not in "0123456789ABCDEFabcdef" for c in text):
            raise Reject(Reason.BAD_FIELD, f"TSS1 {col.attr}: expected hex, found {text!r}")
        n = int(text, 16)
        if col.kind == "hex_s" and n >= 0x8000:
            n -= 0x10000
        return n / col.scale
    if text[0] not in " -" or not text[1:].isdigit() or not text[1:].isascii():
        raise Reject(Reason.BAD_FIELD, f"TSS1 {col.attr}: expected sign and 4 digits, found {text!r}")
    n = int(text[1:])
    return (-n if text[0] == "-" else n) / col.scale


def decode(raw: bytes | str) -> Tss1:
    """A TSS1 line (CR LF optional) -> message; raises Reject."""
    text = raw.decode("latin-1") if isinstance(raw, (bytes, bytearray)) else raw
    text = text.rstrip("\r\n")
    if len(text) != LINE_CHARS:
        raise Reject(Reason.GARBLED, f"TSS1: expected {LINE_CHARS} characters, found {len(text)}")
    values: dict[str, float | str] = {}
    i = 0
    for col in COLUMNS:
        v = _parse(col, text[i:i + col.width])
        if col.kind != "lit":
            values[col.attr] = v
        i += col.width
    return Tss1(**values)  # type: ignore[arg-type]


def tss_roll(roll: float, pitch: float) -> float:
    """Roll measured from the horizontal plane: asin(sin φ cos θ) [rad] (TSS, EM1000, Atlas)."""
    return math.asin(max(-1.0, min(1.0, math.sin(roll) * math.cos(pitch))))
