"""GNSS aiding: the processor's link to the factor-graph smoother, and the feedback.

Problem: gtsam holds the GIL and an update can take tens of milliseconds
(GTSAM_NOTES P10), while the MRU core must keep its 200 Hz cadence. The
smoother therefore runs behind a link with two transports of one interface:

* :class:`InlineSmoother` calls :class:`~seapath.fusion.smoother.GnssSmoother`
  synchronously (replay, tests: deterministic, as fast as possible);
* :class:`ProcessSmoother` runs it in its own process (the daemon): inputs go
  through a bounded queue that never blocks (a full queue is counted as
  dropped), estimates come back through a second queue.

Messages travel in batches, one round trip per GNSS epoch (and per 0.25 s of
IMU in an outage), not one per IMU sample: :meth:`GnssAiding.on_imu` says when.
A batch is sent, and its answer applied, by :meth:`GnssAiding.settle`, which the
processor calls before the next IMU segment and the daemon calls right after
writing the segment's telegrams. The processor hands a record over after the
first IMU sample at or after its time; its message is put back among the queued
IMU increments in time order (:meth:`GnssAiding._post_at`), so the smoother sees
the same sequence either way.

Feedback (the paper's Seapath extension): for each online estimate at epoch
``t_k`` the attitude error ``eps = Log(C_sm C_mru(t_k)^T)`` (the MRU attitude at
the same epoch, from a short history) is a three-axis measurement for the MRU's
block-12 filter; the smoother's gyro and accelerometer biases replace the
MRU's. The position tracker is anchored at the smoother's IMU position and
velocity; back from coasting (``gnss_age_s``), a step larger than the fix's
sigma from the last output is blended in over a few seconds instead of jumping
(:mod:`seapath.fusion.navigator`). Lagged estimates (smoothed over the whole
window) are kept as the delayed output.
"""
from __future__ import annotations

import logging
import math
import multiprocessing as mp
import os
import queue
import time as _time
from collections import deque
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from seapath.fusion import DEG, MG, rotation
from seapath.fusion.integrity import IntegrityMonitor
from seapath.fusion.mru import Mru, MruBlock
from seapath.fusion.navigator import PositionTracker
from seapath.fusion.rotation import quat_to_dcm_point
from seapath.fusion.smoother import GnssSmoother, SmootherConfig, SmootherEstimate
from seapath.fusion.types import CourseOverGround, GnssFix, GnssVelocity, Heading
from seapath.service.lifeline import exit_with_parent

log = logging.getLogger(__name__)
Array = NDArray[np.float64]


class InlineSmoother:
    """The smoother in the caller's thread: ``send`` runs it, ``results(seq)`` returns what it produced."""

    def __init__(self, cfg: SmootherConfig) -> None:
        self.sm = GnssSmoother(cfg)
        self._done: dict[int, list[SmootherEstimate]] = {}
        self.dropped = 0
        self.late = 0
        self.last_seqs: list[int] = []     # the batches the last results() call returned answers of

    def send(self, kind: str, *payload: Any) -> None:
        if kind == "batch":
            seq, items = payload
            self._done[seq] = dispatch_batch(self.sm, items)
        else:
            dispatch(self.sm, kind, payload)

    def results(self, seq: int, wait_s: float = 0.0) -> list[SmootherEstimate]:
        self.last_seqs = [seq] if self._done.get(seq) else []
        return self._done.pop(seq, [])

    def take(self, seq: int) -> list[SmootherEstimate]:
        """The answer to batch ``seq``, and forget older unclaimed ones (a replay applies them in
        the order the live run did, which is the batches' order)."""
        out = self._done.pop(seq, [])
        for old in [k for k in self._done if k < seq]:
            del self._done[old]
        return out

    def restart(self) -> None:
        """A fresh smoother in place of one that stopped producing estimates."""
        self.sm = GnssSmoother(self.sm.cfg)
        self._done.clear()

    def stats(self) -> dict[str, float]:
        return {**self.sm.stats(), "dropped_inputs": float(self.dropped), "late_results": 0.0}

    def close(self) -> None:
        pass


def dispatch(sm: GnssSmoother, kind: str, payload: tuple) -> list[SmootherEstimate]:
    """Apply one message to the smoother (shared by both transports)."""
    if kind == "imu":
        return sm.add_imu(*payload)
    if kind == "fix":
        sm.add_fix(payload[0])
    elif kind == "vel":
        sm.add_velocity(payload[0])
    elif kind == "heading":
        sm.add_heading(payload[0])
    elif kind == "init":
        sm.set_initial_attitude(*payload)
    elif kind == "tilt":
        sm.add_tilt(*payload)
    return []


def dispatch_batch(sm: GnssSmoother, items: list[tuple[str, tuple]]) -> list[SmootherEstimate]:
    """Apply a batch of messages in order; the estimates its IMU messages produced."""
    out: list[SmootherEstimate] = []
    for kind, payload in items:
        out.extend(dispatch(sm, kind, payload))
    return out


WORKER_NICE = 5     # the smoother process yields the CPU to the 200 Hz path (its answers may come late)


def _worker(cfg: SmootherConfig, inq: Any, outq: Any, cpus: frozenset[int] | None = None) -> None:
    exit_with_parent()
    try:
        os.nice(WORKER_NICE)
    except OSError:       # not allowed here: run at the daemon's priority
        pass
    if cpus:              # [scheduling] realtime_cpu: off the 200 Hz path's CPU (before gtsam starts threads)
        try:
            os.sched_setaffinity(0, cpus)
        except OSError as e:
            log.warning("smoother process: CPUs %s refused (%s); running on any", sorted(cpus), e)
    sm = GnssSmoother(cfg)
    n = 0
    while True:
        kind, payload = inq.get()
        if kind == "stop":
            break
        if kind == "batch":
            seq, items = payload
            outq.put(("done", (seq, dispatch_batch(sm, items))))
        else:
            dispatch(sm, kind, payload)
        n += 1
        if n % 20 == 0:
            outq.put(("stats", sm.stats()))
    outq.put(("stats", sm.stats()))


class ProcessSmoother:
    """The smoother in its own process; never blocks the caller (see module doc)."""

    def __init__(self, cfg: SmootherConfig, max_queue: int = 2000, cpus: frozenset[int] | None = None,
                 interrupt: Any = None) -> None:
        self.cfg, self.max_queue = cfg, max_queue
        self.cpus = cpus                 # the worker's CPUs (config.smoother_cpus), None: any
        self.dropped = 0
        self.late = 0
        self.restarts = 0
        self._stats: dict[str, float] = {}
        self._done: dict[int, list[SmootherEstimate]] = {}
        self._late_seqs: set[int] = set()
        self.last_seqs: list[int] = []   # the batches the last results() call returned answers of
        self.interrupt: Any = interrupt  # a threading.Event (new sensor data): set, it ends a wait early
        self._start()

    def _start(self) -> None:
        ctx = mp.get_context("spawn")
        self.inq = ctx.Queue(maxsize=self.max_queue)
        self.outq = ctx.Queue()
        self.proc = ctx.Process(target=_worker, args=(self.cfg, self.inq, self.outq, self.cpus),
                                name="seapath-smoother",
                                daemon=True)
        self.proc.start()

    @property
    def alive(self) -> bool:
        return self.proc.is_alive()

    def restart(self) -> None:
        """A new worker (a fresh smoother) in place of one that died; what was in flight is lost."""
        self.close()
        self._done.clear()
        self._late_seqs.clear()
        self._stats = {}
        self.restarts += 1
        self._start()

    def send(self, kind: str, *payload: Any) -> None:
        try:
            self.inq.put_nowait((kind, payload))
        except queue.Full:
            self.dropped += 1
            if self.dropped in (1, 100) or self.dropped % 10000 == 0:
                log.warning("smoother input queue full: %d messages dropped so far", self.dropped)

    def _drain(self, timeout_s: float) -> None:
        try:
            kind, item = self.outq.get(timeout=timeout_s) if timeout_s > 0 else self.outq.get_nowait()
        except queue.Empty:
            return
        if kind == "done":
            self._done[item[0]] = item[1]
        else:
            self._stats = item

    INTERRUPT_POLL_S = 0.0002   # how often a wait looks at ``interrupt``

    def results(self, seq: int, wait_s: float = 0.0) -> list[SmootherEstimate]:
        """Estimates made while the smoother handled IMU message ``seq``, plus any late ones.

        Waits up to ``wait_s`` for them, and no longer once :attr:`interrupt` is set (the
        daemon: the next sample has arrived and must not wait behind the smoother). A
        result that is not there yet is applied when it comes, and counted as late.
        """
        deadline = _time.monotonic() + wait_s
        slice_s = 0.01 if self.interrupt is None else self.INTERRUPT_POLL_S
        while True:
            self._drain(0.0)
            while not self.outq.empty():
                self._drain(0.0)
            if seq in self._done or _time.monotonic() >= deadline or (
                    self.interrupt is not None and self.interrupt.is_set()) or not self.proc.is_alive():
                break
            self._drain(min(slice_s, max(0.0, deadline - _time.monotonic())))
        out: list[SmootherEstimate] = []
        self.last_seqs = []
        for s in sorted(k for k in self._done if k in self._late_seqs):
            got = self._done.pop(s)
            out.extend(got)
            self.last_seqs += [s] if got else []
            self._late_seqs.discard(s)
        if seq in self._done:
            got = self._done.pop(seq)
            out.extend(got)
            self.last_seqs += [seq] if got else []
        elif seq >= 0:
            self._late_seqs.add(seq)
            self.late += 1
        return out

    @property
    def late_pending(self) -> bool:
        """Some batch's answer missed its wait and is not applied yet."""
        return bool(self._late_seqs)

    def stats(self) -> dict[str, float]:
        return {**self._stats, "dropped_inputs": float(self.dropped), "late_results": float(self.late),
                "alive": float(self.proc.is_alive()), "restarts": float(self.restarts)}

    def close(self) -> None:
        try:
            self.inq.put(("stop", ()), timeout=0.5)
        except queue.Full:
            pass
        self.proc.join(timeout=2.0)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(timeout=1.0)
        for q in (self.inq, self.outq):
            q.cancel_join_thread()
            q.close()


class _AttitudeHistory:
    """The MRU's attitude over the last seconds, as the corrected core would have had it.

    A smoother estimate for epoch ``t_k`` arrives after later MRU samples were made;
    corrections applied after ``t_k`` must be composed onto the recorded attitude at
    ``t_k`` before comparing, or each correction would be counted again.
    """

    def __init__(self, keep_s: float = 10.0) -> None:
        self.keep_s = keep_s
        # (first time, last time, t, roll, pitch, heading) of each block
        self.blocks: deque[tuple[float, float, Array, Array, Array, Array]] = deque()
        self.corrections: deque[tuple[float, Array]] = deque()

    def add(self, t: Array, mb: MruBlock) -> None:
        t_last = float(t[-1])
        self.blocks.append((float(t[0]), t_last, t, mb.roll, mb.pitch, mb.heading))
        while self.blocks and t_last - self.blocks[0][1] > self.keep_s:
            self.blocks.popleft()
        while self.corrections and t_last - self.corrections[0][0] > self.keep_s:
            self.corrections.popleft()

    def corrected(self, t_applied: float, R: Array) -> None:
        self.corrections.append((t_applied, R))

    def at(self, t: float) -> Array | None:
        for t0, t1, bt, r, p, h in reversed(self.blocks):
            if t0 - 1e-9 <= t <= t1 + 1e-9:
                i = min(int(bt.searchsorted(t - 1e-9)), bt.size - 1)
                roll, pitch, heading, t_i = float(r[i]), float(p[i]), float(h[i]), float(bt[i])
                if not math.isfinite(roll):
                    return None
                C = rotation.euler_to_dcm_point(roll, pitch, heading)
                for t_c, R in self.corrections:
                    if t_c >= t_i:
                        C = R @ C
                return C
        return None


_RECORDS = ("fix", "vel", "heading")     # the messages that make an epoch's state


class GnssAiding:
    """Feeds the smoother from the processor and applies its estimates (see module doc)."""

    # Where each answer was applied, so that a replay applies it at the same point (the live
    # smoother's answers come when they come): (settle() call number, batch, the due batch
    # whose wait returned it, or -1 for the late path). Live: journal is a list, taken by
    # the recorder; replay: script maps settle() call numbers to their (batch, via).
    # A watchdog restart is journalled too, as (call, RESTARTED, why): the replay restarts its
    # smoother at the same call (a smoother process that died, or one that stopped answering).
    _settles = 0
    RESTARTED = -2
    DIED, STUCK = 0, 1

    def __init__(self, link: InlineSmoother | ProcessSmoother, mru: Mru, nav: PositionTracker,
                 wait_s: float = 0.02, journal: bool = False,
                 script: dict[int, list[tuple[int, int]]] | None = None) -> None:
        """``wait_s``: how long :meth:`settle` waits for the smoother's answer (median 0.7 ms,
        p99 6.5 ms in its own process); ``journal``: note where each answer is applied (a live
        run's recording carries it); ``script``: apply them where such a journal says (the
        replay of a recording; filled while the recording is read)."""
        self.journal: list[tuple[int, int, int]] | None = [] if journal else None
        self.script = script
        self.link = link
        self.mru = mru
        self.nav = nav
        self.history = _AttitudeHistory()
        self.delayed: list[SmootherEstimate] = []
        self.last: SmootherEstimate | None = None
        self._initialised = False
        self._t_init = -math.inf
        self._seq = 0
        self._outbox: list[tuple[str, tuple]] = []      # messages for the smoother's next batch
        self._t_batch0: float | None = None             # first IMU epoch in the outbox
        self._epoch_waiting = False                     # a GNSS record is in the outbox
        self._ready = False                             # the outbox is a batch: settle() sends it
        self._t_posted = -math.inf                      # the last IMU epoch in the outbox
        self._due: list[tuple[int, float]] = []         # (batch, its last IMU epoch) awaiting settle()
        self.wait_s = wait_s
        self._t_tilt = -math.inf
        self.max_coast_feedback_s = 2.0
        self._cov_att = np.eye(3) * (0.05 * DEG) ** 2
        self.counters = {"smoother_estimates": 0, "smoother_feedback": 0}
        self._t_checked = -math.inf                     # sensor time the worker was last seen alive
        self.integrity = IntegrityMonitor()             # the smoother's own consistency (fusion.integrity)
        self._t_started = -math.inf                     # the smoother's first input
        self._t_stuck_from = -math.inf                  # the latest stuck restart (its silence counts once)

    @staticmethod
    def config(cfg: Any) -> SmootherConfig:
        """Smoother settings from the seapath configuration (SI conversion of [smoother] and [imu])."""
        s, imu = cfg.smoother, cfg.imu
        return SmootherConfig(
            lever_imu_to_antenna_b=tuple(cfg.vessel.lever_arm_imu_to_antenna_m), lag_s=s.lag_s,
            gyro_noise_rad_sqrt_s=imu.gyro_arw_deg_per_sqrt_h * DEG / 60.0 * s.noise_inflation,
            accel_noise_mps_sqrt_s=imu.accel_vrw_m_per_s_per_sqrt_h / 60.0 * s.noise_inflation,
            gyro_bias_rw_rad_s_sqrt_s=imu.gyro_bias_instability_deg_per_s * DEG
            / math.sqrt(imu.gyro_bias_instability_time_s),
            accel_bias_rw_mps2_sqrt_s=imu.accel_bias_instability_mg * MG
            / math.sqrt(imu.gyro_bias_instability_time_s),
            prior_accel_bias_mps2=imu.accel_residual_bias_mg * MG,
            prior_gyro_bias_rad_s=imu.gyro_turn_on_bias_deg_per_s * DEG,
            gate_sigma=s.gate_sigma, huber_k=s.huber_k,
            position_correlation_s=s.gnss_position_correlation_s,
            heading_sigma_default_rad=cfg.aiding.heading_sigma_deg * DEG)

    # ---------------------------------------------------------------- inputs
    BATCH_S = 0.25      # IMU held for the smoother at most this long (coasting states are made each second)

    def on_imu(self, t: Array, mb: MruBlock) -> None:
        self.history.add(t, mb)
        if not self.mru.levelled or mb.dtheta_b is None:
            return
        if not self._initialised or t[-1] - self._t_init >= 1.0:
            # the attitude prior for the first state and for restarts after a divergence, with its
            # time: the smoother carries it to the moment it needs it on its gyro rates
            sig = self.mru.kf.sigma_attitude
            s_head = float(sig[2]) if self.mru.heading_known else 3.0
            self._post("init", quat_to_dcm_point(self.mru.q), max(float(max(sig[0], sig[1])), 0.5 * DEG), s_head,
                       float(t[-1]))
            if not self._initialised and not math.isfinite(self._t_started):
                self._t_started = float(t[-1])             # the smoother's first input (stuck watchdog)
            self._initialised, self._t_init = True, float(t[-1])
        self._post("imu", np.asarray(t), np.asarray(mb.dtheta_b), np.asarray(mb.dv_b))
        self._t_posted = float(t[-1])
        if self._t_batch0 is None:
            self._t_batch0 = float(t[0])
        if t[-1] - self._t_tilt >= 1.0 and t[-1] > self.mru.external_until:
            # the MRU erects on gravity by itself (no fresh feedback): its tilt bounds the coasting graph
            sig = self.mru.kf.sigma_attitude
            self._post("tilt", float(t[-1]), quat_to_dcm_point(self.mru.q), float(max(sig[0], sig[1])))
            self._t_tilt = float(t[-1])
        # Messages go to the smoother in batches, one round trip each: a batch ends with the
        # first IMU segment after a GNSS record (it makes the epoch's state: an estimate comes
        # back), or after BATCH_S of IMU. It is sent and its answer applied after that segment
        # and before anything else reaches the core (settle(); the daemon first writes the
        # segment's telegrams, so neither the hand-over nor the wait for the smoother process,
        # at most wait_s, is on the sample-to-telegram path). The boundaries depend on the data
        # only, so a recording replays to the same bytes; a late answer is applied when it
        # comes, counted; an answer epochs late is as good (ARCHITECTURE.md, Feedback).
        if self._epoch_waiting or t[-1] - self._t_batch0 >= self.BATCH_S:
            self._ready = True

    def _post(self, kind: str, *payload: Any) -> None:
        self._outbox.append((kind, payload))

    def _post_at(self, t: float, kind: str, *payload: Any) -> None:
        """A GNSS record's message, in time order among the IMU increments in the outbox.

        The processor hands records over after the first sample at or after their time, so
        increments past ``t`` can only be in the outbox's last IMU message: it is split there.
        A record older than that whole message goes before it (a late record: the smoother
        dates its epoch at the next IMU sample either way). Increments past ``t`` in the outbox
        make it a batch, as a record before them would have.
        """
        j = max((i for i, (k, _) in enumerate(self._outbox) if k == "imu"), default=None) \
            if t < self._t_posted else None
        if j is None:                       # no increments past t queued: the record waits for them
            self._post(kind, *payload)
            self._epoch_waiting = True
            return
        t_imu, dtheta, dv = self._outbox[j][1]
        m = int(np.searchsorted(t_imu, t, side="right"))
        parts: list[tuple[str, tuple]] = [("imu", (t_imu[:m], dtheta[:m], dv[:m]))] if m else []
        parts += [(kind, payload), ("imu", (t_imu[m:], dtheta[m:], dv[m:]))]
        self._outbox[j:j + 1] = parts
        self._ready = True

    def _send(self) -> None:
        # a record after the batch's last increments still waits for the next IMU segment
        last_imu = max((i for i, (k, _) in enumerate(self._outbox) if k == "imu"), default=-1)
        waiting = any(k in _RECORDS for k, _ in self._outbox[last_imu + 1:])
        self._seq += 1
        self.link.send("batch", self._seq, self._outbox)
        self._due.append((self._seq, self._t_posted))
        self._outbox, self._t_batch0, self._epoch_waiting, self._ready = [], None, waiting, False

    def settle(self, late: bool = True) -> None:
        """Send the batch that is complete; apply what the smoother made of the batches sent
        (waits at most ``wait_s`` for each), and with ``late`` any answer that missed its wait
        and has come since."""
        self._settles += 1
        if self.script is not None:
            self._settle_as_recorded()
            return
        if self._t_posted - self._t_checked >= self.CHECK_S:
            self._supervise()
        if self._ready:
            self._send()
        while self._due:
            seq, t_sent = self._due.pop(0)
            self.apply(self.link.results(seq, self.wait_s), t_sent)
            self._journal(seq)
        if late and getattr(self.link, "late_pending", False) and self.mru.t_prev is not None:
            # an answer that missed its wait: applied as soon as it is there (the next step,
            # live), not with the next batch a GNSS epoch later
            self.apply(self.link.results(-1, 0.0), self.mru.t_prev)
            self._journal(-1)

    def _journal(self, via: int) -> None:
        if self.journal is not None:
            self.journal.extend((self._settles, s, via) for s in self.link.last_seqs)

    def take_journal(self) -> list[tuple[int, int, int]]:
        """The journal entries since the last call (for the recording)."""
        if not self.journal:
            return []
        out, self.journal = self.journal, []
        return out

    def _settle_as_recorded(self) -> None:
        """settle() of a replay: the answers the live run applied at this call, where it did.

        The smoother runs inline (its answers exist at once) and the live run's journal says
        which batch's answer was applied by which wait; the watchdog is the live run's, so it
        is not run again: its restarts are in the journal, and done here at the same call."""
        assert self.script is not None
        entries = self.script.pop(self._settles, [])
        for seq, why in entries:
            if seq == self.RESTARTED:
                self._restart_smoother("as recorded: " + ("smoother process died" if why == self.DIED
                                                          else "smoother stuck"), why)
        entries = [(seq, via) for seq, via in entries if seq != self.RESTARTED]
        if self._ready:
            self._send()
        while self._due:
            seq, t_sent = self._due.pop(0)
            got = [e for s, via in entries if via == seq for e in self.link.take(s)]
            self.apply(got, t_sent)
        late = [e for s, via in entries if via == -1 for e in self.link.take(s)]
        if late:
            self.apply(late, self.mru.t_prev)

    CHECK_S = 1.0       # how often (sensor time) settle() looks whether the smoother process is alive
    STUCK_S = 10.0      # fixes handed over and no estimate for this long: the smoother is restarted

    def _supervise(self) -> None:
        """A smoother process that died (a crash in gtsam, killed) is started anew.

        Meanwhile the MRU core erects itself on gravity and takes the heading device again
        (its hold on the smoother's feedback ends), and the position tracker passes the
        fixes through; the new smoother starts from the MRU's attitude, as at start-up.
        """
        self._t_checked = self._t_posted
        mon = self.integrity                             # it keeps the times of fixes and estimates
        t0 = max(mon.t_estimate, self._t_stuck_from, self._t_started, mon.t_first_fix)
        if math.isfinite(self._t_started) and mon.t_fix - t0 > self.STUCK_S \
                and self._t_posted - mon.t_fix < self.STUCK_S:
            # alive but silent: fixes go in and no estimate comes out (a smoother caught in a loop,
            # or one that rejects everything): a new one, as for a dead one
            why = f"no estimate for {mon.t_fix - t0:.0f} s while fixes arrive"
            log.error("smoother stuck (%s); starting a new one", why)
            kind = self.STUCK
        elif getattr(self.link, "alive", True):
            return
        else:
            code = getattr(getattr(self.link, "proc", None), "exitcode", None)
            why = f"smoother process died (exit code {code})"
            log.error("%s; starting a new one", why)
            kind = self.DIED
        if self.journal is not None:
            self.journal.append((self._settles, self.RESTARTED, kind))
        self._restart_smoother(why, kind)

    def _restart_smoother(self, why: str, kind: int) -> None:
        if kind == self.STUCK:
            self.counters["smoother_stuck_restarts"] = self.counters.get("smoother_stuck_restarts", 0) + 1
        self.link.restart()
        self.integrity.restarted(self._t_posted, why, new_smoother=True)
        self._t_stuck_from = self._t_posted
        self.counters["smoother_restarts"] = self.counters.get("smoother_restarts", 0) + 1
        self._initialised, self._t_init = False, -math.inf
        self._outbox, self._due, self._t_batch0 = [], [], None
        self._epoch_waiting = self._ready = False

    def on_fix(self, fix: GnssFix) -> None:
        self._post_at(fix.t, "fix", fix)
        self.integrity.on_fix(fix.t)

    def on_velocity(self, v: GnssVelocity) -> None:
        self._post_at(v.t, "vel", v)

    def on_course(self, c: CourseOverGround) -> None:
        """RMC/VTG: a horizontal velocity (no vertical component)."""
        if math.isfinite(c.speed) and math.isfinite(c.course):
            v = (c.speed * math.cos(c.course), c.speed * math.sin(c.course), math.nan)
            self.on_velocity(GnssVelocity(c.t, v))

    def on_heading(self, h: Heading) -> None:
        self._post_at(h.t, "heading", h)

    # ---------------------------------------------------------------- feedback
    def apply(self, estimates: list[SmootherEstimate], t_now: float) -> None:
        for e in estimates:
            if e.lagged:
                self.delayed.append(e)
                continue
            self.counters["smoother_estimates"] += 1
            sig_head = math.sqrt(e.cov_att_n[2, 2]) if e.cov_att_n is not None else math.nan
            self.integrity.on_estimate(e.t, e.counts, e.warm, sig_head, (float(e.vel_n[0]), float(e.vel_n[1])))
            if not e.healthy:
                # the count the GNSS inputs' health follows: disagreement with the fixes, not the warm-up
                key = "smoother_unhealthy" if e.warm else "smoother_warming_up"
                self.counters[key] = self.counters.get(key, 0) + 1
                continue
            if e.cov_att_n is not None:
                self._cov_att = e.cov_att_n
            C_mru = self.history.at(e.t)
            if C_mru is not None and e.gnss_age_s <= self.max_coast_feedback_s:
                # attitude and biases only while GNSS constrains them: through an outage the
                # MRU's own gravity erection carries roll and pitch, with the last biases
                dR = e.C_nb @ C_mru.T
                eps = rotation.rotvec_of_dcm_point(dR)
                applied = self.mru.apply_external_attitude(eps, self._cov_att, e.gyro_bias_b, e.accel_bias_b, t_now)
                if applied is not None:
                    self.history.corrected(t_now, applied)
                    self.counters["smoother_feedback"] += 1
            sig_h = math.nan if e.cov_pos_n is None else math.sqrt(e.cov_pos_n[0, 0] + e.cov_pos_n[1, 1])
            self.nav.set_state(e.t, e.lat, e.lon, e.h, e.vel_n, sig_h, gnss_age_s=e.gnss_age_s)
            self.mru.set_velocity(tuple(e.vel_n))
            self.mru.set_position(e.lat, e.h)
            self.last = e

    def take_delayed(self) -> list[SmootherEstimate]:
        out, self.delayed = self.delayed, []
        return out

    def stats(self) -> dict[str, float]:
        out = {**self.link.stats(), **{k: float(v) for k, v in self.counters.items()}}
        e = self.last
        if e is not None and e.lever_b is not None and e.lever_sigma_m is not None:
            out.update({f"lever_{a}": float(x) for a, x in zip("xyz", e.lever_b)})
            out["lever_sigma"] = float(np.max(e.lever_sigma_m))
        return out

    def close(self) -> None:
        self.link.close()


def make_link(cfg: SmootherConfig, mode: str, cpus: frozenset[int] | None = None,
              interrupt: Any = None) -> InlineSmoother | ProcessSmoother:
    """``mode`` "process": in a worker process on ``cpus`` (None: any); else in this one."""
    if mode == "process":
        return ProcessSmoother(cfg, cpus=cpus, interrupt=interrupt)
    return InlineSmoother(replace(cfg))
