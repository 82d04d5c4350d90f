"""Result records of the NMEA input decoder (:mod:`seapath.io.nmea_in`).

Problem: a decoder has to give back, for every line, either typed data or a
counted, explained rejection, together with the raw bytes and the IEC 61162-450
TAG block that arrived with it. This module holds those immutable records.

The navigation records themselves (GnssFix, Heading, ...) live in
:mod:`seapath.fusion.types`; the few sentence-specific ones that have no place
there (GST statistics, rate of turn, Seatex PSXN attitude) are defined here,
in SI units and radians with the signs of :mod:`seapath.fusion`
(roll + starboard down, pitch + bow up, heave + down, yaw rate + bow to starboard).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from types import MappingProxyType
from typing import Mapping, Union

from seapath.fusion.types import CourseOverGround, GnssFix, Heading, SpeedLog, UtcTime

NAN = math.nan
_NO_TAGS: Mapping[str, str] = MappingProxyType({})


class Reason(str, Enum):
    """Why a line was not accepted. Each decoded line counts under exactly one reason or ``accepted``."""

    GARBLED = "garbled"                    # not a sentence: framing, non-ASCII, bad TAG block/header
    BAD_CHECKSUM = "bad_checksum"          # missing, malformed or wrong checksum (sentence or TAG)
    UNKNOWN_SENTENCE = "unknown_sentence"  # no row in the routing table
    IGNORED = "ignored"                    # explicit "ignore" row in the routing table
    TOO_FEW_FIELDS = "too_few_fields"      # fewer fields than the routing table's minimum
    BAD_FIELD = "bad_field"                # a field that is not a number / letter / out of range
    INVALID_DATA = "invalid_data"          # sender flags it invalid (V, quality 0, mode N) or no data
    NON_FINITE = "non_finite"              # "nan"/"inf" text or a number that overflows

    def __str__(self) -> str:
        return self.value


ACCEPTED = "accepted"


@dataclass(frozen=True)
class GnssErrorStats:
    """GST: 1-sigma error statistics [m], orientation [rad from true north, clockwise].

    ``utc_tod`` is the UTC time of day [s] of the fix it belongs to (nan if empty).
    sigma_lat/lon/alt are north/east/vertical (the NED sigma_n/e/d of a fix).
    """

    t: float
    utc_tod: float
    rms: float = NAN
    sigma_major: float = NAN
    sigma_minor: float = NAN
    orient: float = NAN
    sigma_lat: float = NAN
    sigma_lon: float = NAN
    sigma_alt: float = NAN


@dataclass(frozen=True)
class RateOfTurn:
    """ROT: rate of turn [rad/s], + bow turning to starboard (+ about body z-down)."""

    t: float
    rate: float
    source: str = ""


@dataclass(frozen=True)
class SxnQuality:
    """``$PSXN,20``: 0 normal, 1 reduced performance, 2 invalid, per quantity."""

    t: float
    horizontal: int
    height: int
    heading: int
    roll_pitch: int


@dataclass(frozen=True)
class SxnAttitude:
    """``$PSXN,23``: roll, pitch, heading [rad], heave [m, + down]; nan where empty."""

    t: float
    roll: float
    pitch: float
    heading: float
    heave: float


@dataclass(frozen=True)
class SxnRates:
    """``$PSXN,24``: body rates [rad/s] about x, y, z and heave rate [m/s, + down]."""

    t: float
    roll_rate: float
    pitch_rate: float
    yaw_rate: float
    heave_rate: float


Record = Union[GnssFix, CourseOverGround, UtcTime, Heading, SpeedLog,
               GnssErrorStats, RateOfTurn, SxnQuality, SxnAttitude, SxnRates]


@dataclass(frozen=True)
class Decoded:
    """An accepted line: its records (one or more), address, raw bytes and TAG block."""

    t: float
    address: str
    records: tuple[Record, ...]
    raw: bytes
    tags: Mapping[str, str] = field(default_factory=lambda: _NO_TAGS)

    @property
    def talker(self) -> str:
        """Talker ID (``GP``, ``IN``, ...); ``P`` + maker for proprietary sentences."""
        return self.address[:2] if not self.address.startswith("P") else self.address


@dataclass(frozen=True)
class Rejection:
    """A line that was not accepted: why, in words, and exactly what arrived."""

    t: float
    reason: Reason
    message: str
    raw: bytes
    tags: Mapping[str, str] = field(default_factory=lambda: _NO_TAGS)


def frozen_tags(tags: Mapping[str, str]) -> Mapping[str, str]:
    """Read-only view of a TAG dict (shared empty mapping when there is none)."""
    return MappingProxyType(dict(tags)) if tags else _NO_TAGS
