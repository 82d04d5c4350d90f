"""Compose the configured telegrams from a solution snapshot.

Each telegram converts to its own conventions inside its encoder in
:mod:`seapath.io.nmea` (``$PSXN,23`` heave + down, knots in RMC/VTG, ...); this
module only picks the values and the validity. Names accepted in
``[[output]] telegrams``: see :data:`TELEGRAMS`.
"""
from __future__ import annotations

import math
from typing import Callable

from .io import nmea
from .processor import Snapshot, psxn20_quality


def _valid_pos(s: Snapshot) -> bool:
    return s.quality != 0 and math.isfinite(s.lat) and math.isfinite(s.lon)


def _gga(s: Snapshot, talker: str) -> str:
    if not _valid_pos(s):
        return nmea.encode_gga(s.utc, math.nan, math.nan, math.nan, math.nan, 0, 0, math.nan, talker=talker)
    n = s.geoid_sep_m
    alt = s.h - n if math.isfinite(n) else s.h
    nsat = s.nsat if s.nsat >= 0 else 0
    return nmea.encode_gga(s.utc, s.lat, s.lon, alt, n, s.quality, nsat, s.hdop, talker=talker)


def _sog_cog(s: Snapshot) -> tuple[float, float]:
    vn, ve = s.vel_n[0], s.vel_n[1]
    if not (math.isfinite(vn) and math.isfinite(ve)):
        return math.nan, math.nan
    return math.hypot(vn, ve), math.atan2(ve, vn) % (2 * math.pi)


def _mode(s: Snapshot) -> str:
    return {0: "N", 6: "E", 4: "R", 5: "F", 2: "D"}.get(s.quality, "A")


def _rmc(s: Snapshot, talker: str) -> str:
    sog, cog = _sog_cog(s)
    valid = _valid_pos(s)
    return nmea.encode_rmc(s.utc, s.lat if valid else math.nan, s.lon if valid else math.nan, sog, cog,
                           valid, mode=_mode(s), talker=talker, nav_status="S" if valid else "V")


def _vtg(s: Snapshot, talker: str) -> str:
    sog, cog = _sog_cog(s)
    return nmea.encode_vtg(cog, sog, mode=_mode(s), talker=talker)


def _heading_valid(s: Snapshot) -> bool:
    return s.heading_known and math.isfinite(s.heading)


def _hdt(s: Snapshot, talker: str) -> str:
    return nmea.encode_hdt(s.heading if _heading_valid(s) else math.nan, talker=talker)


def _ths(s: Snapshot, talker: str) -> str:
    if not _heading_valid(s):
        return nmea.encode_ths(math.nan, mode="V", talker=talker)
    return nmea.encode_ths(s.heading, mode="A" if s.heading_aided else "E", talker=talker)


def _rot(s: Snapshot, talker: str) -> str:
    if not all(map(math.isfinite, s.rate_b)) or not math.isfinite(s.roll):
        return nmea.encode_rot(math.nan, valid=False, talker=talker)
    return nmea.encode_rot(euler_rates(s.roll, s.pitch, s.rate_b)[2], valid=True, talker=talker)


def _zda(s: Snapshot, talker: str) -> str:
    return nmea.encode_zda(s.utc, talker=talker)


def _psxn20(s: Snapshot, talker: str) -> str:
    return nmea.encode_psxn20(*psxn20_quality(s))


def _psxn23(s: Snapshot, talker: str) -> str:
    return nmea.encode_psxn23(s.roll, s.pitch, s.heading, s.heave)


def euler_rates(roll: float, pitch: float, rate_b: tuple) -> tuple[float, float, float]:
    """Roll, pitch and heading rates [rad/s] from the body rate (ZYX Euler kinematics)."""
    p, q, r = rate_b
    sr, cr = math.sin(roll), math.cos(roll)
    droll = p + (q * sr + r * cr) * math.tan(pitch)
    dpitch = q * cr - r * sr
    dheading = (q * sr + r * cr) / math.cos(pitch)
    return droll, dpitch, dheading


def _psxn24(s: Snapshot, talker: str) -> str:
    if not (math.isfinite(s.roll) and all(map(math.isfinite, s.rate_b))):
        return nmea.encode_psxn24(math.nan, math.nan, math.nan, s.heave_rate)
    return nmea.encode_psxn24(*euler_rates(s.roll, s.pitch, s.rate_b), s.heave_rate)


TELEGRAMS: dict[str, Callable[[Snapshot, str], str]] = {
    "GGA": _gga, "RMC": _rmc, "VTG": _vtg, "HDT": _hdt, "THS": _ths, "ROT": _rot, "ZDA": _zda,
    "PSXN20": _psxn20, "PSXN23": _psxn23, "PSXN24": _psxn24,
}


def compose(names: tuple[str, ...], s: Snapshot, talker: str = "IN") -> list[str]:
    """Sentences (without CR LF) for the telegram names, in the given order."""
    return [TELEGRAMS[name](s, talker) for name in names]
