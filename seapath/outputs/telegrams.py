"""Compose the configured telegrams from a solution snapshot.

Problem: each output port carries its own selection of telegrams, and each
telegram has its own conventions (heave + down in ``$PSXN,23``, + up in TSS1,
EM and PHLIN; TSS roll in TSS1/EM; knots in RMC/VTG) and its own invalid
form. The conversions live in the codec modules of :mod:`seapath.io`, next
to their field tables; this module picks the values from the
:class:`~seapath.service.processor.Snapshot`, decides validity, and frames the bytes
(CR LF after every text telegram, none after the EM binary datagrams).

Validity (``valid`` below) decides the invalid form, or nothing at all when
the port says ``invalid_data = "omit"``:

* position telegrams (GGA, RMC, GST): GGA quality > 0 and a finite position;
* heading (HDT, THS): the heading is known (aided or initialised);
* attitude (PSXN,23/24, PASHR, PRDID, PHTRO, TSS1, EM): levelled, finite roll;
* nothing is valid while the solution health is INVALID (the IMU stopped:
  :mod:`seapath.service.health`); the daemon keeps sending the invalid forms on the wall clock;
* quality fields follow :func:`~seapath.service.processor.psxn20_quality`: ``$PSXN,20``
  flags, the TSS1 status letter (``F`` only with roll/pitch flag 0, else ``f``), the
  EM3000 status byte (0x90/0x91/0xA0); GGA quality 6 while coasting without GNSS;
* ``$PSXN,20`` is always valid (it *is* the quality report); ``$PSXN,21,1``
  is sent once, on the port's first emission (system restart);
  ``$PSXN,22`` only while the attitude is ALIGNING (gyro calibration running).

Names accepted in ``[[output]] telegrams``: see :data:`TELEGRAMS`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from seapath.fusion.types import Health, Status
from seapath.io import ashtech, em_attitude, ixblue, nmea, psxn, rdi, tss1
from seapath.service.processor import Snapshot, psxn20_quality

NAN = math.nan
BINARY = frozenset({"EM3000", "EM1000"})
NOT_NMEA = BINARY | {"TSS1"}


@dataclass(frozen=True)
class PortOptions:
    """Per-port telegram options (from ``[[output]]``)."""

    talker: str = "IN"
    invalid_data: str = "flag"          # "flag": invalid form; "omit": nothing
    roll_definition: str = "tss"        # TSS1/EM roll: "tss" asin(sin roll cos pitch) or "euler"
    pashr_heave_positive: str = "up"


@dataclass
class TelegramContext:
    """What the snapshot does not hold: gyro bias estimate [rad/s], first-emission flag."""

    gyro_bias_b: tuple = (NAN, NAN, NAN)
    first: bool = False


@dataclass(frozen=True)
class Telegram:
    """One composed telegram: its bytes as sent, and whether it carries valid data."""

    name: str
    data: bytes
    valid: bool = True


Composer = Callable[[Snapshot, PortOptions, TelegramContext], "tuple[str | bytes, bool] | None"]


# ---------------------------------------------------------------- validity helpers

def _alive(s: Snapshot) -> bool:
    return s.health != Health.INVALID        # the IMU stopped: nothing in the snapshot is current


def _valid_pos(s: Snapshot) -> bool:
    return _alive(s) and s.quality != 0 and math.isfinite(s.lat) and math.isfinite(s.lon)


def _heading_valid(s: Snapshot) -> bool:
    """A heading the integrity monitor has not found unobservable (GNSS alone before a turn)."""
    return _alive(s) and s.heading_known and s.heading_observable and math.isfinite(s.heading)


INVALID_ABOVE_RAD = math.radians(1.0)    # while aligning, an attitude whose error may exceed this is invalid


def _attitude_valid(s: Snapshot) -> bool:
    """Levelled, finite, and not still aligning with 3 sigma over 1 deg."""
    if not (_alive(s) and s.status != Status.LEVELLING and math.isfinite(s.roll) and math.isfinite(s.pitch)):
        return False
    return s.status != Status.ALIGNING or 3.0 * max(s.sigma_att[0], s.sigma_att[1]) <= INVALID_ABOVE_RAD


def _sog_cog(s: Snapshot) -> tuple[float, float]:
    vn, ve = s.vel_n[0], s.vel_n[1]
    if not (math.isfinite(vn) and math.isfinite(ve)):
        return NAN, NAN
    return math.hypot(vn, ve), math.atan2(ve, vn) % (2 * math.pi)


def _mode(s: Snapshot) -> str:
    return {0: "N", 6: "E", 4: "R", 5: "F", 2: "D"}.get(s.quality, "A")


def euler_rates(roll: float, pitch: float, rate_b: tuple) -> tuple[float, float, float]:
    """Roll, pitch and heading rates [rad/s] from the body rate (ZYX Euler kinematics)."""
    p, q, r = rate_b
    sr, cr = math.sin(roll), math.cos(roll)
    droll = p + (q * sr + r * cr) * math.tan(pitch)
    dpitch = q * cr - r * sr
    dheading = (q * sr + r * cr) / math.cos(pitch)
    return droll, dpitch, dheading


def _rates(s: Snapshot) -> tuple[float, float, float] | None:
    if not (math.isfinite(s.roll) and all(map(math.isfinite, s.rate_b))):
        return None
    return euler_rates(s.roll, s.pitch, s.rate_b)


def _roll_out(s: Snapshot, o: PortOptions) -> float:
    return tss1.tss_roll(s.roll, s.pitch) if o.roll_definition == "tss" else s.roll


# ---------------------------------------------------------------- standard NMEA

def _gga(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    """Quality as the position tracker has it: 6 (estimated) while coasting without GNSS."""
    if not _valid_pos(s):
        return nmea.encode_gga(s.utc, NAN, NAN, NAN, NAN, 0, 0, NAN, talker=o.talker), False
    n = s.geoid_sep_m
    alt = s.h - n if math.isfinite(n) else s.h
    nsat = s.nsat if s.nsat >= 0 else 0
    return nmea.encode_gga(s.utc, s.lat, s.lon, alt, n, s.quality, nsat, s.hdop, talker=o.talker), True


def _rmc(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    sog, cog = _sog_cog(s)
    valid = _valid_pos(s)
    return nmea.encode_rmc(s.utc, s.lat if valid else NAN, s.lon if valid else NAN, sog, cog, valid,
                           mode=_mode(s), talker=o.talker, nav_status="S" if valid else "V"), valid


def _vtg(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    sog, cog = _sog_cog(s)
    return nmea.encode_vtg(cog, sog, mode=_mode(s), talker=o.talker), math.isfinite(sog) and s.quality != 0


def _hdt(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    ok = _heading_valid(s)
    return nmea.encode_hdt(s.heading if ok else NAN, talker=o.talker), ok


def _ths(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    if not _heading_valid(s):
        return nmea.encode_ths(NAN, mode="V", talker=o.talker), False
    return nmea.encode_ths(s.heading, mode="A" if s.heading_aided else "E", talker=o.talker), True


def _rot(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    rates = _rates(s)
    if rates is None:
        return nmea.encode_rot(NAN, valid=False, talker=o.talker), False
    return nmea.encode_rot(rates[2], valid=True, talker=o.talker), True


def _zda(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    return nmea.encode_zda(s.utc, talker=o.talker), math.isfinite(s.utc)


def _gst(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    """GST from the horizontal 1-sigma (circular: per-axis sigma_h / sqrt 2; no orientation, rms, height)."""
    ok = _valid_pos(s) and math.isfinite(s.sigma_h)
    axis = s.sigma_h / math.sqrt(2.0) if ok else NAN
    return nmea.encode_gst(s.utc, NAN, axis, axis, NAN, axis, axis, NAN, talker=o.talker), ok


# ---------------------------------------------------------------- proprietary NMEA

def _psxn20(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    return psxn.PSXN20.encode(psxn.Psxn20(*psxn20_quality(s))), True


def _psxn21(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool] | None:
    return (psxn.PSXN21.encode(psxn.Psxn21(1)), True) if c.first else None


def _psxn22(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool] | None:
    if s.status != Status.ALIGNING:
        return None
    bx, by, bz = (math.degrees(b) * 3600.0 for b in c.gyro_bias_b)
    msg = psxn.Psxn22(bz, math.hypot(bx, by))
    return psxn.PSXN22.encode(msg), math.isfinite(bz)


def _psxn23(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    return psxn.PSXN23.encode(psxn.Psxn23(s.roll, s.pitch, s.heading, s.heave)), _attitude_valid(s)


def _psxn24(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    rates = _rates(s) or (NAN, NAN, NAN)
    return psxn.PSXN24.encode(psxn.Psxn24(*rates, s.heave_rate)), _rates(s) is not None


def _pashr(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    if not _attitude_valid(s):
        return ashtech.PASHR.encode(ashtech.INVALID), False
    sig = s.sigma_att
    heave = -s.heave if o.pashr_heave_positive == "up" else s.heave
    aiding = 0 if not _valid_pos(s) else (2 if s.quality == 4 else 1)
    msg = ashtech.Pashr(s.utc, s.heading if _heading_valid(s) else NAN, s.roll, s.pitch, heave,
                        sig[0], sig[1], sig[2] if _heading_valid(s) else NAN, aiding,
                        1 if s.status == Status.NOMINAL else 0)
    return ashtech.PASHR.encode(msg), True


def _prdid(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    ok = _attitude_valid(s)
    msg = rdi.Prdid(s.pitch, s.roll, s.heading if _heading_valid(s) else NAN) if ok else rdi.Prdid(NAN, NAN, NAN)
    return rdi.PRDID.encode(msg), ok


def _phtro(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    ok = _attitude_valid(s)
    return ixblue.PHTRO.encode(ixblue.Phtro(s.pitch if ok else NAN, s.roll if ok else NAN)), ok


def _phlin(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    settled = getattr(s, "surge_sway_settled", False)
    surge = getattr(s, "surge", NAN) if settled else NAN
    sway = -getattr(s, "sway", NAN) if settled else NAN        # ours + starboard, iXblue + port
    return ixblue.PHLIN.encode(ixblue.Phlin(surge, sway, s.heave)), math.isfinite(s.heave)


# ---------------------------------------------------------------- TSS1 and EM binary

def _tss1(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[str, bool]:
    ok = _attitude_valid(s) and math.isfinite(s.heave)
    status = "F" if ok and psxn20_quality(s)[3] == 0 else "f"
    msg = tss1.Tss1(0.0, 0.0, s.heave, status, _roll_out(s, o) if ok else NAN, s.pitch if ok else NAN)
    return tss1.encode(msg), ok


_EM_STATUS = {0: em_attitude.STATUS_VALID, 1: em_attitude.STATUS_REDUCED, 2: em_attitude.STATUS_INVALID}


def _em(s: Snapshot, o: PortOptions, status: int) -> tuple[bytes, bool]:
    ok = _attitude_valid(s)
    msg = em_attitude.EmAttitude(status, _roll_out(s, o) if ok else NAN, s.pitch if ok else NAN, s.heave,
                                 s.heading if _heading_valid(s) else NAN)
    return em_attitude.encode(msg), ok


def _em3000(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[bytes, bool]:
    return _em(s, o, _EM_STATUS[psxn20_quality(s)[3]])


def _em1000(s: Snapshot, o: PortOptions, c: TelegramContext) -> tuple[bytes, bool]:
    return _em(s, o, em_attitude.EM1000_STATUS)


TELEGRAMS: dict[str, Composer] = {
    "GGA": _gga, "RMC": _rmc, "VTG": _vtg, "HDT": _hdt, "THS": _ths, "ROT": _rot, "ZDA": _zda, "GST": _gst,
    "PSXN20": _psxn20, "PSXN21": _psxn21, "PSXN22": _psxn22, "PSXN23": _psxn23, "PSXN24": _psxn24,
    "PASHR": _pashr, "PRDID": _prdid, "PHTRO": _phtro, "PHLIN": _phlin,
    "TSS1": _tss1, "EM3000": _em3000, "EM1000": _em1000,
}


def compose_telegrams(names: tuple[str, ...], s: Snapshot, options: PortOptions = PortOptions(),
                      ctx: TelegramContext | None = None) -> list[Telegram]:
    """The telegrams for ``names`` in order, framed as sent; event telegrams only when due."""
    ctx = ctx or TelegramContext()
    out: list[Telegram] = []
    for name in names:
        result = TELEGRAMS[name](s, options, ctx)
        if result is None:
            continue
        payload, valid = result
        if not valid and options.invalid_data == "omit":
            continue
        data = payload if isinstance(payload, bytes) else (payload + "\r\n").encode("ascii")
        out.append(Telegram(name, data, valid))
    return out


def compose(names: tuple[str, ...], s: Snapshot, talker: str = "IN") -> list[str]:
    """Text sentences (without CR LF) for text telegram names, in order (foundation API)."""
    return [t.data.decode("ascii").rstrip("\r\n")
            for t in compose_telegrams(names, s, PortOptions(talker=talker)) if t.name not in BINARY]
