"""The processing chain shared by ``seapath run`` and ``seapath replay``.

Problem: IMU samples arrive in blocks (a serial read, a simulator block, a chunk
of a file) and aiding measurements (GNSS, heading, speed log) arrive as typed
records with their own time stamps. Both must meet the MRU core in time order so
that the live daemon and a replay give the same answer. The processor splits
each IMU block at the aiding epochs, applies each record after the first IMU
sample at or after its time, and keeps records newer than the block for the next
call.

A record is applied at the next :meth:`Processor.settle` after that sample: the
one at the start of the next segment, or, in the daemon, the one after the
sample's telegrams, so that no record's work (nor the NMEA decoding, nor the
smoother hand-over) sits between a sample and its telegram. Its message to the
smoother is put back in time order among the IMU increments already queued
(``GnssAiding._post_at``), so the smoother sees the same sequence as if the
record had come before that sample.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from typing import Any, Iterable

import numpy as np
from numpy.typing import NDArray

from seapath import config as config_mod
from seapath.fusion import MG
from seapath.fusion.heave import RealtimeHeave
from seapath.fusion.lever import MotionBlock, MotionLatest, MotionPoints, NavSegment, latest
from seapath.fusion.mru import Mru
from seapath.fusion.navigator import QUALITY_DR, QUALITY_NONE, PositionTracker
from seapath.fusion.plausible import bad_times, held_increments, imu_problems, record_problem
from seapath.fusion.rotation import quat_to_dcm_point
from seapath.fusion.types import CourseOverGround, GnssFix, GnssVelocity, Heading, Health, SpeedLog, Status, UtcTime
from seapath.service.gnss_aiding import GnssAiding, make_link

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
AIDING = ("gnss", "heading", "speedlog", "magnetometer")


@dataclass
class ImuArrays:
    """A block of raw IMU samples in the sensor frame (see :class:`seapath.fusion.types.ImuSample`)."""

    t: Array
    dtheta: Array
    dv: Array
    temperature: Array | None = None
    mag: Array | None = None

    def slice(self, i0: int, i1: int) -> "ImuArrays":
        cut = (lambda a: None if a is None else a[i0:i1])
        return ImuArrays(self.t[i0:i1], self.dtheta[i0:i1], self.dv[i0:i1], cut(self.temperature), cut(self.mag))

    def take(self, keep: Array) -> "ImuArrays":
        """The samples where ``keep`` (a boolean mask) is true."""
        cut = (lambda a: None if a is None else a[keep])
        return ImuArrays(self.t[keep], self.dtheta[keep], self.dv[keep], cut(self.temperature), cut(self.mag))


@dataclass
class SolutionBlock:
    """Solution at every IMU epoch of a block (arrays of length N)."""

    t: Array
    lat: Array
    lon: Array
    h: Array
    vel_n: Array
    roll: Array
    pitch: Array
    heading: Array
    heave: Array
    heave_rate: Array
    rate_b: Array
    sigma_att: Array          # (N, 3) 1-sigma of the attitude error about N, E, D [rad]
    sigma_h: Array
    quality: Array            # GGA quality
    status: list[Status]
    motion: MotionBlock | None = None   # surge/sway, delayed heave, CG and monitoring points
    health: list[str] | None = None     # the solution's health state per epoch (set by the daemon, replay)

    @staticmethod
    def concat(blocks: list["SolutionBlock"]) -> "SolutionBlock":
        names = [f for f in SolutionBlock.__dataclass_fields__ if f not in ("status", "motion", "health")]
        parts = {n: np.concatenate([getattr(b, n) for b in blocks]) for n in names}
        motion = [b.motion for b in blocks if b.motion is not None]
        health = None if any(b.health is None for b in blocks) else [h for b in blocks for h in b.health]
        return SolutionBlock(status=[s for b in blocks for s in b.status], **parts, health=health,
                             motion=MotionBlock.concat(motion) if len(motion) == len(blocks) else None)


@dataclass
class Snapshot:
    """The newest solution epoch, as telegrams and the status line need it."""

    t: float = math.nan
    lat: float = math.nan
    lon: float = math.nan
    h: float = math.nan
    vel_n: tuple = (math.nan, math.nan, math.nan)
    roll: float = math.nan
    pitch: float = math.nan
    heading: float = math.nan
    heave: float = math.nan
    heave_rate: float = math.nan
    rate_b: tuple = (math.nan, math.nan, math.nan)
    sigma_att: tuple = (math.nan, math.nan, math.nan)
    sigma_h: float = math.nan
    quality: int = 0
    status: Status = Status.LEVELLING
    heading_aided: bool = False
    heading_known: bool = False
    heave_settled: bool = False
    geoid_sep_m: float = math.nan
    nsat: int = -1
    hdop: float = math.nan
    utc: float = math.nan
    counters: dict = field(default_factory=dict)
    surge: float = math.nan
    sway: float = math.nan
    surge_sway_settled: bool = False
    heave_period_s: float = math.nan
    delayed_t: float = math.nan           # epoch of the delayed values (t - delay)
    delayed_heave: float = math.nan
    delayed_heave_rate: float = math.nan
    heave_divergence_m: float = math.nan
    heave_divergence_alarm: bool = False
    points: dict = field(default_factory=dict)   # name -> {"heave": ..., "lat": ...} (fusion.lever.MotionLatest)
    health: Health = Health.NOMINAL       # solution health (seapath.service.health; the daemon sets it)
    imu_health: Health = Health.NOMINAL   # the IMU's health: DEGRADED reduces the attitude flags
    integrity: Health = Health.NOMINAL    # the estimator's own consistency (fusion.integrity): NOMINAL or DEGRADED
    integrity_reason: str = ""
    heading_observable: bool = True       # False while the integrity monitor finds heading unobservable
    lever_arm_m: tuple = (math.nan, math.nan, math.nan)   # the smoother's estimate of the IMU-to-antenna lever arm
    lever_arm_sigma_m: float = math.nan                    # its largest 1-sigma per axis

    def show_motion(self, m: MotionLatest | None) -> None:
        """Surge/sway, delayed heave, the divergence alarm and the points of a block's newest epoch."""
        if m is None:
            return
        self.surge, self.sway, self.surge_sway_settled = m.surge, m.sway, m.surge_sway_settled
        self.heave_period_s, self.delayed_t = m.heave_period_s, m.delayed_t
        self.delayed_heave, self.delayed_heave_rate = m.delayed_heave, m.delayed_heave_rate
        self.heave_divergence_m, self.heave_divergence_alarm = m.divergence_m, m.divergence_alarm
        self.points = m.points


@dataclass
class MotionInputs:
    """What :class:`MotionChain` needs of one segment beyond its :class:`SolutionBlock` columns."""

    n: int                    # epochs in the segment (consecutive rows of the block)
    a_down: Array             # (n,) vertical kinematic acceleration [m/s^2, + down]
    f_n: Array                # (n, 3) specific force in n [m/s^2]


class MotionChain:
    """Downstream of the MRU and navigator: heave at the IMU, then :class:`MotionPoints`.

    Per segment :meth:`heave_at_imu` (the complementary filter, then the adaptive
    estimate once designed) and then :meth:`rest` (surge/sway, delayed heave,
    monitoring points). Nothing here feeds back into the MRU, the navigator or the
    smoother, so the chain may run behind them, in this process or another one
    (``seapath.service.pipeline``), with the same bits as long as it sees the same segments.
    """

    def __init__(self, cfg: config_mod.Config) -> None:
        self.heave = RealtimeHeave(period_s=cfg.heave.period_s, damping=cfg.heave.damping, auto=cfg.heave.auto)
        self.motion = MotionPoints(config_mod.motion_config(cfg), self.heave)
        self._t_heave: float | None = None

    def heave_at_imu(self, t: Array, a_down: Array) -> tuple[Array, Array]:
        """Heave and heave rate (N,) at the IMU for a segment (what the telegrams need)."""
        heave, heave_rate = self._realtime(t, a_down)
        heave, heave_rate, _ = self.motion.update_heave(t, a_down, heave, heave_rate)
        return heave, heave_rate

    def rest(self, seg: NavSegment) -> MotionBlock:
        """The rest of the segment given to :meth:`heave_at_imu` just before."""
        return self.motion.update_rest(seg)

    def complete(self, block: SolutionBlock, segments: list[MotionInputs]) -> None:
        """Fill ``heave``, ``heave_rate`` and ``motion`` of a block made of ``segments`` (in order)."""
        motions, i0 = [], 0
        for seg in segments:
            i1 = i0 + seg.n
            t = block.t[i0:i1]
            block.heave[i0:i1], block.heave_rate[i0:i1] = self.heave_at_imu(t, seg.a_down)
            motions.append(self.rest(NavSegment(t, block.roll[i0:i1], block.pitch[i0:i1], block.heading[i0:i1],
                                                block.rate_b[i0:i1], seg.f_n, block.lat[i0:i1], block.lon[i0:i1],
                                                block.h[i0:i1], block.vel_n[i0:i1])))
            i0 = i1
        if i0 != block.t.size:
            raise ValueError(f"MotionChain.complete: segments of {i0} epochs for a block of {block.t.size}")
        block.motion = motions[0] if len(motions) == 1 else MotionBlock.concat(motions)

    def _realtime(self, t: Array, a_down: Array) -> tuple[Array, Array]:
        if t.size == 1:                                   # the daemon's one sample: no arrays to fill
            ti, a = float(t[0]), float(a_down[0])
            h = r = math.nan
            if self._t_heave is not None and math.isfinite(a):
                h, r = self.heave.update(a, ti - self._t_heave)
            self._t_heave = ti
            return np.array([h]), np.array([r])
        out_h = np.full(t.size, math.nan)
        out_r = np.full(t.size, math.nan)
        upd = self.heave.update
        for i, (ti, a) in enumerate(zip(t.tolist(), a_down.tolist())):
            if self._t_heave is not None and math.isfinite(a):
                out_h[i], out_r[i] = upd(a, ti - self._t_heave)
            self._t_heave = ti
        return out_h, out_r


@dataclass(frozen=True)
class RunOptions:
    """How a caller steps the :class:`Processor`; the defaults are a replay's.

    * ``defer_motion`` (the daemon): a segment's surge/sway, delayed heave and monitoring
      points are completed by :meth:`Processor.finish` after its telegrams, not in
      :meth:`Processor.push` (the same numbers, ``tests/test_fast_paths.py``);
    * ``smoother_wait_s``: how long :meth:`Processor.settle` waits for the smoother's answer;
    * ``smoother_interrupt``: a ``threading.Event`` (new IMU data) that ends that wait early;
    * ``journal``: note where each answer is applied (a live run's recording carries it);
    * ``script``: apply the answers where such a journal says (the replay of a recording).
    """

    defer_motion: bool = False
    smoother_wait_s: float = 0.02
    smoother_interrupt: Any = None
    journal: bool = False
    script: dict[int, list[tuple[int, int]]] | None = None


class Processor:
    """MRU core + heave + position tracker, fed in time order (see module doc)."""

    def __init__(self, cfg: config_mod.Config, calibration: Any = None,
                 aiding: Iterable[str] | None = None, smoother: str = "inline", export_motion: bool = False,
                 run: RunOptions = RunOptions()) -> None:
        """``run``: how the caller steps it (:class:`RunOptions`; the defaults are a replay's).
        ``export_motion``: leave the downstream chain (:class:`MotionChain`) to the caller.
        Blocks then leave :meth:`push` with ``heave``/``heave_rate`` NaN and ``motion`` None;
        :meth:`take_motion_inputs` gives, per segment, what the chain needs beyond the block's
        columns (``seapath.service.pipeline`` runs it in a second process), and none is built here
        (0.1 s of filter design). Nothing in the chain feeds back, so the MRU, navigator and
        smoother are unchanged."""
        self.cfg = cfg
        self.aiding = frozenset(AIDING if aiding is None else aiding)
        unknown = self.aiding - set(AIDING)
        if unknown:
            raise ValueError(f"unknown aiding {', '.join(sorted(unknown))}; expected some of {', '.join(AIDING)}")
        mcfg = config_mod.mru_config(cfg, calibration)
        mcfg = replace(mcfg, use_heading=mcfg.use_heading and "heading" in self.aiding,
                       use_speedlog=mcfg.use_speedlog and "speedlog" in self.aiding,
                       use_magnetometer=mcfg.use_magnetometer and "magnetometer" in self.aiding)
        self.mru = Mru(mcfg)
        # the downstream chain, built now (the daemon's first sample must not wait for it) unless exported
        self._chain: MotionChain | None = None if export_motion else MotionChain(cfg)
        self.nav = PositionTracker(tuple(cfg.vessel.lever_arm_imu_to_antenna_m), cfg.aiding.gnss_timeout_s,
                                   cfg.aiding.dead_reckoning_limit_s)
        self.nav.geoid_sep_m = cfg.aiding.geoid_separation_m
        self._accel_bias_sigma = cfg.imu.accel_residual_bias_mg * MG    # [m/s^2], dead reckoning's sigma
        self._pending: list[tuple[float, int, Any]] = []
        self._after: list[Any] = []        # records due after the last sample run: applied by settle()
        self._t_last = -math.inf           # the last IMU sample run
        self._seq = 0
        self.utc_offset = math.nan
        self.snapshot = Snapshot()
        self.counters = {"events": 0, "events_unused": 0, "events_late": 0, "utc_jumps": 0}
        self._t_imu_last = math.nan          # the last plausible IMU sample's time
        self._last_good_increments: tuple[Array, Array] | None = None
        self._handlers = {GnssFix: self._on_fix, GnssVelocity: self._on_velocity,
                          CourseOverGround: self._on_course, Heading: self._on_heading,
                          SpeedLog: self._on_speedlog, UtcTime: self._on_utc}
        self._aiding_of = {GnssFix: "gnss", GnssVelocity: "gnss", CourseOverGround: "gnss",
                           Heading: "heading", SpeedLog: "speedlog"}
        self._last_rate_b: Array | None = None
        self._gaps_seen, self._t_gap = 0, -math.inf      # the MRU core's IMU gaps (_integrity)
        self._lever_from: Any = None                     # the estimate the snapshot's lever arm came from
        self.defer_motion = run.defer_motion
        self._unfinished: tuple[SolutionBlock, NavSegment] | None = None
        self._to_smoother_imu: tuple[Array, Any] | None = None   # the last segment's increments, not yet handed over
        self._exported: list[MotionInputs] | None = [] if export_motion else None   # the chain runs elsewhere
        self.gnss: GnssAiding | None = None
        if "gnss" in self.aiding and cfg.smoother.enabled and smoother != "off":
            link = make_link(GnssAiding.config(cfg), smoother, config_mod.smoother_cpus(cfg), run.smoother_interrupt)
            self.gnss = GnssAiding(link, self.mru, self.nav, run.smoother_wait_s, run.journal, run.script)

    # ---------------------------------------------------------------- public
    def push(self, imu: ImuArrays, events: Iterable[Any] = ()) -> SolutionBlock:
        """Process a block of IMU samples and the aiding records (anything with a ``t``).

        Samples and records that no sensor can give (:mod:`seapath.fusion.plausible`) are
        counted per reason; records and samples with impossible times are dropped, a sample
        with impossible increments holds the last good ones (:meth:`_plausible`).
        """
        imu = self._plausible(imu)
        self.add_events(events)
        blocks: list[SolutionBlock] = []
        i0, n = 0, imu.t.size
        while self._pending and n and self._pending[0][0] <= imu.t[-1]:
            t_ev, _, ev = self._pending.pop(0)
            i1 = min(n, int(np.searchsorted(imu.t, t_ev, side="left")) + 1)    # through the first sample >= t_ev
            if i1 > i0:
                blocks.append(self._run_imu(imu.slice(i0, i1)))
                i0 = i1
            self._after.append(ev)
        if i0 < n:
            blocks.append(self._run_imu(imu.slice(i0, n)))
        if not blocks:
            return self._run_imu(imu)
        if len(blocks) == 1:
            return blocks[0]
        self.finish()
        return SolutionBlock.concat(blocks)

    def _plausible(self, imu: ImuArrays) -> ImuArrays:
        """A sample with an impossible time is dropped; one with impossible increments keeps its
        time and takes the last good sample's increments (a hold: the rotation of its interval
        is not lost, as it would be if the sample were dropped)."""
        bad = imu_problems(imu.t, imu.dtheta, imu.dv, self._t_imu_last)
        if bad.any():
            self._reject("imu_implausible", int(bad.sum()), f"IMU sample at t={float(imu.t[bad][0])!r}: time or "
                         f"increments beyond what an IMU can give (dtheta {imu.dtheta[bad][0]}, dv {imu.dv[bad][0]})")
            t_ok = ~bad_times(imu.t)
            imu = imu.take(t_ok)
            dth, dv, keep = held_increments(bad[t_ok], imu.dtheta, imu.dv, self._last_good_increments)
            imu = ImuArrays(imu.t, dth, dv, imu.temperature, imu.mag).take(keep)
        if imu.t.size:
            self._t_imu_last = float(imu.t[-1])
            self._last_good_increments = (imu.dtheta[-1].copy(), imu.dv[-1].copy())
        return imu

    def _reject(self, key: str, n: int, what: str) -> None:
        """Count a rejection; log the first ones of each kind and then every 1000th."""
        before = self.counters.get(key, 0)
        self.counters[key] = before + n
        if before < 5 or before // 1000 != (before + n) // 1000:
            log.warning("%s rejected (%s: %d so far)", what, key, before + n)

    _KINDS = {GnssFix: "fix", GnssVelocity: "velocity", CourseOverGround: "course", Heading: "heading",
              SpeedLog: "speedlog", UtcTime: "utc"}

    def add_events(self, events: Iterable[Any]) -> None:
        """Records (anything with a ``t``) that came without IMU samples, e.g. decoded after
        the telegrams: applied after the first sample at or after their time (module doc),
        those already passed by the next :meth:`settle`. Implausible records are counted
        (``implausible_<kind>_<reason>``) and dropped."""
        for ev in events:
            why = record_problem(ev)
            if why is not None:
                kind = self._KINDS.get(type(ev), type(ev).__name__)
                self._reject(f"implausible_{kind}_{why}", 1, f"{kind} record at t={ev.t!r} ({why}: {ev})")
                continue
            self._pending.append((float(ev.t), self._seq, ev))
            self._seq += 1
        self._pending.sort(key=lambda x: (x[0], x[1]))

    @property
    def chain(self) -> MotionChain:
        """Heave and the points downstream (built on first use when exported)."""
        if self._chain is None:
            self._chain = MotionChain(self.cfg)
        return self._chain

    @property
    def heave(self) -> RealtimeHeave:
        return self.chain.heave

    @property
    def motion(self) -> MotionPoints:
        return self.chain.motion

    def take_motion_inputs(self) -> list[MotionInputs]:
        """The segments processed since the last call, in order (``export_motion``)."""
        if self._exported is None:
            return []
        out, self._exported = self._exported, []
        return out

    def finish(self) -> None:
        """Complete the last segment: its increments to the smoother, the MRU's filter step
        if one fell due at its last sample, surge/sway, delayed heave, monitoring points.

        With :attr:`defer_motion` (the daemon) a segment's block leaves :meth:`push`
        with what the telegrams need (attitude, heave at the IMU, position) and
        ``motion`` still None; the daemon calls this after writing the telegrams.
        The numbers do not depend on when it runs: the next segment, a record or
        the end of a replay complete it first.
        """
        self._hand_imu_to_smoother()        # before the filter step: the smoother reads the MRU as the segment left it
        self.mru.finish_step()
        if self._unfinished is None:
            return
        block, seg = self._unfinished
        self._unfinished = None
        block.motion = self.chain.rest(seg)
        self.snapshot.show_motion(latest(block.motion))

    def _hand_imu_to_smoother(self) -> None:
        if self._to_smoother_imu is not None:
            assert self.gnss is not None
            t, mb = self._to_smoother_imu
            self._to_smoother_imu = None
            self.gnss.on_imu(t, mb)

    def settle(self, late: bool = True) -> None:
        """Apply the smoother's answer to the last IMU segment (the daemon calls it after writing
        that segment's telegrams; otherwise it happens before the next segment or record).

        ``late``: also an answer that missed its wait and has come since. Inside
        :meth:`push` the daemon's (:attr:`defer_motion`) leave that to its own settle
        after the telegrams: applied there, it would sit between a sample and its telegram.
        """
        self.finish()
        while self._pending and self._pending[0][0] <= self._t_last:
            self._after.append(self._pending.pop(0)[2])
        records, self._after = self._after, []
        if self.gnss is not None:
            for ev in records:
                self._to_smoother(ev)
            self.gnss.settle(late=late)       # sends the batch with them, applies the answers due
        for ev in records:
            self._apply(ev, smoother=False)

    def close(self) -> None:
        """Stop the smoother worker (if any); log its statistics."""
        self.settle()
        if self.gnss is not None:
            log.info("smoother: %s", {k: round(v, 3) for k, v in self.gnss.stats().items()})
            self.gnss.close()

    def flush_events(self) -> None:
        """Apply the records still held back (end of a replay)."""
        self.settle()
        while self._pending:
            self._apply(self._pending.pop(0)[2])

    # ---------------------------------------------------------------- events
    def _used(self, ev: Any) -> bool:
        kind = self._aiding_of.get(type(ev))
        return type(ev) in self._handlers and (kind is None or kind in self.aiding)

    def _to_smoother(self, ev: Any) -> None:
        """The smoother's part of a record (before the answers due are applied, as its effects here)."""
        assert self.gnss is not None
        if not self._used(ev):
            return
        if isinstance(ev, GnssFix):
            self.gnss.on_fix(ev)
        elif isinstance(ev, GnssVelocity):
            self.gnss.on_velocity(ev)
        elif isinstance(ev, CourseOverGround):
            self.gnss.on_course(ev)
        elif isinstance(ev, Heading) and not ev.source.startswith(("HE", "HC", "HN")):   # GNSS heading only
            self.gnss.on_heading(ev)

    def _apply(self, ev: Any, smoother: bool = True) -> None:
        """A record's effects on the MRU and the position tracker (and, with ``smoother``, its part there)."""
        self.counters["events"] += 1
        if not self._used(ev):
            self.counters["events_unused"] += 1
            return
        if smoother and self.gnss is not None:
            self._to_smoother(ev)
        self._handlers[type(ev)](ev)

    def _C_nb(self) -> Array | None:
        if not self.mru.levelled:
            return None
        return quat_to_dcm_point(self.mru.q)

    def _on_fix(self, fix: GnssFix) -> None:
        self.nav.add_fix(fix, self._C_nb())
        self.mru.set_position(fix.lat, fix.h)

    def _on_velocity(self, v: GnssVelocity) -> None:
        self.nav.add_velocity(v, self._C_nb(), self._last_rate_b)
        self.mru.set_velocity(tuple(self.nav.vel_n))

    def _on_course(self, c: CourseOverGround) -> None:
        self.nav.add_course(c)
        self.mru.add_course(c)
        if self.nav.vel_known:
            self.mru.set_velocity(tuple(self.nav.vel_n))

    def _on_heading(self, h: Heading) -> None:
        self.mru.add_heading(h)

    def _on_speedlog(self, s: SpeedLog) -> None:
        self.mru.add_speedlog(s)
        self.nav.add_speedlog(s)

    def _on_utc(self, u: UtcTime) -> None:
        off = u.utc - u.t
        if math.isfinite(self.utc_offset) and abs(off - self.utc_offset) > 0.5:
            self.counters["utc_jumps"] += 1
        self.utc_offset = off

    # ---------------------------------------------------------------- IMU
    MAX_BLOCK_S = 0.25      # feedback and position anchoring at least this often, whatever the input chunking

    def _run_imu(self, imu: ImuArrays) -> SolutionBlock:
        """Process a segment without aiding records, in pieces of at most ``MAX_BLOCK_S``."""
        n = imu.t.size
        if n < 2 or imu.t[-1] - imu.t[0] <= self.MAX_BLOCK_S:
            return self._run_segment(imu)
        # at t[0] + k MAX_BLOCK_S (as np.arange makes them), grid points in a time gap skipped:
        # a jump of 1e9 s in the block costs one cut, not 4e9
        start, step, t = float(imu.t[0]) + self.MAX_BLOCK_S, self.MAX_BLOCK_S, imu.t
        edges, i = [], 0
        while (g := start + i * step) < t[-1]:
            e = int(np.searchsorted(t, g, side="right"))
            edges.append(e)
            i = max(i + 1, int((float(t[e]) - start) // step)) if e < n else i + 1
        cuts = [0, *sorted(set(e for e in edges if 0 < e < n)), n]
        blocks = [self._run_segment(imu.slice(a, b)) for a, b in zip(cuts[:-1], cuts[1:])]
        self.finish()
        return SolutionBlock.concat(blocks)

    def _run_segment(self, imu: ImuArrays) -> SolutionBlock:
        self.settle(late=not self.defer_motion)
        mag = imu.mag if "magnetometer" in self.aiding else None
        mb = self.mru.add_imu_block(imu.t, imu.dtheta, imu.dv, imu.temperature, mag)
        if self.gnss is not None:
            # the smoother's copy of the increments: after the telegrams in the daemon (finish())
            self._to_smoother_imu = (imu.t, mb)
            if not self.defer_motion:
                self._hand_imu_to_smoother()
        if imu.t.size:
            self._t_last = float(imu.t[-1])
        self.nav.add_acceleration(imu.t, mb.f_n, mb.a_down)
        sig_now = self.mru.kf.sigma_attitude
        coasting = not self.nav.gnss_ok(float(imu.t[-1]))
        if coasting:
            # dead reckoning: its position error grows with the acceleration error, bias and tilt
            self.nav.dr_accel_sigma = math.hypot(self._accel_bias_sigma, self.mru.gravity * float(max(sig_now[0:2])))
        nb = self.nav.propagate(imu.t, self.mru.euler()[2] if self.mru.levelled else math.nan)
        if coasting and nb.quality.size and nb.quality[-1] == QUALITY_DR:
            self.mru.set_velocity(tuple(self.nav.vel_n))
        n = imu.t.size
        if self._exported is None:
            heave, heave_rate = self.chain.heave_at_imu(imu.t, mb.a_down)
        else:
            heave, heave_rate = np.full(n, math.nan), np.full(n, math.nan)
            self._exported.append(MotionInputs(n, mb.a_down, mb.f_n))
        sig = sig_now[None, :] if n == 1 else np.tile(sig_now, (n, 1))
        status = [Status.LEVELLING if not math.isfinite(r) else s for r, s in zip(mb.roll.tolist(), mb.status)]
        if n:
            self._last_rate_b = mb.rate_b[-1]
        block = SolutionBlock(t=imu.t, lat=nb.lat, lon=nb.lon, h=nb.h, vel_n=nb.vel_n, roll=mb.roll,
                              pitch=mb.pitch, heading=mb.heading, heave=heave, heave_rate=heave_rate,
                              rate_b=mb.rate_b, sigma_att=sig, sigma_h=nb.sigma_h, quality=nb.quality,
                              status=status)
        self._snap(block)
        if self._exported is not None:
            return block
        self._unfinished = (block, NavSegment(imu.t, mb.roll, mb.pitch, mb.heading, mb.rate_b, mb.f_n, nb.lat, nb.lon,
                                              nb.h, nb.vel_n))
        if not self.defer_motion:
            self.finish()
        return block

    def _snap(self, b: SolutionBlock) -> None:
        if b.t.size == 0:
            return
        s = self.snapshot
        s.t, s.lat, s.lon, s.h = float(b.t[-1]), float(b.lat[-1]), float(b.lon[-1]), float(b.h[-1])
        s.vel_n = tuple(b.vel_n[-1])
        s.roll, s.pitch, s.heading = float(b.roll[-1]), float(b.pitch[-1]), float(b.heading[-1])
        s.heave, s.heave_rate = float(b.heave[-1]), float(b.heave_rate[-1])
        s.rate_b, s.sigma_att = tuple(b.rate_b[-1]), tuple(b.sigma_att[-1])
        if b.status[-1] != s.status:
            self._log_transition(s.status, b.status[-1], float(b.t[-1]))
        s.sigma_h, s.quality, s.status = float(b.sigma_h[-1]), int(b.quality[-1]), b.status[-1]
        s.heading_known = self.mru.heading_known
        s.heading_aided = self.mru.heading_known and self.mru._heading_aided()
        s.heave_settled = self._chain is not None and bool(getattr(self._chain.heave, "settled", False))
        s.geoid_sep_m = self.nav.geoid_sep_m
        s.nsat, s.hdop = self.nav.nsat, self.nav.hdop
        s.utc = s.t + self.utc_offset
        s.counters = {**self.counters, **self.mru.counters}
        s.integrity, s.integrity_reason = self._integrity(s.t)
        s.heading_observable = self.gnss is None or self.gnss.integrity.heading_observable
        last = self.gnss.last if self.gnss is not None else None
        if last is not None and last is not self._lever_from and last.lever_b is not None:
            self._lever_from = last                       # a new estimate (2 a second, not every sample)
            s.lever_arm_m = tuple(float(x) for x in last.lever_b)
            s.lever_arm_sigma_m = float(np.max(last.lever_sigma_m)) if last.lever_sigma_m is not None else math.nan

    IMU_GAP_HOLD_S = 20.0     # not NOMINAL this long after the MRU core skipped an IMU gap (attitude unknown)

    def _integrity(self, t: float) -> tuple[Health, str]:
        """The estimator's own verdict (fusion.integrity) at ``t``; an IMU gap holds it DEGRADED."""
        gaps = self.mru.counters.get("time_gaps", 0)
        if gaps > self._gaps_seen:
            self._gaps_seen, self._t_gap = gaps, t
            if self.gnss is not None:
                self.gnss.integrity.restarted(t, "IMU gap")
        if self.gnss is not None:
            return self.gnss.integrity.evaluate(t)
        if t - self._t_gap < self.IMU_GAP_HOLD_S:
            return Health.DEGRADED, f"re-converging after an IMU gap at t={self._t_gap:.1f} s"
        return Health.NOMINAL, ""


    def _log_transition(self, old: str, new: str, t: float) -> None:
        took = self.mru.alignment_time_s if new == Status.NOMINAL else None
        sig = np.degrees(np.sqrt(np.diag(self.mru.attitude_covariance())))
        log.info("attitude %s -> %s at t=%.2f s%s (1-sigma roll/pitch/heading %.3f/%.3f/%.3f deg)", old, new, t,
                 f"; alignment took {took:.1f} s" if took is not None else "", *sig)


def psxn20_quality(s: Snapshot) -> tuple[int, int, int, int]:
    """``$PSXN,20`` flags (0 normal, 1 reduced, 2 invalid) for horizontal, height, heading, roll/pitch.

    The solution health INVALID (the IMU stopped) makes every flag 2; an IMU that is
    DEGRADED (late or rejected samples) reduces the attitude and heading flags to 1.
    """
    if s.health == Health.INVALID:
        return 2, 2, 2, 2
    if s.quality == QUALITY_NONE or not math.isfinite(s.lat):
        horiz = 2
    elif s.quality == QUALITY_DR:
        horiz = 1
    else:
        horiz = 0
    height = horiz
    if s.status == Status.LEVELLING or not math.isfinite(s.heading):
        head, rp = 2, 2
    else:
        rp = 0 if s.status == Status.NOMINAL else 1
        if not s.heading_observable:          # GNSS alone before a turn (fusion.integrity)
            head = 2
        else:
            head = 0 if (s.status == Status.NOMINAL and s.heading_aided) else (1 if s.heading_known else 2)
        if s.imu_health != Health.NOMINAL:
            rp, head = max(rp, 1), max(head, 1)
    return horiz, height, head, rp
