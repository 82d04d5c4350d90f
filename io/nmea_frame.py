"""Input framing of NMEA 0183 lines: IEC 61162-450 header, TAG blocks, checksum.

Problem: a line from a serial port, a UDP datagram or a log file may carry, in
front of the sentence, the IEC 61162-450 token ``UdPbC\\0`` and a TAG block
``\\s:IN0001,n:42*31\\``; pynmea2 understands neither. This module strips and
checks them and verifies the sentence checksum before anything is parsed.

Accepted line shape (after removing surrounding whitespace and CR LF)::

    [UdPbC\\0] [\\key:value,...*hh\\]... ($|!)address,field,...*hh

Decisions (after NMEA 0183 and IEC 61162-1 framing, IEC 61162-450 datagrams):

* Only printable ASCII (0x20-0x7E) is allowed after the header; anything else
  is garbled. The sentence must start the line (after header and TAG blocks):
  junk in front of ``$`` is not skipped, so every line is counted honestly.
* The checksum is mandatory by default (IEC 61162-1 makes it so); a missing
  one can be allowed with ``require_checksum=False``. Hex digits may be upper
  or lower case.
* A single-digit checksum (``*7``, a sender that forgot the zero padding) is
  rejected by default, because IEC 61162-1 says two digits and accepting short
  forms also accepts a line cut after its first checksum digit. With
  ``accept_one_digit_checksum=True`` it is read as ``0x07`` and must still
  match. The same rule applies to TAG block checksums (codekilo's -450 server
  writes them unpadded).
* Lines longer than 82 characters are accepted (high-precision receivers send
  them); a line longer than ``max_line_bytes`` is garbled.
* The TAG block checksum is verified; parameters are ``key:value`` pairs and
  are returned as a dict (``s`` source, ``n`` line count, ``c`` time, ...).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from seapath.io.nmea import checksum
from seapath.io.nmea_records import Reason

IEC450_HEADER = b"UdPbC\x00"
_OTHER_450 = (b"RrUdP", b"RaUdP", b"RpUdP")
_PRINTABLE = re.compile(rb"[\x20-\x7e]*")
_HEX2 = re.compile(r"[0-9A-Fa-f]{2}")
_HEX1 = re.compile(r"[0-9A-Fa-f]")
_TAG_KEY = re.compile(r"[A-Za-z0-9]+")


def datagram_is_sentences(data: bytes) -> bool:
    """Whether a datagram can hold NMEA sentences: after leading line ends it opens with ``$``,
    ``!``, a TAG block's ``\\`` or the IEC 61162-450 header ``UdPbC``. The reader's cheap test
    (a fraction of a microsecond) before a datagram is queued: binary junk never reaches the
    decoder, which checks everything else and counts it."""
    head = data.lstrip(b"\r\n\0 ")[:5]
    return head[:1] in (b"$", b"!", b"\\") or head == b"UdPbC"


class Reject(Exception):
    """Internal control flow: the line is rejected for ``reason`` (never escapes the decoder)."""

    def __init__(self, reason: Reason, message: str, tags: dict[str, str] | None = None):
        super().__init__(message)
        self.reason = reason
        self.message = message
        self.tags = tags or {}


@dataclass(frozen=True)
class FramingPolicy:
    """What the framing layer tolerates (defaults: strict IEC 61162-1)."""

    require_checksum: bool = True
    accept_one_digit_checksum: bool = False
    max_line_bytes: int = 1024


@dataclass(frozen=True)
class Frame:
    """A checked sentence: ``body`` is the text between ``$``/``!`` and ``*``."""

    start: str                 # "$" or "!"
    body: str
    tags: dict[str, str]

    @property
    def text(self) -> str:
        """The sentence with a canonical 2-digit upper-case checksum (for pynmea2)."""
        return f"{self.start}{self.body}*{checksum(self.body):02X}"


def unframe(raw: bytes, policy: FramingPolicy) -> Frame:
    """Strip header and TAG blocks from ``raw`` and verify the sentence checksum.

    Raises :class:`Reject` (GARBLED or BAD_CHECKSUM) naming what was found.
    """
    text = _ascii_text(raw, policy)
    tags: dict[str, str] = {}
    while text.startswith("\\"):
        text = _take_tag_block(text, tags, policy)
    if not text or text[0] not in "$!":
        raise Reject(Reason.GARBLED, f"expected '$' or '!' at the start of the sentence, "
                                     f"found {text[:12]!r}", tags)
    body = _checked_body(text, policy, tags)
    return Frame(text[0], body, tags)


def _ascii_text(raw: bytes, policy: FramingPolicy) -> str:
    if len(raw) > policy.max_line_bytes:
        raise Reject(Reason.GARBLED, f"line of {len(raw)} bytes exceeds the limit of "
                                     f"{policy.max_line_bytes}")
    line = raw.strip()
    if line.startswith(IEC450_HEADER):
        line = line[len(IEC450_HEADER):]
    elif line.startswith(_OTHER_450):
        raise Reject(Reason.GARBLED, f"IEC 61162-450 {line[:5].decode()} datagram is not a sentence")
    if not _PRINTABLE.fullmatch(line):
        col = next(i for i, b in enumerate(line) if not 0x20 <= b <= 0x7E)
        raise Reject(Reason.GARBLED, f"expected printable ASCII, found byte 0x{line[col]:02X} "
                                     f"at column {col + 1}")
    return line.decode("ascii")


def _check_digits(digits: str, computed: int, what: str, policy: FramingPolicy,
                  tags: dict[str, str]) -> None:
    ok_form = _HEX2.fullmatch(digits) or (policy.accept_one_digit_checksum and _HEX1.fullmatch(digits))
    if not ok_form:
        raise Reject(Reason.BAD_CHECKSUM, f"{what}: expected '*' and two hex digits, "
                                          f"found '*{digits[:8]}'", tags)
    if int(digits, 16) != computed:
        raise Reject(Reason.BAD_CHECKSUM, f"{what}: checksum {digits.upper()} does not match "
                                          f"computed {computed:02X}", tags)


def _checked_body(text: str, policy: FramingPolicy, tags: dict[str, str]) -> str:
    star = text.find("*")
    if star < 0:
        if policy.require_checksum:
            raise Reject(Reason.BAD_CHECKSUM, "missing checksum ('*hh' at the end)", tags)
        return text[1:]
    body = text[1:star]
    _check_digits(text[star + 1:], checksum(body), "sentence", policy, tags)
    return body


def _take_tag_block(text: str, tags: dict[str, str], policy: FramingPolicy) -> str:
    """Parse one ``\\...*hh\\`` TAG block at the start of ``text`` into ``tags``; return the rest."""
    end = text.find("\\", 1)
    if end < 0:
        raise Reject(Reason.GARBLED, "unterminated TAG block (no closing '\\')", tags)
    content = text[1:end]
    star = content.rfind("*")
    if star < 0:
        raise Reject(Reason.BAD_CHECKSUM, "TAG block without checksum", tags)
    params = content[:star]
    _check_digits(content[star + 1:], checksum(params), "TAG block", policy, tags)
    for item in params.split(","):
        key, sep, value = item.partition(":")
        if not sep or not _TAG_KEY.fullmatch(key):
            raise Reject(Reason.GARBLED, f"TAG block: expected 'key:value', found {item!r}", tags)
        tags[key] = value
    return text[end + 1:]
