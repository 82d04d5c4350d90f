"""Motion at monitoring points: heave, surge, sway, velocity and position away from the IMU.

Problem: the MRU measures at the IMU, but a survey needs heave at the echo-sounder
transducer, a DP or crane operator at the CG or a crane tip. A rigid point at
the lever arm ``r`` (body FRD, IMU to point, metres) moves with the IMU plus the
rotation of ``r``. :class:`MotionPoints` takes the per-block arrays the processor
already has (attitude, body rate, specific force, vertical acceleration, the
real-time heave at the IMU, position and velocity) and returns
:class:`MotionBlock`: per point the real-time and delayed heave and heave rate,
surge, sway, velocity and position; at the IMU also surge/sway
(:class:`SurgeSway`: the horizontal displacement about the mean track in the
level heading frame), the delayed heave and surge/sway
(:class:`~seapath.fusion.heave_delayed.DelayedHeave`), the auto mode
(:class:`~seapath.fusion.heave_auto.AutoHeave`) and the divergence alarm.

Kinematics (``C_nb = Rz(psi) R_lv``, ``R_lv = Ry(theta) Rx(phi)`` the level-heading
to body rotation; exact, full attitude, no small-angle approximation):

* ``[surge, sway, heave]_P = [surge, sway, heave]_IMU + (R_lv - I) r``: the
  displacement of the point about its position with the ship level, in the
  level heading frame (the third component is ``(C_nb r)_d - r_d``, the
  simulator's definition of heave at a point);
* heave rate ``w_P = w_IMU + (R_lv (omega x r))_z``;
  velocity ``v_P = v_IMU + C_nb (omega x r)``, eq. (11) integrated;
* position ``p_P = p_IMU + C_nb r`` (NED offset), placed by
  ``dlat = dN / (R_M + h)``, ``dlon = dE / ((R_N + h) cos lat)``, ``dh = -dD``;
* delayed heave at a point: the delayed IMU heave plus ``((R_lv - I) r)_z`` at the
  delayed epoch (the geometric part is exact, so it needs no filtering).

Assumptions: ``omega`` is the compensated gyro rate ``omega_ib_b``; the Earth and
transport rates (< 1e-4 rad/s) it contains add < 2 mm/s at 20 m. Heave is
referenced to the level ship: a static list or trim shows at a point as the
constant depth change it really causes. Flags are per epoch and nothing depends
on how the epochs are split into blocks (daemon and replay agree).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import earth
from .heave import RealtimeHeave
from .heave_auto import TILT_SIGMA_RAD, AutoHeave
from .heave_delayed import SMALL_BLOCK, DelayedHeave, DivergenceMonitor, interp_between

Array = NDArray[np.float64]
Vec3 = tuple[float, float, float]
# per sample: x_n, x_e, v_n, v_e, settled, manoeuvring (SurgeSway.update_ne_run)
NeRun = tuple[list[float], list[float], list[float], list[float], list[bool], list[bool]]
MAX_POINTS = 5                        # the CG and up to four monitoring points
TURN_RATE_RAD_S = math.radians(0.3)   # |yaw rate| (5 s mean) above this: turning
MANOEUVRE_ACCEL_MPS2 = 0.05           # |low-frequency horizontal acceleration| above this: manoeuvring
TURN_LP_S = 5.0                       # time constant of the yaw-rate mean
MANOEUVRE_LP_S = 30.0                 # time constant of each of the two acceleration low passes


class SurgeSway:
    """Real-time surge and sway [m] and their rates [m/s] at the IMU point (the filter of :mod:`.heave`).

    Definition: the horizontal displacement of the point about its mean track
    (the path it would follow without wave motion: a straight line at constant
    velocity, or a point in DP), expressed in the level heading frame: surge +
    forward along the heading, sway + starboard. Each of the north and east
    kinematic accelerations ``a_n = f_n`` (gravity has no horizontal component)
    goes through its own :class:`RealtimeHeave` (same ``G``, period, damping and
    settling), and the displacement is rotated by the current heading:
    ``surge = cos(psi) x_N + sin(psi) x_E``, ``sway = -sin(psi) x_N + cos(psi) x_E``.
    Integrating in the navigation frame keeps a steady course free of the
    rotating-frame terms; the heading error of the MRU cancels (the same heading
    rotates ``f`` to ``n`` and back).

    A manoeuvre is low-frequency horizontal acceleration the high pass cannot
    tell from waves (a 3 deg/s turn at 10 m/s is 0.5 m/s^2 for minutes): while
    the yaw rate (``TURN_LP_S`` mean) exceeds ``TURN_RATE_RAD_S`` or the
    horizontal acceleration after two first-order low passes of ``MANOEUVRE_LP_S``
    exceeds ``MANOEUVRE_ACCEL_MPS2``, both filters are held in their restart gear
    (short corner, see :mod:`.heave`) and ``settled`` is False; it is True again
    one settling time after the manoeuvre. Tilt errors leak ``g eps`` into the
    horizontal acceleration: a MEMS MRU's slow tilt error of ~0.02 deg is 3 mm/s^2
    at periods of minutes, which the inversion zone of this filter turns into
    metres of surge and sway. :class:`MotionPoints` therefore uses this filter only
    as the fallback and for the manoeuvre detection, and the adaptive estimate of
    :mod:`.heave_auto` (whose noise model includes that tilt error) once the sea is
    measured.
    """

    def __init__(self, period_s: float = 18.0, damping: float = 0.9, max_gap_s: float = 0.1) -> None:
        self._n = RealtimeHeave(period_s, damping, max_gap_s=max_gap_s)
        self._e = RealtimeHeave(period_s, damping, max_gap_s=max_gap_s)
        self._yaw_lp = 0.0
        self._acc_lp = [0.0, 0.0, 0.0, 0.0]                  # (N, E) after the first, then the second pass
        self.manoeuvring = False

    @property
    def settled(self) -> bool:
        """True when both axes are settled and no manoeuvre is under way."""
        return self._n.settled and self._e.settled and not self.manoeuvring

    @property
    def period_s(self) -> float:
        return self._n.period_s

    def set_period(self, period_s: float) -> None:
        """Follow the heave period (e.g. the heave filter's auto period)."""
        self._n.set_period(period_s)
        self._e.set_period(period_s)

    def update(self, a_north: float, a_east: float, heading: float, yaw_rate: float,
               dt_s: float) -> tuple[float, float, float, float]:
        """One sample -> ``(surge, sway, surge_rate, sway_rate)``; NaN without a heading."""
        x_n, x_e, v_n, v_e = self.update_ne(a_north, a_east, yaw_rate, dt_s)
        (surge, sway), (surge_rate, sway_rate) = to_heading_frame(x_n, x_e, heading), \
            to_heading_frame(v_n, v_e, heading)
        return surge, sway, surge_rate, sway_rate

    def update_ne(self, a_north: float, a_east: float, yaw_rate: float,
                  dt_s: float) -> tuple[float, float, float, float]:
        """One sample -> the north and east displacement and rate ``(x_n, x_e, v_n, v_e)`` before the rotation."""
        x_n, v_n = self._n.update(a_north, dt_s)
        x_e, v_e = self._e.update(a_east, dt_s)
        self._detect(a_north, a_east, yaw_rate, dt_s)
        return x_n, x_e, v_n, v_e

    def update_ne_run(self, a_north: list[float], a_east: list[float], yaw_rate: list[float],
                      dt_s: list[float]) -> NeRun:
        """:meth:`update_ne` over a run of samples (floats, ``dt_s`` > 0), then :attr:`settled` and
        :attr:`manoeuvring` after each: ``(x_n, x_e, v_n, v_e, settled, manoeuvring)`` lists, the same bits.

        The manoeuvre detection depends on the inputs alone, so it runs first; each
        filter then runs the whole run (:meth:`RealtimeHeave.update_run`), restarted
        after each manoeuvring sample, its ``settled`` read where the property would
        read it (east only where north is settled).
        """
        turning = self._detect_run(a_north, a_east, yaw_rate, dt_s)
        x_n, v_n, settled_n = self._n.update_run(a_north, dt_s, turning, [True] * len(turning))
        x_e, v_e, settled_e = self._e.update_run(a_east, dt_s, turning, settled_n)
        if turning:
            self.manoeuvring = turning[-1]
        return x_n, x_e, v_n, v_e, [n and e and not m for n, e, m in zip(settled_n, settled_e, turning)], turning

    def _detect(self, a_north: float, a_east: float, yaw_rate: float, dt_s: float) -> None:
        if math.isfinite(yaw_rate) and dt_s < 1.0:
            self._yaw_lp += dt_s / TURN_LP_S * (yaw_rate - self._yaw_lp)
        if math.isfinite(a_north) and math.isfinite(a_east) and dt_s < 1.0:
            k, lp = dt_s / MANOEUVRE_LP_S, self._acc_lp
            lp[0] += k * (a_north - lp[0])
            lp[1] += k * (a_east - lp[1])
            lp[2] += k * (lp[0] - lp[2])
            lp[3] += k * (lp[1] - lp[3])
        self.manoeuvring = (abs(self._yaw_lp) > TURN_RATE_RAD_S
                            or math.hypot(self._acc_lp[2], self._acc_lp[3]) > MANOEUVRE_ACCEL_MPS2)
        if self.manoeuvring:
            self._n.restart()
            self._e.restart()

    def _detect_run(self, a_north: list[float], a_east: list[float], yaw_rate: list[float],
                    dt_s: list[float]) -> list[bool]:
        """:meth:`_detect` over the samples without its restarts: manoeuvring after each (the same arithmetic
        with the low passes in locals; :meth:`_detect` stays the one-sample path, a call cheaper)."""
        yaw_lp, (lp0, lp1, lp2, lp3), isfinite, out = self._yaw_lp, self._acc_lp, math.isfinite, []
        for a_n, a_e, r, dt in zip(a_north, a_east, yaw_rate, dt_s):
            if isfinite(r) and dt < 1.0:
                yaw_lp += dt / TURN_LP_S * (r - yaw_lp)
            if isfinite(a_n) and isfinite(a_e) and dt < 1.0:
                k = dt / MANOEUVRE_LP_S
                lp0 += k * (a_n - lp0)
                lp1 += k * (a_e - lp1)
                lp2 += k * (lp0 - lp2)
                lp3 += k * (lp1 - lp3)
            out.append(abs(yaw_lp) > TURN_RATE_RAD_S or math.hypot(lp2, lp3) > MANOEUVRE_ACCEL_MPS2)
        self._yaw_lp, self._acc_lp = yaw_lp, [lp0, lp1, lp2, lp3]
        return out


def to_heading_frame(north: float, east: float, heading: float) -> tuple[float, float]:
    """``(forward, starboard) = (cos psi n + sin psi e, -sin psi n + cos psi e)``; NaN without a heading."""
    c, s = math.cos(heading), math.sin(heading)
    return c * north + s * east, -s * north + c * east


@dataclass(frozen=True)
class MotionConfig:
    """SI configuration of :class:`MotionPoints` (built by ``seapath.config.motion_config``)."""

    period_s: float = 18.0
    damping: float = 0.9
    auto: bool = False
    accel_vrw_mps_sqrt_s: float = 0.05 / 60.0    # accelerometer white noise (velocity random walk)
    delay_s: float = 150.0
    divergence_limit_m: float = 0.25
    points: tuple[tuple[str, Vec3], ...] = (("cg", (0.0, 0.0, 0.0)),)
    max_gap_s: float = 0.1

    def __post_init__(self) -> None:
        names = [n for n, _ in self.points]
        if len(names) > MAX_POINTS or len(set(names)) != len(names):
            raise ValueError(f"MotionConfig.points: expected at most {MAX_POINTS} distinct names, found {names}")
        for name, r in self.points:
            if len(r) != 3 or not all(math.isfinite(x) for x in r):
                raise ValueError(f"MotionConfig.points[{name!r}]: expected 3 finite metres, found {r!r}")


@dataclass(frozen=True)
class NavSegment:
    """A run of the navigation solution at the IMU, one row per epoch: what the motion at
    the CG and the monitoring points is made of (:meth:`MotionPoints.update_rest`).

    ``t`` (N,) [s]; ``roll``, ``pitch``, ``heading`` (N,) [rad]; ``rate_b`` (N, 3) the
    compensated body rate [rad/s]; ``f_n`` (N, 3) specific force in n [m/s^2]; ``lat``,
    ``lon`` (N,) [rad]; ``h`` (N,) [m]; ``vel_n`` (N, 3) NED [m/s].
    """

    t: Array
    roll: Array
    pitch: Array
    heading: Array
    rate_b: Array
    f_n: Array
    lat: Array
    lon: Array
    h: Array
    vel_n: Array


@dataclass
class MotionBlock:
    """Per IMU epoch (N,) at the IMU, and (N, P) per point (``names``); heave + down, metres, m/s, rad."""

    heave: Array                        # real-time heave at the IMU (adaptive in auto mode once designed)
    heave_rate: Array
    heave_adaptive: Array               # bool: heave is the adaptive (auto) estimate
    surge: Array
    sway: Array
    heave_period: Array                 # heave period in use [s]
    heave_settled: Array                # bool
    surge_sway_settled: Array           # bool
    delayed_t: Array                    # epoch the delayed values refer to: t - delay_s
    delayed_heave: Array
    delayed_heave_rate: Array
    delayed_surge: Array                # delayed surge and sway at the IMU, heading at delayed_t
    delayed_sway: Array
    heave_divergence: Array             # RMS real-time minus delayed heave at delayed_t [m]
    divergence_alarm: Array             # bool
    point_heave: Array
    point_heave_rate: Array
    point_surge: Array
    point_sway: Array
    point_delayed_heave: Array
    point_delayed_heave_rate: Array
    point_vel_n: Array                  # (N, P, 3)
    point_lat: Array
    point_lon: Array
    point_h: Array
    names: tuple[str, ...] = field(default=())

    @staticmethod
    def concat(blocks: list["MotionBlock"]) -> "MotionBlock":
        """Join consecutive blocks along time (the names of the first)."""
        arrays = [f.name for f in fields(MotionBlock) if f.name != "names"]
        parts = {n: np.concatenate([getattr(b, n) for b in blocks]) for n in arrays}
        return MotionBlock(names=blocks[0].names if blocks else (), **parts)


def _matrix(c: tuple) -> tuple:
    """The rows of ``Rz(psi) Ry(theta) Rx(phi)`` from ``c = (cos phi, sin phi, cos theta, sin theta, cos psi,
    sin psi)``.

    Nine entries ``(C00, C01, C02, C10, ..., C22)``, those of
    :func:`~seapath.fusion.rotation.euler_to_dcm`; floats or broadcasting arrays
    alike, once per epoch for all the vectors it rotates.
    """
    cr, sr, cp, sp, ch, sh = c
    return (ch * cp, ch * sp * sr - sh * cr, ch * sp * cr + sh * sr,
            sh * cp, sh * sp * sr + ch * cr, sh * sp * cr - ch * sr,
            -sp, cp * sr, cp * cr)


def _rigid(level: tuple, yaw: tuple, w: tuple, r: tuple) -> tuple:
    """:func:`lever_terms` of one rate ``w`` and lever ``r``: their 12 components in order (floats or arrays alike).

    ``level`` and ``yaw`` are the :func:`_matrix` entries of ``R_lv`` and
    ``Rz(psi)``. Each product ``C u`` sums its rows as ``(C_i0 u_0 + C_i2 u_2) +
    C_i1 u_1``, the order of ``np.einsum`` on three terms, so that the scalar and
    the array path give the same bits; the four products are written out (no call
    per product: this runs per epoch and point in the daemon's one-sample path).
    """
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = level
    b00, b01, b02, b10, b11, b12, b20, b21, b22 = yaw
    r0, r1, r2 = r
    w0, w1, w2 = w
    d0 = ((a00 * r0 + a02 * r2) + a01 * r1) - r0                            # (R_lv - I) r
    d1 = ((a10 * r0 + a12 * r2) + a11 * r1) - r1
    d2 = ((a20 * r0 + a22 * r2) + a21 * r1) - r2
    x0, x1, x2 = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0    # w x r
    v0 = (a00 * x0 + a02 * x2) + a01 * x1                                   # R_lv (w x r)
    v1 = (a10 * x0 + a12 * x2) + a11 * x1
    v2 = (a20 * x0 + a22 * x2) + a21 * x1
    o0, o1, o2 = d0 + r0, d1 + r1, d2 + r2                                  # R_lv r
    return (d0, d1, d2, v0, v1, v2,
            (b00 * o0 + b02 * o2) + b01 * o1, (b10 * o0 + b12 * o2) + b11 * o1, (b20 * o0 + b22 * o2) + b21 * o1,
            (b00 * v0 + b02 * v2) + b01 * v1, (b10 * v0 + b12 * v2) + b11 * v1, (b20 * v0 + b22 * v2) + b21 * v1)


def lever_terms(roll: Array, pitch: Array, heading: Array, rate_b: Array,
                levers_b: Array) -> tuple[Array, Array, Array, Array]:
    """Rigid-body terms (N, P, 3) for levers (P, 3): ``(R_lv - I) r``, ``R_lv (w x r)``, ``C_nb r``, ``C_nb (w x r)``."""
    n, p = np.shape(roll)[0], levers_b.shape[0]
    if n * p <= SMALL_BLOCK:                             # per epoch and point on floats
        cos, sin, levers, rows = math.cos, math.sin, levers_b.tolist(), []
        for a, b, c, w in zip(np.asarray(roll).tolist(), np.asarray(pitch).tolist(), np.asarray(heading).tolist(),
                              np.asarray(rate_b).tolist()):
            level = _matrix((cos(a), sin(a), cos(b), sin(b), 1.0, 0.0))
            yaw = _matrix((1.0, 0.0, 1.0, 0.0, cos(c), sin(c)))
            rows.extend([_rigid(level, yaw, w, r) for r in levers])
        out = np.array(rows, dtype=float).reshape(n, p, 4, 3)
    else:                                                # (N, 1) epochs against (1, P) levers
        cr, sr, cp, sp, ch, sh = (f(a)[:, None] for a in (roll, pitch, heading) for f in (np.cos, np.sin))
        terms = _rigid(_matrix((cr, sr, cp, sp, 1.0, 0.0)), _matrix((1.0, 0.0, 1.0, 0.0, ch, sh)),
                       tuple(rate_b[:, None, k] for k in range(3)), tuple(levers_b[None, :, k] for k in range(3)))
        out = np.stack(terms, axis=-1).reshape(n, p, 4, 3)
    return out[:, :, 0], out[:, :, 1], out[:, :, 2], out[:, :, 3]


def place(lat: Array, lon: Array, h: Array, offset_n: Array) -> tuple[Array, Array, Array]:
    """Positions (N, P) of points at NED offsets ``offset_n`` (N, P, 3) from ``(lat, lon, h)`` (N,)."""
    rm, rn = earth.radii(lat)
    if offset_n[..., 0].size <= SMALL_BLOCK:            # per epoch and point on floats
        rows = [[(la + o[0] / (m + hi), lo + o[1] / ((r + hi) * math.cos(la)), hi - o[2]) for o in offs]
                for la, lo, hi, m, r, offs in zip(lat.tolist(), lon.tolist(), h.tolist(), rm.tolist(), rn.tolist(),
                                                  offset_n.tolist())]
        out = np.array(rows, dtype=float).reshape(offset_n.shape)
        return out[..., 0], out[..., 1], out[..., 2]
    rm, rn, lat_c, h_c = rm[:, None], rn[:, None], lat[:, None], h[:, None]
    return (lat_c + offset_n[..., 0] / (rm + h_c), lon[:, None] + offset_n[..., 1] / ((rn + h_c) * np.cos(lat_c)),
            h_c - offset_n[..., 2])


def yaw_rate(roll: Array, pitch: Array, rate_b: Array) -> Array:
    """Heading rate ``(q sin(phi) + r cos(phi)) / cos(theta)`` [rad/s] from the body rate (N, 3)."""
    return (rate_b[:, 1] * np.sin(roll) + rate_b[:, 2] * np.cos(roll)) / np.cos(pitch)


class _History:
    """Per-epoch values kept for ``span_s`` so that they can be read at the delayed epoch."""

    def __init__(self, width: int, span_s: float) -> None:
        self.span_s = span_s
        self._t = np.zeros(4096)
        self._v = np.zeros((4096, width))
        self._n = 0

    @property
    def t(self) -> Array:
        return self._t[:self._n]

    def add(self, t: Array, values: Array) -> None:
        """Append epochs (n,) and values (n, width); forget epochs older than ``span_s`` (amortised O(n))."""
        n = self._n
        if n + t.size > self._t.size:
            keep = int(np.searchsorted(self._t[:n], (t[-1] if t.size else 0.0) - self.span_s))
            n -= keep
            self._t[:n], self._v[:n] = self._t[keep:keep + n], self._v[keep:keep + n]
            if n + t.size > self._t.size:
                size = 2 * (n + t.size)
                self._t = np.concatenate([self._t[:n], np.zeros(size - n)])
                self._v = np.concatenate([self._v[:n], np.zeros((size - n, self._v.shape[1]))])
        self._t[n:n + t.size], self._v[n:n + t.size] = t, values
        self._n = n + t.size

    def at(self, t: Array) -> Array:
        """Values (N, width) at ``t``, linear between stored epochs, NaN outside them."""
        out = np.full((t.size, self._v.shape[1]), math.nan)
        ts = self.t
        if ts.size < 2:
            return out
        if t.size <= SMALL_BLOCK:
            first, last = float(self._t[0]), float(self._t[self._n - 1])
            for r, x in enumerate(t.tolist()):
                if first <= x <= last:
                    out[r] = self._at(x)
            return out
        inside = (t >= ts[0]) & (t <= ts[-1])
        if not inside.any():
            return out
        rows = slice(None) if inside.all() else inside
        t_in = t[rows]
        lo = max(0, int(np.searchsorted(ts, t_in.min())) - 1)
        hi = int(np.searchsorted(ts, t_in.max())) + 1
        for k in range(self._v.shape[1]):
            out[rows, k] = np.interp(t_in, ts[lo:hi], self._v[lo:hi, k])
        return out

    def _at(self, x: float) -> list[float]:
        """One row of :meth:`at` for ``t[0] <= x <= t[-1]``: the arithmetic of ``np.interp``, without its overhead."""
        j = int(np.searchsorted(self.t, x, side="right")) - 1
        if j >= self._n - 1:
            return self._v[self._n - 1].tolist()
        x0, x1 = self._t[j:j + 2].tolist()
        return [interp_between(x, x0, x1, f0, f1) for f0, f1 in zip(self._v[j].tolist(), self._v[j + 1].tolist())]


AXES = ("down", "north", "east")
DESIGN_PHASE_S = {"down": 0.0, "north": 20.0, "east": 40.0}
_NAN4 = (math.nan, math.nan, math.nan, math.nan)
SURGE_SWAY_RUN = 4                    # blocks from this many epochs run the surge/sway filters at once (cheaper
                                      # from 4 on, measured; the one-sample path keeps SurgeSway.update_ne)


def heading_frame(north: Array, east: Array, cos_psi: Array, sin_psi: Array) -> tuple[Array, Array]:
    """Horizontal NE vectors to the level heading frame: ``(forward, starboard)``."""
    return cos_psi * north + sin_psi * east, -sin_psi * north + cos_psi * east


class MotionPoints:
    """Surge/sway, delayed heave, divergence alarm and point kinematics, block by block (module docstring).

    Per axis (down, north, east) a :class:`DelayedHeave` gives the delayed
    displacement. Surge and sway always use the adaptive :class:`AutoHeave`
    estimate (with the MRU's slow tilt error in its noise model) once the sea is
    measured: the complementary filter lets a MEMS unit's tilt error of a few
    0.01 deg through as metres of surge and sway. They are settled only then and
    when not manoeuvring; a manoeuvre makes them measure the sea again
    (``2 delay + AUTO_SEGMENT_S`` later). With ``cfg.auto`` the heave too is
    adaptive (the complementary filter keeps its configured period and is the
    fallback). Every flag is per epoch and every change happens at an epoch fixed
    by the data, so the result does not depend on how the epochs come in blocks.
    """

    def __init__(self, cfg: MotionConfig, realtime: RealtimeHeave | None = None) -> None:
        self.cfg = cfg
        self.realtime = realtime
        self.names = tuple(n for n, _ in cfg.points)
        self.levers_b = np.array([r for _, r in cfg.points], dtype=float).reshape(-1, 3)
        self.surge_sway = SurgeSway(cfg.period_s, cfg.damping, cfg.max_gap_s)
        self.delayed = {ax: DelayedHeave(cfg.delay_s) for ax in AXES}
        self.divergence = DivergenceMonitor(cfg.divergence_limit_m)
        psd = 2.0 * cfg.accel_vrw_mps_sqrt_s**2
        # north and east design 20 s and 40 s after the heave (down): one design per step, not three
        self.auto = {ax: AutoHeave(cfg.damping, psd, self.delayed[ax].bin_s, TILT_SIGMA_RAD,
                                   design_phase_s=DESIGN_PHASE_S[ax]) for ax in AXES[1:]}
        if cfg.auto and realtime is not None:
            self.auto["down"] = AutoHeave(cfg.damping, psd, self.delayed["down"].bin_s)
            realtime.set_period(realtime.period_s)         # fixed: stops its internal auto estimate
        self._history = _History(3 + 2 * len(self.names), cfg.delay_s + 5.0)
        self._t_prev: float | None = None
        self._t_restart = -math.inf                         # data time of the heave filter's last restart
        self._delayed_down: Any = None                      # update_heave's results, for update_rest
        self._settled: Any = None
        self._heave_out: Any = None

    @property
    def auto_period_s(self) -> float:
        """The complementary heave period the measured sea calls for (auto mode; NaN until measured)."""
        return self.auto["down"].period_s if "down" in self.auto else math.nan

    def update(self, t: Array, roll: Array, pitch: Array, heading: Array, rate_b: Array, f_n: Array,
               a_down: Array, heave: Array, heave_rate: Array, lat: Array, lon: Array, h: Array,
               vel_n: Array) -> MotionBlock:
        """One block of N epochs (arrays as in the processor's MRU and navigator blocks) -> :class:`MotionBlock`.

        ``heave``/``heave_rate`` are the complementary filter's values at the IMU,
        from the :class:`RealtimeHeave` given at construction (its settling is read
        here); in auto mode the block's ``heave``/``heave_rate`` become the adaptive
        estimate once designed.
        """
        self.update_heave(t, a_down, heave, heave_rate)
        return self.update_rest(NavSegment(t, roll, pitch, heading, rate_b, f_n, lat, lon, h, vel_n))

    def update_heave(self, t: Array, a_down: Array, heave: Array, heave_rate: Array) -> tuple[Array, Array, Array]:
        """The first part of :meth:`update`: the heave at the IMU (adaptive once designed) and its rate.

        Telegrams need only this; the daemon writes them before :meth:`update_rest`
        does the remaining work of the block (surge/sway, delayed heave, points).
        Returns ``(heave, heave_rate, adaptive)``.
        """
        self._delayed_down = self.delayed["down"].update(t, a_down)
        self._settled = self._heave_settled(t, a_down, heave)
        self._heave_out = self._adapt("down", t, a_down, heave, heave_rate)
        return self._heave_out

    def update_rest(self, seg: NavSegment) -> MotionBlock:
        """The rest of :meth:`update` for the block given to :meth:`update_heave` just before."""
        t, roll, pitch, heading, rate_b, f_n = seg.t, seg.roll, seg.pitch, seg.heading, seg.rate_b, seg.f_n
        lat, lon, h, vel_n = seg.lat, seg.lon, seg.h, seg.vel_n
        n, ok = t.size, np.isfinite(roll)
        acc = {"north": np.where(ok, f_n[:, 0], math.nan), "east": np.where(ok, f_n[:, 1], math.nan)}
        delayed = {"down": self._delayed_down, **{ax: self.delayed[ax].update(t, acc[ax]) for ax in AXES[1:]}}
        settled, (heave, heave_rate, adaptive) = self._settled, self._heave_out
        x_n, x_e, ss_settled = self._surge_sway_ne(t, acc["north"], acc["east"], yaw_rate(roll, pitch, rate_b))
        cos_psi, sin_psi = np.cos(heading), np.sin(heading)
        surge, sway = heading_frame(x_n, x_e, cos_psi, sin_psi)
        disp, vel_lv, off_n, vel_n_lever = lever_terms(roll, pitch, heading, rate_b, self.levers_b)
        self._history.add(t, np.column_stack([np.where(settled, heave, math.nan), cos_psi, sin_psi,
                                              disp[..., 2], vel_lv[..., 2]]))
        t_del, past = delayed["down"][0], self._history.at(delayed["down"][0])
        d_surge, d_sway = heading_frame(delayed["north"][1], delayed["east"][1], past[:, 1], past[:, 2])
        rms, alarm = self.divergence.update(t_del, past[:, 0], delayed["down"][1])
        p = len(self.names)
        lat_p, lon_p, h_p = place(lat, lon, h, off_n)
        x_del, v_del = delayed["down"][1], delayed["down"][2]
        period = self.realtime.period_s if self.realtime is not None else self.cfg.period_s
        return MotionBlock(
            heave=heave, heave_rate=heave_rate, heave_adaptive=adaptive, surge=surge, sway=sway,
            heave_period=np.full(n, period), heave_settled=settled,
            surge_sway_settled=ss_settled, delayed_t=t_del, delayed_heave=x_del,
            delayed_heave_rate=v_del, delayed_surge=d_surge, delayed_sway=d_sway, heave_divergence=rms,
            divergence_alarm=alarm, point_heave=heave[:, None] + disp[..., 2],
            point_heave_rate=heave_rate[:, None] + vel_lv[..., 2],
            point_surge=surge[:, None] + disp[..., 0], point_sway=sway[:, None] + disp[..., 1],
            point_delayed_heave=x_del[:, None] + past[:, 3:3 + p],
            point_delayed_heave_rate=v_del[:, None] + past[:, 3 + p:],
            point_vel_n=vel_n[:, None, :] + vel_n_lever, point_lat=lat_p, point_lon=lon_p, point_h=h_p,
            names=self.names)

    def _heave_settled(self, t: Array, a_down: Array, heave: Array) -> Array:
        """Per epoch: the heave filter had run ``settling_time_s`` since its last restart (which it dates)."""
        rt = self.realtime
        if rt is None:
            return np.isfinite(heave)
        if t.size <= SMALL_BLOCK:                          # per epoch on floats
            t_l = t.tolist()
            used = [ti for ti, a in zip(t_l, a_down.tolist()) if math.isfinite(a)]
            t_restart = used[-1] - rt.time_since_restart_s if used else self._t_restart
            prev, self._t_restart, limit = self._t_restart, t_restart, rt.settling_time_s - 1e-6
            return np.array([math.isfinite(x) and (ti - t_restart if ti >= t_restart else ti - prev) >= limit
                             for ti, x in zip(t_l, heave.tolist())], dtype=bool)
        used = t[np.isfinite(a_down)]
        t_restart = float(used[-1]) - rt.time_since_restart_s if used.size else self._t_restart
        since = np.where(t >= t_restart, t - t_restart, t - self._t_restart)
        self._t_restart = t_restart
        return np.isfinite(heave) & (since >= rt.settling_time_s - 1e-6)

    def _adapt(self, axis: str, t: Array, acc: Array, x: Array, v: Array) -> tuple[Array, Array, Array]:
        """Feed the sea estimate of ``axis``; its adaptive estimate where designed, else ``x, v``."""
        auto, dl = self.auto.get(axis), self.delayed[axis]
        if auto is None:
            return x, v, np.zeros(t.size, dtype=bool)
        auto.add_delayed(dl.new_outputs, dl.new_outputs_k0, dl.m)
        return auto.update(t, acc, dl.new_bins, dl.new_bins_k0, x, v)

    def _surge_sway_ne(self, t: Array, a_n: Array, a_e: Array, psi_dot: Array) -> tuple[Array, Array, Array]:
        """North/east displacement per epoch (adaptive where designed) and the settled flag."""
        x_n, x_e, v_n, v_e, settled, turning = self._surge_sway_filters(t.tolist(), a_n.tolist(), a_e.tolist(),
                                                                        psi_dot.tolist())
        if any(turning):                                    # a manoeuvre: measure the sea again
            k = [math.floor(ti / self.delayed["north"].bin_s) for ti, m in zip(t.tolist(), turning) if m]
            for ax in AXES[1:]:
                self.auto[ax].restart(k[0], self.delayed[ax].m)
                self.auto[ax].restart(k[-1], self.delayed[ax].m)
        x_n, _, ok_n = self._adapt("north", t, a_n, np.array(x_n, dtype=float), np.array(v_n, dtype=float))
        x_e, _, ok_e = self._adapt("east", t, a_e, np.array(x_e, dtype=float), np.array(v_e, dtype=float))
        return x_n, x_e, np.array(settled, dtype=bool) & ok_n & ok_e

    def _surge_sway_filters(self, t: list[float], a_n: list[float], a_e: list[float], psi_dot: list[float]) -> NeRun:
        """:class:`SurgeSway` per epoch: ``(x_n, x_e, v_n, v_e, settled, manoeuvring)`` lists (NaN before the first
        epoch and where the time does not increase); a run of increasing epochs in one call."""
        ss, t_prev = self.surge_sway, self._t_prev
        self._t_prev = t[-1] if t else t_prev
        if len(t) >= SURGE_SWAY_RUN and t_prev is not None:
            dt = [b - a for a, b in zip([t_prev, *t], t)]
            if all(d > 0.0 for d in dt):                   # ti > t_prev for each
                return ss.update_ne_run(a_n, a_e, psi_dot, dt)
        x_n, x_e, v_n, v_e, settled, turning = [], [], [], [], [], []
        for ti, a_ni, a_ei, ri in zip(t, a_n, a_e, psi_dot):
            ok = t_prev is not None and ti > t_prev
            row = ss.update_ne(a_ni, a_ei, ri, ti - t_prev) if ok else _NAN4  # type: ignore[operator]
            t_prev = ti
            x_n.append(row[0])
            x_e.append(row[1])
            v_n.append(row[2])
            v_e.append(row[3])
            settled.append(ss.settled)
            turning.append(ss.manoeuvring)
        return x_n, x_e, v_n, v_e, settled, turning


POINT_QUANTITIES = ("heave", "heave_rate", "surge", "sway", "delayed_heave", "delayed_heave_rate",
                    "vn", "ve", "vd", "lat", "lon", "h")


def _point_arrays(mb: MotionBlock) -> tuple[Array, ...]:
    """The (N, P) arrays of ``POINT_QUANTITIES``, in that order."""
    return (mb.point_heave, mb.point_heave_rate, mb.point_surge, mb.point_sway, mb.point_delayed_heave,
            mb.point_delayed_heave_rate, mb.point_vel_n[:, :, 0], mb.point_vel_n[:, :, 1],
            mb.point_vel_n[:, :, 2], mb.point_lat, mb.point_lon, mb.point_h)


def point_columns(mb: MotionBlock) -> dict[str, Array]:
    """Per point ``name`` the (N,) arrays ``POINT_QUANTITIES`` (rad for lat/lon), keyed ``name_quantity``."""
    out: dict[str, Array] = {}
    arrays = _point_arrays(mb)
    for k, name in enumerate(mb.names):
        out.update({f"{name}_{q}": a[:, k] for q, a in zip(POINT_QUANTITIES, arrays)})
    return out


@dataclass(frozen=True)
class MotionLatest:
    """The newest epoch of a :class:`MotionBlock`, as floats (what a snapshot of the solution shows).

    ``points``: per monitoring point name, per :data:`POINT_QUANTITIES` name, its value."""

    surge: float
    sway: float
    surge_sway_settled: bool
    heave_period_s: float
    delayed_t: float
    delayed_heave: float
    delayed_heave_rate: float
    divergence_m: float
    divergence_alarm: bool
    points: dict[str, dict[str, float]]


def latest(mb: MotionBlock | None) -> MotionLatest | None:
    """The block's newest epoch (None for a block without epochs)."""
    if mb is None or mb.surge.size == 0:
        return None
    last = [a[-1].tolist() for a in _point_arrays(mb)]              # per quantity, P floats
    points = {name: {q: float(v[k]) for q, v in zip(POINT_QUANTITIES, last)} for k, name in enumerate(mb.names)}
    return MotionLatest(float(mb.surge[-1]), float(mb.sway[-1]), bool(mb.surge_sway_settled[-1]),
                        float(mb.heave_period[-1]), float(mb.delayed_t[-1]), float(mb.delayed_heave[-1]),
                        float(mb.delayed_heave_rate[-1]), float(mb.heave_divergence[-1]),
                        bool(mb.divergence_alarm[-1]), points)
