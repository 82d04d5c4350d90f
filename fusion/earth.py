"""WGS84 Earth model: radii of curvature, normal gravity, Earth and transport rate,
and conversions between geodetic, ECEF and local NED coordinates.

Geodetic coordinates are (lat, lon, h): radians and metres above the ellipsoid.
Rates are in the navigation frame ``n`` (NED). See :mod:`seapath.fusion`.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

A = 6378137.0                      # semi-major axis [m]
F = 1.0 / 298.257223563            # flattening
E2 = F * (2.0 - F)                 # first eccentricity squared
B = A * (1.0 - F)                  # semi-minor axis [m]
OMEGA_IE = 7.292115e-5             # Earth rotation rate [rad/s]
GM = 3.986004418e14                # gravitational constant [m^3/s^2]
G_EQUATOR = 9.7803253359           # normal gravity at the equator [m/s^2]
G_POLE = 9.8321849378              # normal gravity at the pole [m/s^2]
_K_SOMIGLIANA = (B * G_POLE - A * G_EQUATOR) / (A * G_EQUATOR)
_M = OMEGA_IE**2 * A**2 * B / GM


def radii(lat: ArrayLike) -> tuple[Array, Array]:
    """Meridian radius R_M and prime-vertical radius R_N [m] at geodetic latitude ``lat``."""
    s2 = np.sin(lat) ** 2
    d = 1.0 - E2 * s2
    return A * (1.0 - E2) / d**1.5, A / np.sqrt(d)


def gravity(lat: ArrayLike, h: ArrayLike) -> Array:
    """Normal gravity magnitude [m/s^2] (Somigliana, with the WGS84 free-air height term).

    Gravity here includes the centrifugal part, i.e. it is what a plumb line feels;
    in NED it points down: ``g_n = (0, 0, gravity(lat, h))``.
    """
    s2 = np.sin(lat) ** 2
    g0 = G_EQUATOR * (1.0 + _K_SOMIGLIANA * s2) / np.sqrt(1.0 - E2 * s2)
    h = np.asarray(h, dtype=float)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + _M - 2.0 * F * s2) * h + 3.0 / A**2 * h**2)


def earth_rate_n(lat: ArrayLike) -> Array:
    """Earth rotation rate omega_ie expressed in NED [rad/s], shape (..., 3)."""
    lat = np.asarray(lat, dtype=float)
    return np.stack(np.broadcast_arrays(OMEGA_IE * np.cos(lat), 0.0 * lat, -OMEGA_IE * np.sin(lat)), axis=-1)


def transport_rate_n(lat: ArrayLike, h: ArrayLike, vel_n: ArrayLike) -> Array:
    """Transport rate omega_en of the NED frame over the ellipsoid [rad/s], shape (..., 3)."""
    vel_n = np.asarray(vel_n, dtype=float)
    rm, rn = radii(lat)
    vn, ve = vel_n[..., 0], vel_n[..., 1]
    return np.stack(
        [ve / (rn + h), -vn / (rm + h), -ve * np.tan(lat) / (rn + h)], axis=-1
    )


def lla_rates(lat: ArrayLike, h: ArrayLike, vel_n: ArrayLike) -> Array:
    """Time derivative of (lat, lon, h) for NED velocity ``vel_n``, shape (..., 3)."""
    vel_n = np.asarray(vel_n, dtype=float)
    rm, rn = radii(lat)
    return np.stack(
        [vel_n[..., 0] / (rm + h), vel_n[..., 1] / ((rn + h) * np.cos(lat)), -vel_n[..., 2]], axis=-1
    )


def lla_to_ecef(lat: ArrayLike, lon: ArrayLike, h: ArrayLike) -> Array:
    """Geodetic to ECEF [m], shape (..., 3)."""
    _, rn = radii(lat)
    cl, sl = np.cos(lat), np.sin(lat)
    return np.stack(
        [(rn + h) * cl * np.cos(lon), (rn + h) * cl * np.sin(lon), (rn * (1.0 - E2) + h) * sl], axis=-1
    )


def ecef_to_lla(r_e: ArrayLike) -> tuple[Array, Array, Array]:
    """ECEF [m] to geodetic (lat, lon, h); iterative, converged to < 1e-12 rad / 1 um."""
    r_e = np.asarray(r_e, dtype=float)
    x, y, z = r_e[..., 0], r_e[..., 1], r_e[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - E2))
    h = np.zeros_like(p)
    for _ in range(6):
        _, rn = radii(lat)
        h = p / np.cos(lat) - rn
        lat = np.arctan2(z, p * (1.0 - E2 * rn / (rn + h)))
    _, rn = radii(lat)
    h = p / np.cos(lat) - rn
    return lat, lon, h


def C_ne(lat: float, lon: float) -> Array:
    """DCM mapping ECEF vectors to NED at (lat, lon)."""
    sl, cl = np.sin(lat), np.cos(lat)
    so, co = np.sin(lon), np.cos(lon)
    return np.array([[-sl * co, -sl * so, cl], [-so, co, 0.0], [-cl * co, -cl * so, -sl]])


def lla_to_ned(lat: ArrayLike, lon: ArrayLike, h: ArrayLike, ref: tuple[float, float, float]) -> Array:
    """Geodetic to local NED [m] about the reference point ``ref = (lat0, lon0, h0)``."""
    r0 = lla_to_ecef(*ref)
    d = lla_to_ecef(lat, lon, h) - r0
    return d @ C_ne(ref[0], ref[1]).T


def ned_to_lla(p_n: ArrayLike, ref: tuple[float, float, float]) -> tuple[Array, Array, Array]:
    """Local NED [m] about ``ref`` back to geodetic (lat, lon, h)."""
    r0 = lla_to_ecef(*ref)
    r = r0 + np.asarray(p_n, dtype=float) @ C_ne(ref[0], ref[1])
    return ecef_to_lla(r)


# ---------------------------------------------------------------- one point, on floats
# The functions above on one point, operation for operation, for the smoother's every state
# (numpy's many small calls on 0-d arrays cost more than the arithmetic). ``math``'s sin, cos,
# sqrt and pow give numpy's bits (pinned in tests/test_smoother_speed_terms.py); numpy's SIMD
# ``arctan2`` and ``hypot`` differ from libm's in the last bit (see ecef_to_lla_point).

def lla_to_ecef_point(lat: float, lon: float, h: float) -> tuple[float, float, float]:
    """:func:`lla_to_ecef` of one point [m]: the same operations on floats."""
    rn = A / math.sqrt(1.0 - E2 * math.sin(lat) ** 2)
    cl, sl = math.cos(lat), math.sin(lat)
    return (rn + h) * cl * math.cos(lon), (rn + h) * cl * math.sin(lon), (rn * (1.0 - E2) + h) * sl


def ecef_to_lla_point(x: float, y: float, z: float) -> tuple[float, float, float]:
    """:func:`ecef_to_lla` of one point (lat, lon, h): the same iteration on floats.

    On ``math``'s ``atan2`` and ``hypot`` (numpy's on a float costs 1 us a call, ten
    calls a point, at every smoother state); they differ from numpy's SIMD ones in the
    last bit, so the result agrees with :func:`ecef_to_lla` to 1e-15 rad and 1e-7 m.
    """
    atan2 = math.atan2
    lon = atan2(y, x)
    p = math.hypot(x, y)
    lat = atan2(z, p * (1.0 - E2))
    for _ in range(6):
        rn = A / math.sqrt(1.0 - E2 * math.sin(lat) ** 2)
        h = p / math.cos(lat) - rn
        lat = atan2(z, p * (1.0 - E2 * rn / (rn + h)))
    rn = A / math.sqrt(1.0 - E2 * math.sin(lat) ** 2)
    return lat, lon, p / math.cos(lat) - rn


def C_ne_point(lat: float, lon: float) -> Array:
    """:func:`C_ne`: the DCM mapping ECEF vectors to NED at (lat, lon), from floats."""
    sl, cl = math.sin(lat), math.cos(lat)
    so, co = math.sin(lon), math.cos(lon)
    return np.array([[-sl * co, -sl * so, cl], [-so, co, 0.0], [-cl * co, -cl * so, -sl]])


def gravity_point(lat: float, h: float) -> float:
    """:func:`gravity` [m/s^2] at one point: the same operations on floats."""
    s2 = math.sin(lat) ** 2
    g0 = G_EQUATOR * (1.0 + _K_SOMIGLIANA * s2) / math.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + _M - 2.0 * F * s2) * h + 3.0 / A**2 * (h * h))   # numpy: h**2 = h * h
