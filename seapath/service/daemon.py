"""``seapath run``: the navigation daemon.

Without a configuration it runs the built-in vessel simulator as its sensor
source at real time, writes telegrams to stdout and a live one-line status to
stderr. One loop step:

1. take the next block from the source: with ``[[input]]`` sections, the loop
   sleeps until a reader thread queues data (or ``WATCHDOG_S`` passes), then
   takes everything queued (drained without blocking, recorded raw, decoded
   and time-stamped by :mod:`seapath.io.inputs`): at 200 Hz that is one IMU
   sample per step. The simulator gives 50 ms blocks of IMU arrays and
   time-tagged NMEA lines, decoded here (counted rejections, never fatal);
2. push them through the :class:`~seapath.service.processor.Processor` (same as replay);
3. update the health states (:mod:`seapath.service.health`: per sensor and for the
   solution) and put them into the snapshot;
4. write each output port's telegrams that fell due (sensor time base); while
   the IMU is INVALID the invalid forms go on at their rates on the wall clock;
5. only then let the processor take the smoother's answer to this block
   (:meth:`~seapath.service.processor.Processor.settle`, a bounded wait for the smoother
   process), so that wait is never between a sample and its telegram;
6. write the solution CSV under ``logs/`` (flushed every second), queue the zenoh
   publications, refresh the status line; the simulator sleeps until the wall
   clock catches up with sensor time.

Latency (arrival of the oldest IMU chunk of a step to its telegrams written) and
output gaps are kept in :attr:`Daemon.latency`. Health (states with reasons; per
input: bytes, frames, rejections, queue drops, reconnects, clock offset; recording;
per output: sent, dropped, TCP clients) is in :attr:`Daemon.health`, logged every
minute and at stop, published on zenoh.

SIGINT and SIGTERM only set a stop event; the loop ends within one step and
closes its files cleanly. SIGHUP reopens the log files (after logrotate).
"""
from __future__ import annotations

import dataclasses
import gc
import logging
import math
import os
import signal
import sys
import threading
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from seapath import config as config_mod
from seapath.calibration import calfile
from seapath.fusion.types import Health
from seapath.io.codec import DEG_PER_RAD
from seapath.io.inputs import InputPipeline
from seapath.io.nmea_in import NmeaDecoder, NmeaGnssAssembler
from seapath.outputs.publisher import Publisher, check_section
from seapath.outputs.solution import DelayedWriter, SolutionWriter, delayed_path
from seapath.outputs.zenoh_link import ZenohLink, check_zenoh
from seapath.service import health as health_mod
from seapath.service.health import SolutionHealth
from seapath.service.processor import Processor, RunOptions, Snapshot, SolutionBlock
from seapath.service.recording import NavStepper, build_health, input_specs
from seapath.service.scheduling import RealtimeThreads, WakeLatency
from seapath.service.sources import LiveSource, SimulatorSource, Source, SourceBlock, make_reader

log = logging.getLogger(__name__)
WATCHDOG_S = 0.01             # live inputs: health checked at least this often without data
FLUSH_INTERVAL_S = 1.0        # the solution CSV is flushed this often (readable after a kill -9)
BATCH_S = 0.02                # solution blocks go to the CSV and the zenoh publisher thread this often
HEALTH_LOG_INTERVAL_S = 60.0  # health (inputs, recording, outputs) logged this often and at stop


def status_line(s: Snapshot, nmea_ok: int, nmea_bad: int) -> str:
    lat = f"{abs(s.lat) * DEG_PER_RAD:9.5f}{'N' if s.lat >= 0 else 'S'}" if math.isfinite(s.lat) else "      ---"
    lon = f"{abs(s.lon) * DEG_PER_RAD:10.5f}{'E' if s.lon >= 0 else 'W'}" if math.isfinite(s.lon) else "       ---"

    def f(x: float, fmt: str) -> str:
        return fmt % x if math.isfinite(x) else "---"

    roll, pitch, hdg = (f(x * DEG_PER_RAD, '%6.2f') for x in (s.roll, s.pitch, s.heading))
    return (f"t {s.t:8.1f}  {s.health:8s} {s.status:9s} roll {roll} pitch {pitch} "
            f"hdg {hdg} heave {f(s.heave, '%5.2f')} m  {lat} {lon} q{s.quality}  "
            f"nmea {nmea_ok} ok/{nmea_bad} bad")


class LatencyStats:
    """Sample-arrival-to-telegram latency and gaps between telegram writes [s], bounded memory."""

    def __init__(self, keep: int = 1 << 17) -> None:
        self.latency = np.zeros(keep)
        self.gaps = np.zeros(keep)
        self.n_latency = self.n_gaps = 0
        self.max_latency_s = self.max_gap_s = 0.0
        self.over_1ms = self.gaps_over_20ms = 0
        self.max_input_gap_s = 0.0            # the IMU's own gaps (between arrivals), for comparison
        self.input_gaps_over_20ms = 0
        self._t_last_write: float | None = None
        self._t_last_rx: float | None = None

    def arrived(self, t_first: float, t_last: float) -> None:
        """IMU chunks of a step arrived from ``t_first`` to ``t_last``."""
        if self._t_last_rx is not None and math.isfinite(t_first):
            gap = t_first - self._t_last_rx
            self.max_input_gap_s = max(self.max_input_gap_s, gap)
            self.input_gaps_over_20ms += gap > 0.020
        if math.isfinite(t_last):
            self._t_last_rx = t_last

    def wrote(self, now: float, t_rx: float) -> None:
        """Telegrams were written at ``now`` for a step whose oldest IMU chunk arrived at ``t_rx``."""
        if self._t_last_write is not None:
            gap = now - self._t_last_write
            self.gaps[self.n_gaps % self.gaps.size] = gap
            self.n_gaps += 1
            self.max_gap_s = max(self.max_gap_s, gap)
            self.gaps_over_20ms += gap > 0.020
        self._t_last_write = now
        if math.isfinite(t_rx):
            lat = now - t_rx
            self.latency[self.n_latency % self.latency.size] = lat
            self.n_latency += 1
            self.max_latency_s = max(self.max_latency_s, lat)
            self.over_1ms += lat > 0.001

    def summary(self) -> dict[str, float]:
        """p50/p99/max in ms (percentiles over the last ``keep`` values, max and counts over all)."""
        lat = self.latency[:min(self.n_latency, self.latency.size)]
        gaps = self.gaps[:min(self.n_gaps, self.gaps.size)]
        pct = (lambda a, q: float(np.percentile(a, q)) * 1e3 if a.size else math.nan)
        return {"samples": self.n_latency, "latency_ms_p50": pct(lat, 50), "latency_ms_p99": pct(lat, 99),
                "latency_ms_max": self.max_latency_s * 1e3, "latency_over_1ms": self.over_1ms,
                "gap_ms_p50": pct(gaps, 50), "gap_ms_max": self.max_gap_s * 1e3,
                "gaps_over_20ms": self.gaps_over_20ms, "input_gap_ms_max": self.max_input_gap_s * 1e3,
                "input_gaps_over_20ms": self.input_gaps_over_20ms}


def _no_mark(phase: int, now: float | None = None) -> None:
    """:meth:`StepProbe.mark` when no probe is set."""


class StepProbe:
    """Host times of the phases of each live loop step, to find where a late telegram lost its time.

    Off unless :attr:`Daemon.probe` is set (the latency benchmark sets it). Per step:
    the IMU chunk's arrival, the end of the wait, decoded, pushed, telegrams written,
    settled (smoother answer), recorded, and the end of the garbage collection after it.
    """

    PHASES = ("rx", "wake", "decoded", "pushed", "written", "settled", "recorded", "collected")

    def __init__(self, keep: int = 1 << 16) -> None:
        self.t = np.full((keep, len(self.PHASES)), math.nan)
        self.n = 0

    def mark(self, phase: int, now: float | None = None) -> None:
        self.t[self.n % self.t.shape[0], phase] = time.monotonic() if now is None else now

    def next(self) -> None:
        self.n += 1
        self.t[self.n % self.t.shape[0]] = math.nan

    def rows(self) -> np.ndarray:
        """The completed steps, oldest first (K, phases)."""
        k = self.t.shape[0]
        if self.n <= k:
            return self.t[:self.n].copy()
        i = self.n % k
        return np.concatenate([self.t[i + 1:], self.t[:i]])


def check_runtime(cfg: config_mod.Config) -> None:
    """What the schema cannot check alone (raises ConfigError naming the section and key):
    telegram names and port options, the inputs' roles and transports, the health rules."""
    for o in cfg.output:
        check_section(o)
    if cfg.input:
        specs = input_specs(cfg)
        if len({s.name for s in specs}) != len(specs):
            raise config_mod.ConfigError(f"[[input]] name: expected distinct names, found {[s.name for s in specs]}")
        try:
            InputPipeline(specs)
        except ValueError as e:
            raise config_mod.ConfigError(f"[[input]] role: {e}") from None
        for sec, spec in zip(cfg.input, specs):
            make_reader(sec, spec.name, frames=spec.frames)
    build_health(cfg, time.monotonic)
    if cfg.zenoh.enabled:
        check_zenoh(cfg)
    cpu = cfg.scheduling.realtime_cpu
    if cpu >= 0 and hasattr(os, "sched_getaffinity") and cpu not in os.sched_getaffinity(0):
        raise config_mod.ConfigError(f"[scheduling] realtime_cpu: expected one of the CPUs this process may use "
                                     f"({', '.join(map(str, sorted(os.sched_getaffinity(0))))}), found {cpu}")


class Daemon:
    def __init__(self, cfg: config_mod.Config, duration_s: float | None = None,
                 stdout: TextIO | None = None, stderr: TextIO | None = None,
                 stop: threading.Event | None = None, clock: health_mod.Clock = time.monotonic) -> None:
        self.cfg = cfg
        self.duration_s = duration_s
        self.stdout = stdout or sys.stdout
        self.stderr = stderr or sys.stderr
        self.stop = stop or threading.Event()
        self.clock = clock
        check_runtime(cfg)
        self.health: dict = {}
        self.snapshot: Snapshot | None = None       # the last solution epoch, after run()
        self.latency = LatencyStats()
        self.probe: StepProbe | None = None       # phase times of each live step (benchmarks.latency)
        self.states: SolutionHealth | None = None   # the health state machines, after start
        self.log_files: Any = None                  # seapath.logsetup.LogFiles: reopened on SIGHUP
        self.reopen = threading.Event()             # set by SIGHUP; the loop reopens the log files
        self.link: ZenohLink | None = None          # [zenoh]: publications, queryables, liveliness
        self.realtime: RealtimeThreads | None = None  # [scheduling]: the threads given SCHED_FIFO, during run()
        self.wake: WakeLatency | None = None          # [scheduling] cpu_wake_latency_us, held during run()
        self._activity: dict[str, tuple[int, int]] = {}
        self._proc: Processor | None = None

    def _install_signals(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: self.stop.set())
        if hasattr(signal, "SIGHUP"):
            signal.signal(signal.SIGHUP, lambda *_: self.reopen.set())

    def reopen_logs(self) -> None:
        """After SIGHUP (the handler only sets :attr:`reopen`): reopen the log files logrotate moved."""
        self.reopen.clear()
        if self.log_files is not None:
            self.log_files.reopen()
            log.info("log files reopened (SIGHUP)")

    def run(self) -> int:
        self._install_signals()
        cfg = self.cfg
        cal_path = config_mod.calibration_path(cfg)
        calibration = calfile.load_calibration(cal_path) if cal_path else None
        source: Source = LiveSource(cfg, self.clock) if cfg.input \
            else SimulatorSource(cfg.source, block_s=0.05 if cfg.source.realtime else 0.5)
        cfg = source.adjust_config(cfg)
        proc = Processor(cfg, calibration, smoother="process", run=self._run_options(cfg, source))
        self._proc = proc
        self.states = build_health(cfg, source.health_clock(lambda: proc.snapshot.t))
        publisher = Publisher(cfg.output, self.stdout)
        writer = self._solution_writer()
        log.info("effective configuration: %s", config_mod.effective(cfg))
        path = _CriticalPath()
        if cfg.zenoh.enabled:
            # the zenoh thread pauses from an IMU sample's arrival until its telegrams are out
            ready = source.imu_ready
            self.link = ZenohLink(cfg, hold=None if ready is None else lambda: path.busy or ready.is_set())
            self.link.start()
        loop = _Loop(self, cfg, source, proc, publisher, writer, self.link, path)
        source.start()
        rt = RealtimeThreads(cfg.scheduling.realtime_priority, cfg.scheduling.realtime_cpu)
        threads = source.realtime_threads()
        if threads:
            rt.apply(threads)
        self.realtime = rt
        self.wake = WakeLatency(cfg.scheduling.cpu_wake_latency_us)
        self.wake.hold()
        try:
            loop.run()
        finally:
            self.wake.release()
            rt.restore()
            loop.close_batch()
            self.snapshot = proc.snapshot
            proc.close()
            source.close()
            publisher.close()
            if self.link:
                self.link.close()
            for w in (writer, loop.delayed_writer):
                if w is not None:
                    try:
                        w.close()
                    except OSError as e:          # a full disk: its last rows are lost, the stop is clean
                        log.error("closing %s: %s", w.path, e)
            if loop.tty:
                self.stderr.write("\n")
            self.log_health(source, publisher)
            log.info("stopped at t=%.2f s; counters %s; outputs %s; latency %s", proc.snapshot.t,
                     proc.snapshot.counters, [(p.describe(), p.sent, p.dropped) for p in publisher.ports],
                     self.latency.summary() if source.live else "n/a (simulator)")
        return 0

    @staticmethod
    def _run_options(cfg: config_mod.Config, source: Source) -> RunOptions:
        """The processor as this loop steps it: surge/sway, delayed heave and points after the
        telegrams when live; paced by the sensors (or the wall clock) a bounded wait for the
        smoother that leaves the next sample its time, ended early by new IMU data; the simulator
        faster than real time keeps the replay-identical schedule; the recording journals where
        each answer is applied."""
        paced = source.live or cfg.source.realtime
        return RunOptions(defer_motion=source.live,
                          smoother_wait_s=cfg.smoother.result_wait_ms / 1000.0 if paced else 5.0,
                          smoother_interrupt=source.imu_ready if cfg.smoother.result_wait_yields else None,
                          journal=source.recorder is not None)

    # ---------------------------------------------------------------- health
    def feed_health(self, source: Source, proc: Processor, block: SourceBlock, events: list) -> None:
        """Tell the sensors' state machines what this step brought (see :mod:`seapath.service.health`)."""
        assert self.states is not None
        unhealthy = proc.gnss.counters.get("smoother_unhealthy", 0) if proc.gnss is not None else 0
        source.feed_health(self.states, block, events, unhealthy)

    def apply_health(self, s: Snapshot) -> str:
        """Evaluate the states; put the solution's and the IMU's into the snapshot."""
        assert self.states is not None
        s.health = self.states.evaluate(s.status, s.integrity, s.integrity_reason)
        s.imu_health = self.states.imu.state
        return s.health

    def log_health(self, source: Source, publisher: Publisher) -> None:
        """Refresh :attr:`health` and log it."""
        log.info("health: %s", self.refresh_health(source, publisher))

    def refresh_health(self, source: Source, publisher: Publisher) -> dict:
        """:attr:`health` made anew (states, inputs, recording, outputs, latency, smoother), with
        ``t`` the sensor time it was made at; logged every minute, published with each zenoh status."""
        self.health = {"t": self._proc.snapshot.t if self._proc is not None else math.nan,
                       **source.health(), "outputs": publisher.health()}
        if self.states is not None:
            self.health["states"] = self.states.report()
        if source.live:
            self.health["latency"] = self.latency.summary()
        if self.realtime is not None and (self.realtime.priority > 0 or self.realtime.cpu >= 0):
            self.health["scheduling"] = self.realtime.report()
        if self.wake is not None and self.wake.limit_us >= 0:
            self.health.setdefault("scheduling", {}).update(self.wake.report())
        if self.link:
            self.health["zenoh"] = self.link.health()
        if self._proc is not None and self._proc.gnss is not None:
            self.health["smoother"] = self._proc.gnss.stats()
        return self.health

    def _solution_writer(self) -> SolutionWriter | None:
        if not self.cfg.log.solution_file:
            return None
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        path = Path(self.cfg.log.directory) / f"solution-{stamp}.csv"
        try:
            return SolutionWriter(path)
        except OSError as e:
            log.warning("cannot write the solution log %s: %s; navigating without it", path, e)
            return None


class _Collector:
    """The cyclic garbage collector between loop steps instead of inside them (live inputs).

    An automatic collection starts wherever allocations pass a threshold, often in
    the middle of a sample's processing (a full one took 19 ms here). Live, the
    loop freezes what startup allocated (never scanned again), disables the
    automatic collections, and after each step's telegrams collects the young
    generation once it holds ``GEN0_LIMIT`` objects, the middle one every
    ``GEN1_EVERY`` young collections and everything every ``FULL_S`` seconds (a full
    collection of what piled up since startup takes some 10 ms, so rarely).
    """

    GEN0_LIMIT = 2000
    GEN1_EVERY = 10
    FULL_S = 600.0

    def __init__(self) -> None:
        self._was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        self._young = 0
        self._t_full = time.monotonic()

    def between_steps(self) -> None:
        if gc.get_count()[0] < self.GEN0_LIMIT:
            return
        self._young += 1
        now = time.monotonic()
        if now - self._t_full >= self.FULL_S:
            self._t_full = now
            gc.collect(2)
        else:
            gc.collect(1 if self._young % self.GEN1_EVERY == 0 else 0)

    def close(self) -> None:
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()


class _CriticalPath:
    """True from the drain of a step with IMU data until its telegrams are out: the zenoh
    thread holds back meanwhile (``ZenohLink(hold=...)``)."""

    busy = False


class _Loop:
    """The daemon's loop steps (module doc); one instance per :meth:`Daemon.run`."""

    def __init__(self, d: Daemon, cfg: config_mod.Config, source: Source, proc: Processor, publisher: Publisher,
                 writer: SolutionWriter | None, link: ZenohLink | None, path: _CriticalPath) -> None:
        self.d, self.cfg, self.source, self.proc = d, cfg, source, proc
        self.publisher, self.writer, self.link, self.path = publisher, writer, link, path
        self.stepper = NavStepper(proc)
        self.decoder, self.assembler = NmeaDecoder(), NmeaGnssAssembler()
        self.tty = d.stderr.isatty()
        self.wall0 = time.monotonic()
        self.t0: float | None = None
        self.last_status = self.last_health = self.last_flush = -math.inf
        self._wall_last_imu = math.nan     # host time of the last IMU sample (stale outputs run on from it)
        self._wall_start = time.monotonic()  # before any IMU sample, the invalid forms run on from here
        self._write_failed = False
        self.delayed_writer: DelayedWriter | None = None   # the smoother's lagged estimates, beside the solution
        self._blocks: list[SolutionBlock] = []     # solved since the last batch (CSV and zenoh, every BATCH_S)
        self._last_batch = -math.inf

    def run(self) -> None:
        d = self.d
        switch = sys.getswitchinterval()
        collector = _Collector() if self.source.live else None
        if self.source.live:
            sys.setswitchinterval(0.0001)  # other threads (zenoh, outputs) hand the GIL back within 0.1 ms
        try:
            while not d.stop.is_set():
                if self.step():
                    break
                if collector is not None:
                    collector.between_steps()
                if d.probe is not None:
                    d.probe.mark(7)
                    d.probe.next()
        finally:
            sys.setswitchinterval(switch)
            if collector is not None:
                collector.close()

    def step(self) -> bool:
        """One loop step; True when ``--duration`` is reached."""
        d, source, proc, probe = self.d, self.source, self.proc, self.d.probe
        source.wait(WATCHDOG_S)            # live: until data come; the simulator makes its block at once
        mark = probe.mark if probe is not None else _no_mark
        mark(1)
        self.path.busy = source.live
        block = source.next_block()
        events = list(block.records)
        for t, text in block.lines:
            events.extend(self.assembler.feed(self.decoder.decode(text, t)))
        d.feed_health(source, proc, block, events)
        mark(0, block.t_rx_imu)
        mark(2)
        sol = self.stepper.push(block.imu, events)
        mark(3)
        s = proc.snapshot
        have_imu = block.imu is not None and block.imu.t.size > 0
        if have_imu:
            self.t0 = float(block.imu.t[0]) if self.t0 is None else self.t0
            self._wall_last_imu = time.monotonic()
        self._publish(s, block, have_imu)
        self.path.busy = False
        mark(4)
        proc.add_events(source.records_after_telegrams())   # live NMEA, decoded now (processor doc)
        proc.settle()                     # the rest of the block, records, the smoother's answer: after the telegrams
        mark(5)
        if sol is not None:
            sol.health = [s.health] * sol.t.size
        self._record(sol, s)
        if proc.gnss is not None and self.source.recorder is not None:
            self.source.recorder.write_applies(proc.gnss.take_journal())    # after the step's tick
        mark(6)
        return self._pace(s)

    def _publish(self, s: Snapshot, block: SourceBlock, have_imu: bool) -> None:
        bias = tuple(getattr(self.proc.mru, "bias_b", (math.nan,) * 3))
        health = self.d.apply_health(s)
        if health == Health.INVALID and math.isfinite(self._wall_last_imu):
            # no IMU: the outputs say so at their rates, on the wall clock from the last sample
            stale = dataclasses.replace(s, t=s.t + (time.monotonic() - self._wall_last_imu))
            self.publisher.publish(stale, bias)
            return
        if health in (Health.INVALID, Health.ABSENT) and self.source.live and not math.isfinite(s.t):
            # no IMU sample ever: the invalid forms all the same, on the wall clock from the start
            # (the bridge must see "invalid", not silence, as on an IMU loss)
            self.publisher.publish(dataclasses.replace(s, t=time.monotonic() - self._wall_start), bias)
            return
        if self.publisher.publish(s, bias) and self.source.live:
            self.d.latency.wrote(self.d.clock(), block.t_rx_imu if have_imu else math.nan)
        if have_imu and self.source.live:
            self.d.latency.arrived(*self.source.imu_arrival(block))

    def _record(self, sol: Any, s: Snapshot) -> None:
        d, now = self.d, time.monotonic()
        if sol is not None:
            self._blocks.append(sol)
        joined = None
        batch = now - self._last_batch >= BATCH_S or d.stop.is_set()
        if batch:
            # one batch per 20 ms, not per sample: a row at a time cost the loop 0.14 ms a sample (CSV),
            # each hand-over wakes the zenoh publisher thread
            self._last_batch = now
            joined = self._take_blocks()
        self._write_solution(joined, now)
        if self.link and batch:
            self.link.push(joined, s, lambda: d.refresh_health(self.source, self.publisher))
        if now - self.last_status >= self.cfg.log.status_interval_s:
            self.last_status = now
            ok, bad = self.source.nmea_counts(self.decoder)
            line = status_line(s, ok, bad)
            d.stderr.write(("\r" + line + "\033[K") if self.tty else (line + "\n"))
            d.stderr.flush()
        if d.reopen.is_set():
            d.reopen_logs()
        if now - self.last_health >= HEALTH_LOG_INTERVAL_S or d.stop.is_set():
            self.last_health = now
            d.log_health(self.source, self.publisher)

    def _take_blocks(self) -> SolutionBlock | None:
        blocks, self._blocks = self._blocks, []
        return blocks[0] if len(blocks) == 1 else SolutionBlock.concat(blocks) if blocks else None

    def _write_solution(self, joined: SolutionBlock | None, now: float) -> None:
        """The batch and the smoother's lagged estimates to their CSVs; flushed every FLUSH_INTERVAL_S."""
        delayed = self.proc.gnss.take_delayed() if self.proc.gnss is not None else []
        if not self.writer or (joined is None and not delayed and now - self.last_flush < FLUSH_INTERVAL_S):
            return
        try:
            if joined is not None:
                self.writer.write(joined)
            if delayed:
                if self.delayed_writer is None:
                    self.delayed_writer = DelayedWriter(delayed_path(self.writer.path))
                self.delayed_writer.write(delayed)
            if now - self.last_flush >= FLUSH_INTERVAL_S:
                self.last_flush = now
                self.writer.flush()
                if self.delayed_writer is not None:
                    self.delayed_writer.flush()
        except OSError as e:
            if not self._write_failed:
                log.error("solution log %s: %s; navigating on without it", self.writer.path, e)
            self._write_failed = True

    def close_batch(self) -> None:
        """At the end of run(): the blocks solved since the last batch go to the CSV (and zenoh)."""
        joined = self._take_blocks()
        if joined is not None:
            self._write_solution(joined, time.monotonic())
            if self.link and self.proc.snapshot is not None:
                self.link.push(joined, self.proc.snapshot, self.d.health)

    def _pace(self, s: Snapshot) -> bool:
        """Sleep until the wall clock catches up with the simulator; True when the duration is reached."""
        d, now = self.d, time.monotonic()
        if d.duration_s is not None:
            elapsed = (now - self.wall0) if self.source.live else (s.t - self.t0 if self.t0 is not None else 0.0)
            if elapsed >= d.duration_s:
                return True
        if not self.source.live and self.cfg.source.realtime and self.t0 is not None:
            lag = self.wall0 + (s.t - self.t0) / self.cfg.source.speedup - time.monotonic()
            if lag > 0:
                d.stop.wait(lag)
        return False
