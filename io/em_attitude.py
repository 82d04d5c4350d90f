"""Kongsberg/Simrad EM3000 and EM1000 binary attitude datagrams: field table and codec.

Problem: multibeam echo sounders take attitude as a 10-byte little-endian
datagram without a checksum, synchronised on the ``0x90`` byte; a heading
decoded as int16, or heave with the wrong sign, gives wrong depths without
any warning. Reference: Kongsberg, *EM Series Datagram Formats* (the attitude
datagrams of the EM3000 and EM1000 formats); the table below is the whole contract.

=====  ======  ======  =======================================================
byte   field   type    scale / sign
=====  ======  ======  =======================================================
0      status  u8      EM3000: 0x90 valid, 0x91 reduced, 0xA0 invalid;
                       EM1000: always 0x00 (no status)
1      sync    u8      0x90
2-3    roll    int16   0.01 deg, ±17999, + port up (TSS or Euler, see composer)
4-5    pitch   int16   0.01 deg, ±17999, + bow up
6-7    heave   int16   1 cm, ±999, **+ up** (= − ours)
8-9    heading uint16  0.01 deg, 0-35999 (unsigned: headings above 327.67 deg)
=====  ======  ======  =======================================================

Unknown or unrepresentable values are written **out of range** (int16 32767,
heading 65535), which receivers treat as invalid; EM1000 has no other way to
say so. Decoding gives nan for out-of-range values.
Worked examples: EM3000 ``90 90 FA 00 83 FF E0 FF 39 30``, EM1000 ``00 90 ...``.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from seapath.io.codec import DEG_PER_RAD
from seapath.io.nmea_frame import Reject
from seapath.io.nmea_records import Reason

SYNC = 0x90
STATUS_VALID, STATUS_REDUCED, STATUS_INVALID = 0x90, 0x91, 0xA0
EM1000_STATUS = 0x00
DATAGRAM_BYTES = 10
_STRUCT = struct.Struct("<BBhhhH")


@dataclass(frozen=True)
class Bin:
    """One binary field: attribute, wire scale (sign folded in), valid wire range, invalid value."""

    attr: str
    scale: float
    lo: int
    hi: int
    invalid: int
    unit: str


FIELDS: tuple[Bin, ...] = (
    Bin("roll", DEG_PER_RAD * 100.0, -17999, 17999, 0x7FFF, "0.01 deg, + port up"),
    Bin("pitch", DEG_PER_RAD * 100.0, -17999, 17999, 0x7FFF, "0.01 deg, + bow up"),
    Bin("heave_down", -100.0, -999, 999, 0x7FFF, "cm, + up"),
    Bin("heading", DEG_PER_RAD * 100.0, 0, 35999, 0xFFFF, "0.01 deg, clockwise"),
)


@dataclass(frozen=True)
class EmAttitude:
    """Status byte, roll/pitch/heading [rad], heave [m, + down, ours]; nan = invalid field."""

    status: int
    roll: float
    pitch: float
    heave_down: float
    heading: float


def _wire(f: Bin, value: float) -> int:
    if not math.isfinite(value):
        return f.invalid
    n = round(value * f.scale)
    if f.attr == "heading":
        n %= 36000
    return n if f.lo <= n <= f.hi else f.invalid


def encode(msg: EmAttitude) -> bytes:
    """The 10-byte datagram (EM1000 when ``msg.status == 0``)."""
    if not 0 <= msg.status <= 0xFF:
        raise ValueError(f"EM status must be a byte, got {msg.status}")
    return _STRUCT.pack(msg.status, SYNC, *(_wire(f, getattr(msg, f.attr)) for f in FIELDS))


def decode(raw: bytes) -> EmAttitude:
    """A 10-byte EM3000/EM1000 datagram -> message; raises Reject."""
    data = bytes(raw)
    if len(data) != DATAGRAM_BYTES:
        raise Reject(Reason.GARBLED, f"EM attitude: expected {DATAGRAM_BYTES} bytes, found {len(data)}")
    status, sync, *ticks = _STRUCT.unpack(data)
    if sync != SYNC or not (status == EM1000_STATUS or 0x90 <= status <= 0xAF):
        raise Reject(Reason.GARBLED, f"EM attitude: expected status 0x00/0x90-0xAF and sync 0x90, "
                                     f"found {status:02X} {sync:02X}")
    values = {f.attr: (n / f.scale if f.lo <= n <= f.hi else math.nan) for f, n in zip(FIELDS, ticks)}
    return EmAttitude(status=status, **values)


def is_em1000(msg: EmAttitude) -> bool:
    return msg.status == EM1000_STATUS
