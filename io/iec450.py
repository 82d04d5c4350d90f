"""IEC 61162-450 sentence datagrams: ``UdPbC\\0`` + TAG block + sentence, and transmission groups.

Problem: on a ship's -450 network every listener joins the multicast group
of the data it wants and uses the TAG block to know who sent a sentence
(``s:``), whether datagrams were lost (``n:``) and when it was made (``c:``).
Reference: IEC 61162-450:2011 (its transmission groups, e.g. NAVD on 239.192.0.4:60004,
and the TAG block of IEC 61162-1), and how gpsd and Signal K read the TAG block.

Datagram (one sentence per datagram)::

    b"UdPbC\\x00" + b"\\\\s:IN0001,n:42,c:1715690096*47\\\\" + b"$INTHS,123.45,A*16\\r\\n"

* ``s:`` the sender's System Function ID (talker + 4 digits, e.g. ``IN0001``);
* ``n:`` line count, 1..999 per destination group, then back to **1**
  (gpsd's table requires n > 0; the standard's range was not available);
* ``c:`` UNIX time in whole **seconds** (the reference's advice; receivers
  disagree on ms), omitted when UTC is unknown;
* TAG checksum: XOR of the characters between ``\\`` and ``*``, two
  upper-case hex digits.

Groups (address, port): talker ``IN``/``GP``/``GN``/... -> NAVD
239.192.0.4:60004; ``HE``/``HN``/``TI`` -> SATD; ``ZA``/``ZC``/... -> TIME;
proprietary ``$P...`` (PSXN, PASHR, PRDID, PHTRO, PHLIN) -> PROP 239.192.0.8:60008
(codekilo's lookup sends proprietary sentences nowhere; we route them to PROP).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from seapath.io.nmea import checksum
from seapath.io.nmea_frame import IEC450_HEADER, FramingPolicy, unframe

N_MAX = 999


@dataclass(frozen=True)
class Group:
    name: str
    address: str
    port: int


GROUPS: dict[str, Group] = {g.name: g for g in (
    Group("MISC", "239.192.0.1", 60001), Group("TGTD", "239.192.0.2", 60002),
    Group("SATD", "239.192.0.3", 60003), Group("NAVD", "239.192.0.4", 60004),
    Group("VDRD", "239.192.0.5", 60005), Group("RCOM", "239.192.0.6", 60006),
    Group("TIME", "239.192.0.7", 60007), Group("PROP", "239.192.0.8", 60008),
    *(Group(f"USR{i}", f"239.192.0.{8 + i}", 60008 + i) for i in range(1, 9)),
)}

TALKER_GROUP: dict[str, str] = {
    **{t: "NAVD" for t in ("GP", "GN", "GL", "GA", "GB", "BD", "GI", "GQ", "IN", "SD", "VD", "VM",
                           "VW", "HC", "EC", "DE", "LC", "WI", "YX")},
    **{t: "SATD" for t in ("HE", "HN", "TI")},
    **{t: "TIME" for t in ("ZA", "ZC", "ZQ", "ZV")},
    **{t: "TGTD" for t in ("AI", "RA")},
    **{t: "MISC" for t in ("II", "SS", "VR", *(f"U{i}" for i in range(10)))},
}


def group_of(sentence: str) -> Group:
    """Transmission group of a sentence (``$P...`` -> PROP, unknown talkers -> MISC)."""
    address = sentence[1:].split(",", 1)[0]
    if address.startswith("P"):
        return GROUPS["PROP"]
    return GROUPS[TALKER_GROUP.get(address[:2], "MISC")]


def tag_block(params: list[tuple[str, str]]) -> str:
    """``\\key:value,...*hh\\`` with the XOR checksum of the parameter text."""
    text = ",".join(f"{k}:{v}" for k, v in params)
    return f"\\{text}*{checksum(text):02X}\\"


def datagram(sentence: str, sfi: str, n: int | None = None, utc_s: float = math.nan) -> bytes:
    """One -450 sentence datagram; ``sentence`` without CR LF (it is appended)."""
    params = [("s", sfi)]
    if n is not None:
        params.append(("n", str(n)))
    if math.isfinite(utc_s):
        params.append(("c", str(int(math.floor(utc_s)))))
    return IEC450_HEADER + (tag_block(params) + sentence + "\r\n").encode("ascii")


def parse(data: bytes) -> tuple[dict[str, str], str]:
    """(TAG parameters, sentence text) of a datagram; raises Reject on bad framing or checksums."""
    frame = unframe(data, FramingPolicy())
    return frame.tags, frame.text


class LineCounter:
    """``n:`` per destination group: 1, 2, ..., 999, 1, ..."""

    def __init__(self) -> None:
        self._n: dict[str, int] = {}

    def next(self, group: str) -> int:
        n = self._n.get(group, 0) % N_MAX + 1
        self._n[group] = n
        return n
