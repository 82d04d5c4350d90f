"""Measurement and state records exchanged between io, the simulator and the engines.

Frozen dataclasses in SI units and radians (see :mod:`seapath.fusion` for frames).
Unknown values are ``nan``, never 0. Times ``t`` are seconds in the sensor time
base (the IMU clock, or the time column of a replay file).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

NAN = math.nan


class _Named(StrEnum):
    """A state that prints, joins, pickles and compares as its name; its repr is the name's too,
    so a logged dict of states reads ``'NOMINAL'``, not ``<Health.NOMINAL: 'NOMINAL'>``."""

    def __repr__(self) -> str:
        return repr(self.value)


class Status(_Named):
    """The MRU core's alignment (:mod:`seapath.fusion.mru`): levelling on gravity, then aligning
    until its sigmas are below the configured limits, then aligned. Written as the ``status``
    column of the solution and on zenoh; a ``str``, so it prints and compares as its name."""

    LEVELLING = "LEVELLING"
    ALIGNING = "ALIGNING"
    NOMINAL = "NOMINAL"


class Health(_Named):
    """A health verdict: of a sensor or of the solution (:mod:`seapath.service.health`), and the
    estimator's own consistency (:mod:`seapath.fusion.integrity`, which uses ALIGNING,
    NOMINAL and DEGRADED). Written as the ``health`` column and on zenoh."""

    ABSENT = "ABSENT"
    ALIGNING = "ALIGNING"
    NOMINAL = "NOMINAL"
    DEGRADED = "DEGRADED"
    INVALID = "INVALID"


def _vec(x) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(3)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class ImuSample:
    """One IMU epoch: increments over (t_prev, t] in the sensor frame.

    dtheta [rad], dv [m/s], temperature [deg C] (nan if absent),
    mag [T] magnetic flux density (nan if absent; replay files carry nT).
    """

    t: float
    dtheta: np.ndarray
    dv: np.ndarray
    temperature: float = NAN
    mag: np.ndarray = field(default_factory=lambda: _vec([NAN, NAN, NAN]))

    def __post_init__(self) -> None:
        object.__setattr__(self, "dtheta", _vec(self.dtheta))
        object.__setattr__(self, "dv", _vec(self.dv))
        object.__setattr__(self, "mag", _vec(self.mag))


@dataclass(frozen=True)
class GnssFix:
    """GNSS antenna position: lat/lon [rad], ellipsoidal height [m], 1-sigma NED [m].

    quality follows GGA (0 none, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float, ...).
    geoid_sep is the geoid separation N [m] the receiver reported (h = altitude MSL + N).
    """

    t: float
    lat: float
    lon: float
    h: float
    sigma_n: float = NAN
    sigma_e: float = NAN
    sigma_d: float = NAN
    quality: int = 1
    nsat: int = -1
    hdop: float = NAN
    geoid_sep: float = NAN


@dataclass(frozen=True)
class GnssVelocity:
    """GNSS antenna velocity in NED [m/s] with 1-sigma per axis [m/s]."""

    t: float
    vel_n: np.ndarray
    sigma: np.ndarray = field(default_factory=lambda: _vec([NAN, NAN, NAN]))

    def __post_init__(self) -> None:
        object.__setattr__(self, "vel_n", _vec(self.vel_n))
        object.__setattr__(self, "sigma", _vec(self.sigma))


@dataclass(frozen=True)
class CourseOverGround:
    """Course [rad, true] and speed [m/s] over ground (RMC/VTG)."""

    t: float
    course: float
    speed: float


@dataclass(frozen=True)
class Heading:
    """External true heading [rad] (HDT/THS from a gyrocompass or dual-antenna GNSS)."""

    t: float
    heading: float
    sigma: float = NAN
    source: str = ""


@dataclass(frozen=True)
class SpeedLog:
    """Speed log (VBW/VHW): longitudinal (+ forward) and transverse (+ starboard) speed [m/s].

    ``ground`` tells speed over ground (VBW ground fields) from speed through water.
    Transverse is nan when the log does not give it (VHW).
    """

    t: float
    longitudinal: float
    transverse: float = NAN
    ground: bool = False


@dataclass(frozen=True)
class UtcTime:
    """Mapping of a sensor time ``t`` to UTC seconds since 1970 (ZDA/RMC)."""

    t: float
    utc: float
