"""Seatex / Kongsberg ``$PSXN`` telegrams 20, 21, 22, 23 and 24: field tables and codecs.

Problem: Seapath installations feed echo sounders and DP systems with
``$PSXN,23`` attitude at a high rate, gated by the ``$PSXN,20`` quality flags.
Receivers compare the fields literally, so each field's unit, decimals and
sign are declared once below (reference: the Seapath 200/320 manuals).

Conventions: the wire uses ours unchanged: roll + port up (= + starboard
down), pitch + bow up, heading degrees true [0, 360), heave **+ down**, rates
+ about body x/y/z, vertical velocity + down. All numbers ``d.dd``.

Invalid data: Seapath keeps sending ``$PSXN,23`` and flags the quantity 2
(invalid) in ``$PSXN,20``; a nan value is an empty field. ``$PSXN,21`` is an
event (1 = system restart), sent once. ``$PSXN,22`` (gyro calibration) is
sent only while the calibration is computed; its exact meaning is
unconfirmed in the reference (see :class:`Psxn22`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from seapath.io.codec import DEG_PER_RAD, Field, SentenceTable

NAN = math.nan


@dataclass(frozen=True)
class Psxn20:
    """Quality: 0 normal, 1 reduced performance, 2 invalid, per quantity."""

    horizontal: int
    height: int
    heading: int
    roll_pitch: int


@dataclass(frozen=True)
class Psxn21:
    """Event code (1 = system restart)."""

    event: int


@dataclass(frozen=True)
class Psxn22:
    """Gyro calibration [deg] since start-up and short-term gyro offset [deg] (reference §4.1).

    seapath writes the vertical-gyro bias estimate integrated over one hour
    (deg/h, i.e. the heading drift the calibration removes per hour) as
    ``gyro_calib_deg`` and the horizontal bias magnitude the same way as
    ``gyro_offset_deg``; **[U]**: the vendor text gives only "degrees".
    """

    gyro_calib_deg: float
    gyro_offset_deg: float


@dataclass(frozen=True)
class Psxn23:
    """Attitude: roll, pitch, heading [rad], heave [m, + down]; nan = unknown."""

    roll: float
    pitch: float
    heading: float
    heave_down: float


@dataclass(frozen=True)
class Psxn24:
    """Rates: roll, pitch, yaw [rad/s] and vertical velocity [m/s, + down]."""

    roll_rate: float
    pitch_rate: float
    yaw_rate: float
    heave_rate_down: float


_Q = dict(fmt="%d", kind="int")

PSXN20 = SentenceTable("PSXN", ("20",), (
    Field("horizontal", unit="0/1/2", sign="quality of horizontal position and velocity", **_Q),
    Field("height", unit="0/1/2", sign="quality of height and vertical velocity", **_Q),
    Field("heading", unit="0/1/2", sign="quality of heading", **_Q),
    Field("roll_pitch", unit="0/1/2", sign="quality of roll and pitch", **_Q),
), Psxn20)

PSXN21 = SentenceTable("PSXN", ("21",), (
    Field("event", unit="code", sign="1 = system restart", **_Q),
), Psxn21)

PSXN22 = SentenceTable("PSXN", ("22",), (
    Field("gyro_calib_deg", 1.0, "%.2f", "deg", "see Psxn22"),
    Field("gyro_offset_deg", 1.0, "%.2f", "deg", "see Psxn22"),
), Psxn22)

PSXN23 = SentenceTable("PSXN", ("23",), (
    #      attr        scale  format  unit   sign on the wire
    Field("roll", DEG_PER_RAD, "%.2f", "deg", "+ port up (= ours)", lo=-180, hi=180),
    Field("pitch", DEG_PER_RAD, "%.2f", "deg", "+ bow up (= ours)", lo=-90, hi=90),
    Field("heading", DEG_PER_RAD, "%.2f", "deg true", "0.00-359.99 clockwise", kind="heading"),
    Field("heave_down", 1.0, "%.2f", "m", "+ down (= ours)"),
), Psxn23)

PSXN24 = SentenceTable("PSXN", ("24",), (
    Field("roll_rate", DEG_PER_RAD, "%.2f", "deg/s", "+ while the port side moves up"),
    Field("pitch_rate", DEG_PER_RAD, "%.2f", "deg/s", "+ while the bow moves up"),
    Field("yaw_rate", DEG_PER_RAD, "%.2f", "deg/s", "+ while the bow moves to starboard"),
    Field("heave_rate_down", 1.0, "%.2f", "m/s", "+ downwards"),
), Psxn24)

TABLES = {"20": PSXN20, "21": PSXN21, "22": PSXN22, "23": PSXN23, "24": PSXN24}


# ---------------------------------------------------------------- encoders from plain values

def encode_psxn20(horiz_q: int, height_q: int, heading_q: int, rollpitch_q: int) -> str:
    """``$PSXN,20`` quality flags (0 normal, 1 reduced, 2 invalid)."""
    qs = (horiz_q, height_q, heading_q, rollpitch_q)
    if any(q not in (0, 1, 2) for q in qs):
        raise ValueError(f"PSXN,20 qualities must be 0, 1 or 2, got {qs}")
    return PSXN20.encode(Psxn20(*qs))


def encode_psxn23(roll_rad: float, pitch_rad: float, heading_rad: float, heave_down_m: float) -> str:
    """``$PSXN,23`` attitude and heave (roll + port up, pitch + bow up, heave + down).
    Worked example -> ``$PSXN,23,2.50,-1.25,123.45,0.32*14``."""
    return PSXN23.encode(Psxn23(roll_rad, pitch_rad, heading_rad, heave_down_m))


def encode_psxn24(roll_rate_rad_s: float, pitch_rate_rad_s: float, yaw_rate_rad_s: float,
                  heave_rate_down_mps: float) -> str:
    """``$PSXN,24`` rates and vertical velocity (+ down)."""
    return PSXN24.encode(Psxn24(roll_rate_rad_s, pitch_rate_rad_s, yaw_rate_rad_s, heave_rate_down_mps))
