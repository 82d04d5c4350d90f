"""Exact IMU increments and the integrated trajectory on a rotating WGS84 Earth.

Problem: from the analytic vessel motion (:mod:`seapath.sim.motion`), produce
what a perfect integrating IMU away from the CG (``lever_imu_to_cg_b``) outputs,
block by block for an unbounded run, together with the truth it must match.

Equations (NED ``n``, FRD ``b``, :mod:`seapath.fusion` conventions):

* ``omega_ib_b = omega_nb_b + C_bn (omega_ie_n + omega_en_n)``, Earth rate and
  transport rate at the IMU point (``omega_en`` from the IMU-point velocity).
* ``f_b = C_bn (dv_n/dt + (2 omega_ie_n + omega_en_n) x v_n - g_n)``,
  ``g_n = (0, 0, gravity(lat, h))``, ``v_n`` the IMU-point velocity over ground.
* Increments over ``(t_{k-1}, t_k]``: ``dtheta_k = int omega_ib_b dt`` and
  ``dv_k = int f_b dt`` in body axes (what an ideal integrating IMU outputs,
  not rotation vectors), by Gauss-Legendre quadrature with ``n_nodes`` nodes on
  each of ``n_sub`` sub-intervals (default 5 x 1: error < 1e-15 rad per step for
  10 Hz, 2 mrad coning at 200 Hz; checked against 8 x 4 in the tests).
* Position: the IMU point is the navigation reference. Its latitude and
  longitude integrate ``earth.lla_rates`` of its velocity by the same
  quadrature (radii at the nodes, latitude at the nodes refined by
  fixed-point iteration); its height is analytic,
  ``h_imu = h0 - heave_cg - (C_nb L)_d``. ``h0`` is the CG height at mean
  draught; mean sea level is treated as the ellipsoid (``h0 = 0`` by default).
  At ``t0`` the CG is at the start point; the CG (and any other point) is
  placed from the IMU point by the linearised NED offset
  ``dlat = dN / (R_M + h)``, ``dlon = dE / ((R_N + h) cos lat)``, ``dh = -dD``.
* Heave at the IMU point (+ down) is ``heave_cg + (C_nb L)_d - L_d``: the down
  displacement from where the point is with the ship level at mean draught.

Epoch times are ``t_k = t0 + k / rate_hz`` from an integer counter, so blocks
of any size give the same grid; only the cumulative latitude/longitude sums
can differ between block sizes, at the 1e-16 rad rounding level.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from seapath.fusion import earth
from seapath.sim.motion import Kinematics, PointMotion, VesselMotion, point_motion, wrap_heading

Array = NDArray[np.float64]
_CHUNK = 2048


@dataclass(frozen=True)
class TruthBlock:
    """Truth at the IMU epochs of one block (all (N,) or (N, 3); rad, m, m/s, rad/s, m/s^2).

    ``lat, lon, h``, ``vel_n``, ``heave`` refer to the IMU point; ``euler`` is
    (roll, pitch, heading in [0, 2 pi)); ``omega_nb_b`` the body rate relative
    to NED; ``omega_ib_b`` and ``f_b`` the instantaneous inertial rate and
    specific force the IMU senses; ``f_n = C_nb f_b``; ``*_cg`` the CG.
    """

    t: Array
    lat: Array
    lon: Array
    h: Array
    vel_n: Array
    euler: Array
    heave: Array
    omega_nb_b: Array
    omega_ib_b: Array
    f_b: Array
    f_n: Array
    lat_cg: Array
    lon_cg: Array
    h_cg: Array
    heave_cg: Array

    @staticmethod
    def concatenate(blocks: list["TruthBlock"]) -> "TruthBlock":
        """Join consecutive blocks along time."""
        names = TruthBlock.__dataclass_fields__
        return TruthBlock(**{k: np.concatenate([getattr(b, k) for b in blocks]) for k in names})


def offset_lla(lat: Array, lon: Array, h: Array, offset_n: Array) -> tuple[Array, Array, Array]:
    """Geodetic position of a point at NED offset ``offset_n`` (N, 3) [m] (linearised, |offset| << R)."""
    rm, rn = earth.radii(lat)
    return (lat + offset_n[:, 0] / (rm + h),
            lon + offset_n[:, 1] / ((rn + h) * np.cos(lat)),
            h - offset_n[:, 2])


def inertial_terms(lat: Array, h: Array, vel_n: Array) -> tuple[Array, Array, Array]:
    """Earth rate, transport rate (N, 3) [rad/s] and gravity vector g_n (N, 3) [m/s^2]."""
    w_ie = earth.earth_rate_n(lat)
    w_en = earth.transport_rate_n(lat, h, vel_n)
    g_n = np.zeros_like(vel_n)
    g_n[:, 2] = earth.gravity(lat, h)
    return w_ie, w_en, g_n


def sensed(kin: Kinematics, pt: PointMotion, lat: Array, h: Array) -> tuple[Array, Array]:
    """``omega_ib_b`` and ``f_b`` (N, 3) of an IMU moving as ``pt`` with attitude ``kin.C_nb``."""
    w_ie, w_en, g_n = inertial_terms(lat, h, pt.vel_n)
    to_b = lambda v: np.einsum("nji,nj->ni", kin.C_nb, v)  # noqa: E731  (C_bn @ v)
    omega_ib = kin.omega_nb_b + to_b(w_ie + w_en)
    f_b = to_b(pt.acc_n + np.cross(2.0 * w_ie + w_en, pt.vel_n) - g_n)
    return omega_ib, f_b


def _gauss_nodes(n_nodes: int, n_sub: int) -> tuple[Array, Array]:
    """Node positions in [0, 1] and weights (summing to 1) of composite Gauss-Legendre."""
    x, w = np.polynomial.legendre.leggauss(n_nodes)
    frac = np.concatenate([(s + 0.5 * (x + 1.0)) / n_sub for s in range(n_sub)])
    return frac, np.tile(0.5 * w / n_sub, n_sub)


class ImuTruthGenerator:
    """Streams exact IMU increments and truth for a vessel motion, block after block.

    ``next(n)`` returns the next ``n`` epochs; state (epoch counter, IMU-point
    latitude and longitude) carries across calls, so block sizes do not matter.
    """

    def __init__(self, motion: VesselMotion, lever_imu_to_cg_b: ArrayLike, rate_hz: float,
                 start_lla: tuple[float, float, float], t0_s: float = 0.0,
                 n_nodes: int = 5, n_sub: int = 1):
        self.motion = motion
        self.lever_b = -np.asarray(lever_imu_to_cg_b, dtype=float).reshape(3)     # the motion is the CG's: CG to IMU
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.t0_s = float(t0_s)
        self.h0 = float(start_lla[2])
        self._frac, self._w = _gauss_nodes(n_nodes, n_sub)
        self._k = 0
        kin = motion.evaluate([t0_s])
        off = point_motion(kin, self.lever_b).offset_n
        lat, lon, _ = offset_lla(np.array([start_lla[0]]), np.array([start_lla[1]]), np.array([self.h0]), off)
        self._lat, self._lon = float(lat[0]), float(lon[0])
        self._hist_t = np.array([self.t0_s])
        self._hist_lat, self._hist_lon = np.array([self._lat]), np.array([self._lon])

    @property
    def epoch(self) -> int:
        """Number of epochs generated so far."""
        return self._k

    @property
    def t_s(self) -> float:
        """Time of the last generated epoch (``t0`` before the first)."""
        return self.t0_s + self._k * self.dt

    def next(self, n: int) -> tuple[TruthBlock, Array, Array]:
        """Truth, ``dtheta`` (n, 3) [rad] and ``dv`` (n, 3) [m/s] of the next ``n`` epochs."""
        t_prev, lat_prev, lon_prev = self.t_s, self._lat, self._lon
        parts = [self._chunk(min(_CHUNK, n - i)) for i in range(0, n, _CHUNK)] or [self._chunk(0)]
        truth = TruthBlock.concatenate([p[0] for p in parts])
        self._hist_t = np.concatenate([[t_prev], truth.t])
        self._hist_lat = np.concatenate([[lat_prev], truth.lat])
        self._hist_lon = np.concatenate([[lon_prev], truth.lon])
        return truth, np.concatenate([p[1] for p in parts]), np.concatenate([p[2] for p in parts])

    def position_at(self, t_query: ArrayLike) -> tuple[Array, Array, Array]:
        """IMU-point (lat, lon, h) at times inside the last block ``[t_prev, t_s]`` (M,).

        Integrates the analytic velocity from the preceding epoch with the same quadrature.
        """
        tq = np.atleast_1d(np.asarray(t_query, dtype=float))
        idx = np.clip(np.searchsorted(self._hist_t, tq, side="right") - 1, 0, self._hist_t.size - 1)
        ta, lat0, lon0 = self._hist_t[idx], self._hist_lat[idx], self._hist_lon[idx]
        span = tq - ta
        nodes = ta[:, None] + self._frac[None, :] * span[:, None]
        kin = self.motion.evaluate(nodes.ravel())
        pt = point_motion(kin, self.lever_b)
        h = self._height(kin, pt).reshape(nodes.shape)
        vn, ve = pt.vel_n[:, 0].reshape(nodes.shape), pt.vel_n[:, 1].reshape(nodes.shape)
        dlat = np.zeros_like(tq)
        for _ in range(2):
            lat_nodes = lat0[:, None] + self._frac[None, :] * dlat[:, None]
            rm, rn = earth.radii(lat_nodes)
            dlat = span * ((vn / (rm + h)) @ self._w)
        dlon = span * ((ve / ((rn + h) * np.cos(lat_nodes))) @ self._w)
        kin_q = self.motion.evaluate(tq)
        return lat0 + dlat, lon0 + dlon, self._height(kin_q, point_motion(kin_q, self.lever_b))

    def _height(self, kin: Kinematics, pt: PointMotion) -> Array:
        return self.h0 - kin.heave - pt.offset_n[:, 2]

    def _chunk(self, n: int) -> tuple[TruthBlock, Array, Array]:
        k = np.arange(self._k + 1, self._k + n + 1)
        t = self.t0_s + k * self.dt
        nodes = (t - self.dt)[:, None] + self._frac[None, :] * self.dt
        kin_n = self.motion.evaluate(nodes.ravel())
        pt_n = point_motion(kin_n, self.lever_b)
        h_n = self._height(kin_n, pt_n).reshape(nodes.shape)
        lat, lon, lat_nodes = self._integrate_epochs(pt_n.vel_n, h_n)
        omega_ib, f_b = sensed(kin_n, pt_n, lat_nodes.ravel(), h_n.ravel())
        m = self._frac.size
        dtheta = self.dt * np.einsum("nmi,m->ni", omega_ib.reshape(n, m, 3), self._w)
        dv = self.dt * np.einsum("nmi,m->ni", f_b.reshape(n, m, 3), self._w)
        truth = self._epoch_truth(t, lat, lon)
        if n:
            self._lat, self._lon, self._k = float(lat[-1]), float(lon[-1]), self._k + n
        return truth, dtheta, dv

    def _integrate_epochs(self, vel_nodes: Array, h: Array) -> tuple[Array, Array, Array]:
        """IMU-point latitude/longitude at the epochs and latitude at the nodes (fixed point, 3 passes)."""
        n, m = h.shape
        vn, ve = vel_nodes[:, 0].reshape(n, m), vel_nodes[:, 1].reshape(n, m)
        lat_start, dlat = np.full(n, self._lat), np.zeros(n)
        for _ in range(3):
            lat_nodes = lat_start[:, None] + self._frac[None, :] * dlat[:, None]
            rm, rn = earth.radii(lat_nodes)
            dlat = self.dt * (vn / (rm + h)) @ self._w
            lat = self._lat + np.cumsum(dlat)
            lat_start = np.concatenate([[self._lat], lat[:-1]])
        lat_nodes = lat_start[:, None] + self._frac[None, :] * dlat[:, None]
        rm, rn = earth.radii(lat_nodes)
        dlon = self.dt * (ve / ((rn + h) * np.cos(lat_nodes))) @ self._w
        return lat, self._lon + np.cumsum(dlon), lat_nodes

    def _epoch_truth(self, t: Array, lat: Array, lon: Array) -> TruthBlock:
        kin = self.motion.evaluate(t)
        pt = point_motion(kin, self.lever_b)
        h = self._height(kin, pt)
        omega_ib, f_b = sensed(kin, pt, lat, h)
        lat_cg, lon_cg, h_cg = offset_lla(lat, lon, h, -pt.offset_n)
        euler = kin.euler.copy()
        euler[:, 2] = wrap_heading(euler[:, 2])
        heave = kin.heave + pt.offset_n[:, 2] - self.lever_b[2]
        return TruthBlock(t, lat, lon, h, pt.vel_n, euler, heave, kin.omega_nb_b, omega_ib, f_b,
                          np.einsum("nij,nj->ni", kin.C_nb, f_b), lat_cg, lon_cg, h_cg, kin.heave)
