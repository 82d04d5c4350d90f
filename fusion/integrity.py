"""Solution integrity: does the accuracy the estimator states hold? From its own consistency.

Problem: a navigation solution is trusted only if it is right *and knows when it is
not*. The sensors' health (:mod:`seapath.service.health`) says whether data arrive; it cannot
see a smoother that accepts fixes while the lever arm is missing, a heading that GNSS
alone has not yet made observable, or a smoother that has stopped producing estimates.
This monitor judges the GNSS smoother from what it measures of itself, over a sliding
window of sensor time (``window_s``, 30 s), and says NOMINAL only when nothing argues
against the stated accuracy:

* **acceptance**: the share of fixes, velocities and headings the smoother accepted
  (its gate is ``gate_sigma`` on the normalised innovation). On clean data it accepts
  all of them; a missing lever arm, a vibrating mount or a multipath antenna make it
  reject many. Below ``min_accepted`` (90 %): DEGRADED.
* **normalised innovations**: the mean NIS per degree of freedom of the accepted
  fixes, velocities and headings against the IMU prediction (with the prediction's
  own sigma). About 0.3-1 when the models hold; a 2 m wrong lever arm shows in the
  velocities (``w x dL``: 5 deg/s of roll on 2 m is 0.17 m/s against 0.03 m/s). Above
  ``max_nis`` (4: innovations twice their stated sigma): DEGRADED.
* **evidence**: the window must hold ``min_dof`` degrees of freedom of accepted fixes and
  velocities before anything is vouched for. A smoother's first warm estimate rests on a
  few seconds of data whose errors are not white (the position error wanders over tens of
  seconds, the waves' accelerations are narrow-band), so its stated covariance is then at
  its least trustworthy, and an empty window argues for nothing: ALIGNING (DEGRADED
  after a restart) until the innovations have been seen.
* **liveness**: fixes arriving and no estimate for ``stale_s``: the smoother is stuck
  (the caller also restarts it, :class:`seapath.service.gnss_aiding.GnssAiding`).
* **restarts**: for ``restart_hold_s`` after the smoother restarted (divergence, an IMU
  gap, a failed update), and after an IMU gap in the MRU core, the solution re-converges.
* **the antenna lever arm** (estimated online by the smoother): a configured one that
  disagrees with the estimate by more than a few sigma is wrong (DEGRADED until the
  configuration is mended, the estimate in the reason); one not configured is DEGRADED
  until the estimate's sigma is small. How far the data moved the estimate from its prior
  (``lever_moved``, early) counts only while the heading is observable.
* **heading observability without a heading sensor**: GNSS position and velocity make
  heading observable only through horizontal acceleration, i.e. a change of the velocity
  vector (a turn, a speed change). Without accepted heading measurements in the window,
  heading is NOMINAL only once the vessel's velocity (the smoother's, at the IMU, averaged
  over 20 s so that waves and the antenna's swing on a mast do not count) has changed by
  ``heading_excitation_mps``
  (2.5 m/s: a 13 deg turn at 11 m/s) since the smoother started, and the smoother's
  heading sigma is below ``heading_sigma_max_rad``. A DP vessel without a heading sensor
  is never NOMINAL on heading: nothing there makes it observable.

Pure: counts in, verdict out; no clock (times are sensor time passed in).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Mapping

from .types import Health

KINDS = (("fixes", "fixes"), ("velocities", "velocities"), ("headings", "headings"))


@dataclass(frozen=True)
class IntegrityConfig:
    window_s: float = 30.0
    min_accepted: float = 0.9              # share of each kind accepted in the window
    min_count: int = 5                     # measurements of a kind in the window before its share counts
    max_nis: float = 4.0                   # mean normalised innovation squared per degree of freedom
    min_dof: int = 20                      # degrees of freedom in the window before the NIS counts
    stale_s: float = 3.0                   # fixes arriving and no estimate for this long: stuck
    restart_hold_s: float = 20.0           # re-convergence after a smoother restart or an IMU gap
    settle_s: float = 10.0                 # the smoother's own convergence, not counted in the window
    heading_excitation_mps: float = 2.5    # velocity change that makes heading observable from GNSS alone
    heading_sigma_max_rad: float = math.radians(1.0)         # as [mru] aligned_heading_sigma_deg
    excitation_window_s: float = 20.0      # the velocity is averaged over this long (waves, the antenna's swing)
    heading_aided_s: float = 10.0          # heading measurements accepted this recently: heading is aided


class IntegrityMonitor:
    """Sliding-window consistency of the smoother (module doc). Feed, then :meth:`evaluate`."""

    def __init__(self, cfg: IntegrityConfig = IntegrityConfig()) -> None:
        self.cfg = cfg
        self._counts: deque[tuple[float, dict[str, float]]] = deque()
        self._window: dict[str, float] = {}   # the counts' change over the window (made per estimate)
        self.t_estimate = -math.inf        # the latest online estimate's epoch
        self._t_start = math.inf           # the first estimate
        self._last: dict[str, float] = {}  # the latest counts (the lever arm's verdict is in them)
        self.t_fix = -math.inf             # the latest and first fixes handed to the smoother
        self.t_first_fix = math.inf
        self._restarts = 0.0
        self._t_restart = -math.inf
        self._restart_why = ""
        self._warm = False
        self._v0: tuple[float, float] | None = None       # mean velocity when the smoother (re)started
        self._vel_window: deque[tuple[float, float, float]] = deque()
        self._excitation = 0.0                             # largest change of it since [m/s]
        self._heading_sigma = math.inf
        self.state, self.reason = Health.ALIGNING, "no smoother estimate yet"
        self.heading_observable = True     # False while heading is found unobservable (no heading sensor)
        self.heading_aided = False         # heading measurements accepted in the last heading_aided_s
        self._headings_accepted = 0.0
        self._t_heading = -math.inf         # the latest estimate that brought an accepted heading

    # ---------------------------------------------------------------- inputs
    def on_fix(self, t: float) -> None:
        """A fix handed to the smoother (its time)."""
        self.t_fix = max(self.t_fix, t)
        self.t_first_fix = min(self.t_first_fix, t)

    def on_estimate(self, t: float, counts: Mapping[str, float] | None, warm: bool,
                    heading_sigma_rad: float = math.nan, vel_n: tuple[float, float] | None = None) -> None:
        """An online smoother estimate for epoch ``t`` with the smoother's cumulative counts and its
        horizontal velocity of the IMU [m/s] (for the heading excitation)."""
        self.t_estimate = max(self.t_estimate, t)
        if vel_n is not None:
            self._excite(t, float(vel_n[0]), float(vel_n[1]))
        self._warm = warm
        if math.isfinite(heading_sigma_rad):
            self._heading_sigma = heading_sigma_rad
        if counts is None:
            return
        accepted = float(counts.get("headings", 0.0)) - float(counts.get("headings_rejected", 0.0))
        if accepted != self._headings_accepted:          # (a new smoother starts its counts again)
            if accepted > self._headings_accepted:
                self._t_heading = t
            self._headings_accepted = accepted
        restarts = float(counts.get("restarts", 0.0))
        if restarts > self._restarts:
            self.restarted(t, str(counts.get("last_restart", "the smoother restarted")))
            self._restarts = restarts
        self._last = dict(counts)
        if not math.isfinite(self._t_start):
            self._t_start = t
        if not warm or t - max(self._t_start, self._t_restart) < self.cfg.settle_s:
            return          # the smoother's own convergence: its first rejections say nothing of the data
        self._counts.append((t, dict(counts)))
        while self._counts and t - self._counts[0][0] > self.cfg.window_s:
            self._counts.popleft()
        (_, a), (_, b) = self._counts[0], self._counts[-1]
        self._window = {k: float(v) - float(a.get(k, 0.0)) for k, v in b.items() if isinstance(v, (int, float))} \
            if len(self._counts) >= 2 else {}

    def _excite(self, t: float, v_north: float, v_east: float) -> None:
        """How much the vessel's mean velocity has changed since the smoother started.

        The mean over ``excitation_window_s`` (20 s) of the IMU's velocity: the waves' orbital
        motion and, above all, the antenna's swing on its lever arm (3.5 m/s at 5 deg/s of roll on
        40 m) average out; a turn or a speed change does not. The GNSS velocity itself would make
        a DP vessel on a tall mast look "excited" and its heading observable.
        """
        if not (math.isfinite(v_north) and math.isfinite(v_east)):
            return
        w = self._vel_window
        w.append((t, v_north, v_east))
        while w and t - w[0][0] > self.cfg.excitation_window_s:
            w.popleft()
        if t - w[0][0] < 0.75 * self.cfg.excitation_window_s:
            return
        mean = (sum(x[1] for x in w) / len(w), sum(x[2] for x in w) / len(w))
        if self._v0 is None:
            self._v0 = mean
        else:
            self._excitation = max(self._excitation, math.hypot(mean[0] - self._v0[0], mean[1] - self._v0[1]))

    def restarted(self, t: float, why: str, new_smoother: bool = False) -> None:
        """The smoother (or the MRU core after an IMU gap) starts again at ``t``: re-converging.
        ``new_smoother``: a new instance, whose counts start again from zero."""
        if new_smoother:
            self._restarts = self._headings_accepted = 0.0
        self._t_restart = t
        self._restart_why = why
        self._counts.clear()
        self._window = {}
        self._v0, self._excitation = None, 0.0
        self._vel_window.clear()
        self._heading_sigma = math.inf

    # ---------------------------------------------------------------- verdict
    def evaluate(self, t: float) -> tuple[Health, str]:
        """(state, reason) at sensor time ``t``: ALIGNING before the first warm estimate, else
        NOMINAL or DEGRADED with the first reason found."""
        self.heading_aided = t - self._t_heading < self.cfg.heading_aided_s
        self.heading_observable = self.heading_aided or self._excitation >= self.cfg.heading_excitation_mps
        state, reason = self._classify(t)
        self.state, self.reason = state, reason
        return state, reason

    def _classify(self, t: float) -> tuple[Health, str]:
        c = self.cfg
        if not math.isfinite(self.t_estimate):
            if t - self.t_first_fix > c.stale_s:
                return Health.DEGRADED, f"fixes for {t - self.t_first_fix:.1f} s and no smoother estimate"
            return Health.ALIGNING, "no smoother estimate yet"
        if self.t_fix - self.t_estimate > c.stale_s and t - self.t_fix < c.stale_s:
            return Health.DEGRADED, f"no smoother estimate for {self.t_fix - self.t_estimate:.1f} s while fixes arrive"
        if not self._warm:
            return (Health.ALIGNING, "smoother warming up") if not math.isfinite(self._t_restart) else (
                Health.DEGRADED, f"smoother warming up after: {self._restart_why}")
        if t - self._t_restart < c.restart_hold_s:
            return Health.DEGRADED, f"re-converging ({t - self._t_restart:.0f} of {c.restart_hold_s:.0f} s) after: " \
                             f"{self._restart_why}"
        last = self._last
        # the move test (lever_moved) holds only with the heading observable; without, the heading's
        # own verdict below speaks for the solution
        if last.get("lever_disagrees", 0.0) or (last.get("lever_moved", 0.0) and self.heading_observable):
            return Health.DEGRADED, f"the configured antenna lever arm disagrees with the data: estimated " \
                             f"({last['lever_x']:.2f}, {last['lever_y']:.2f}, {last['lever_z']:.2f}) m " \
                             f"+- {last['lever_sigma']:.2f} m"
        if not last.get("lever_known", 1.0):
            return Health.DEGRADED, f"antenna lever arm not configured: being estimated (1-sigma " \
                             f"{last.get('lever_sigma', math.inf):.2f} m)"
        d = self._window
        seen = d.get("dof_fixes", 0.0) + d.get("dof_velocities", 0.0)
        if seen < c.min_dof:
            why = f"checking the smoother's consistency ({seen:.0f} of {c.min_dof} degrees of freedom)"
            return (Health.ALIGNING, why) if not math.isfinite(self._t_restart) else (Health.DEGRADED, why)
        for kind, label in KINDS:
            n, rej = d.get(kind, 0.0), d.get(f"{kind}_rejected", 0.0)
            if n >= c.min_count and (n - rej) < c.min_accepted * n:
                return Health.DEGRADED, f"{rej:.0f} of {n:.0f} GNSS {label} rejected in {c.window_s:.0f} s"
        for kind, label in KINDS:
            dof, nis = d.get(f"dof_{kind}", 0.0), d.get(f"nis_{kind}", 0.0)
            if dof >= c.min_dof and nis > c.max_nis * dof:
                return Health.DEGRADED, f"GNSS {label} inconsistent with the IMU (mean NIS {nis / dof:.1f} per " \
                                 f"degree of freedom in {c.window_s:.0f} s)"
        if not self.heading_aided:
            if not self.heading_observable:
                return Health.DEGRADED, f"heading not observable without a heading sensor until the ship turns or " \
                                 f"changes speed (velocity change {self._excitation:.1f} of " \
                                 f"{c.heading_excitation_mps:.1f} m/s)"
            if not self._heading_sigma < c.heading_sigma_max_rad:
                return Health.DEGRADED, f"GNSS-only heading sigma {math.degrees(self._heading_sigma):.2f} deg"
        return Health.NOMINAL, "consistent"
