"""``seapath run``: the navigation daemon.

Without a configuration it runs the built-in vessel simulator as its sensor
source at real time, writes telegrams to stdout and a live one-line status to
stderr. The loop, per block of sensor data (50 ms by default):

1. take the next block from the source: the simulator's IMU arrays and
   time-tagged NMEA lines, or, with ``[[input]]`` sections, everything the
   reader threads queued since the last step (drained without blocking,
   recorded raw, decoded and time-stamped by :mod:`seapath.io.inputs`);
2. decode the simulator's NMEA (counted rejections, never fatal) into typed records;
3. push both through the :class:`~seapath.processor.Processor` (same as replay);
4. emit each output port's telegrams at its rate on the sensor time base;
5. write the solution CSV under ``logs/``; refresh the status line;
6. sleep until wall-clock time catches up with sensor time (simulator), or
   until the next 50 ms step (live inputs: ``--duration`` is then wall time).

Health (per input: bytes, frames, lost frames, rejections, queue drops,
reconnects, clock offset and jitter; recording; per output: sent, dropped,
TCP clients) is kept in :attr:`Daemon.health` and logged every minute and at stop.

SIGINT and SIGTERM only set a stop event; the loop ends within one block and
closes its files cleanly.
"""
from __future__ import annotations

import logging
import math
import signal
import sys
import threading
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import TextIO

from . import calfile, config as config_mod
from .io.nmea_in import NmeaDecoder, NmeaGnssAssembler
from .outputs import Publisher, check_section
from .processor import Processor, Snapshot
from .recording import NavStepper
from .solution import SolutionWriter
from .sources import LiveSource, SimulatorSource
from .zenoh_link import ZenohLink

log = logging.getLogger(__name__)
DEG = 180.0 / math.pi
LIVE_STEP_S = 0.05            # live inputs: one loop step per 50 ms of wall time
HEALTH_LOG_INTERVAL_S = 60.0  # health (inputs, recording, outputs) logged this often and at stop


def status_line(s: Snapshot, nmea_ok: int, nmea_bad: int) -> str:
    lat = f"{abs(s.lat) * DEG:9.5f}{'N' if s.lat >= 0 else 'S'}" if math.isfinite(s.lat) else "      ---"
    lon = f"{abs(s.lon) * DEG:10.5f}{'E' if s.lon >= 0 else 'W'}" if math.isfinite(s.lon) else "       ---"

    def f(x: float, fmt: str) -> str:
        return fmt % x if math.isfinite(x) else "---"

    return (f"t {s.t:8.1f}  {s.status:9s} roll {f(s.roll * DEG, '%6.2f')} pitch {f(s.pitch * DEG, '%6.2f')} "
            f"hdg {f(s.heading * DEG, '%6.2f')} heave {f(s.heave, '%5.2f')} m  {lat} {lon} q{s.quality}  "
            f"nmea {nmea_ok} ok/{nmea_bad} bad")


class Daemon:
    def __init__(self, cfg: config_mod.Config, duration_s: float | None = None,
                 stdout: TextIO | None = None, stderr: TextIO | None = None,
                 stop: threading.Event | None = None) -> None:
        self.cfg = cfg
        self.duration_s = duration_s
        self.stdout = stdout or sys.stdout
        self.stderr = stderr or sys.stderr
        self.stop = stop or threading.Event()
        for o in cfg.output:
            check_section(o)
        self.health: dict = {}
        self.snapshot: Snapshot | None = None       # the last solution epoch, after run()
        self._link: ZenohLink | None = None         # [zenoh]: publications, queryables, liveliness

    def _install_signals(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: self.stop.set())

    def run(self) -> int:
        self._install_signals()
        cfg = self.cfg
        cal_path = config_mod.calibration_path(cfg)
        calibration = calfile.load_calibration(cal_path) if cal_path else None
        source: SimulatorSource | LiveSource = LiveSource(cfg) if cfg.input else SimulatorSource(cfg.source)
        cfg = source.adjust_config(cfg)
        proc = Processor(cfg, calibration, smoother="process")     # gtsam holds the GIL: own process
        if proc.gnss is not None and not cfg.source.realtime:
            proc.gnss.wait_s = 5.0        # not paced by the wall clock: keep the replay-identical schedule
        stepper = NavStepper(proc)
        decoder, assembler = NmeaDecoder(), NmeaGnssAssembler()
        publisher = Publisher(cfg.output, self.stdout)
        writer = self._solution_writer()
        self._link = ZenohLink(cfg) if cfg.zenoh.enabled else None
        if self._link:
            self._link.start()
        log.info("effective configuration: %s", config_mod.effective(cfg))
        tty = self.stderr.isatty()
        wall0, t0 = time.monotonic(), None
        last_status = last_health = -math.inf
        tick = source.block_s if isinstance(source, SimulatorSource) else LIVE_STEP_S
        source.start()
        try:
            while not self.stop.is_set():
                block = source.next_block()
                events = list(block.records)
                for t, text in block.lines:
                    events.extend(assembler.feed(decoder.decode(text, t)))
                sol = stepper.push(block.imu, events)
                if writer and sol is not None:
                    writer.write(sol)
                s = proc.snapshot
                if block.imu is not None and block.imu.t.size:
                    t0 = float(block.imu.t[0]) if t0 is None else t0
                publisher.publish(s, tuple(getattr(proc.mru, "bias_b", (math.nan,) * 3)))
                if self._link:
                    self._link.push(sol, s, self.health)
                now = time.monotonic()
                if now - last_status >= cfg.log.status_interval_s:
                    last_status = now
                    ok, bad = self._nmea_counts(decoder, source)
                    line = status_line(s, ok, bad)
                    self.stderr.write(("\r" + line + "\033[K") if tty else (line + "\n"))
                    self.stderr.flush()
                if now - last_health >= HEALTH_LOG_INTERVAL_S or self.stop.is_set():
                    last_health = now
                    self._log_health(source, publisher)
                if self.duration_s is not None:
                    elapsed = (now - wall0) if source.live else (s.t - t0 if t0 is not None else 0.0)
                    if elapsed >= self.duration_s:
                        break
                if source.live:
                    self.stop.wait(max(0.0, tick - (time.monotonic() - now)))
                elif cfg.source.realtime and t0 is not None:
                    lag = wall0 + (s.t - t0) / cfg.source.speedup - time.monotonic()
                    if lag > 0:
                        self.stop.wait(lag)
        finally:
            self.snapshot = proc.snapshot
            proc.close()
            source.close()
            publisher.close()
            if self._link:
                self._link.close()
            if writer:
                writer.close()
            if tty:
                self.stderr.write("\n")
            self._log_health(source, publisher)
            log.info("stopped at t=%.2f s; counters %s; outputs %s", proc.snapshot.t, proc.snapshot.counters,
                     [(p.describe(), p.sent, p.dropped) for p in publisher.ports])
        return 0

    @staticmethod
    def _nmea_counts(decoder: NmeaDecoder, source: SimulatorSource | LiveSource) -> tuple[int, int]:
        """(accepted, rejected) NMEA sentences: the simulator's decoder, or every live input's."""
        if not source.live:
            return decoder.counts.get("accepted", 0), decoder.total - decoder.counts.get("accepted", 0)
        ok = bad = 0
        for inp in source.health()["inputs"].values():
            counts = inp.get("sentences", {})
            ok += counts.get("accepted", 0)
            bad += sum(counts.values()) - counts.get("accepted", 0)
        return ok, bad

    def _log_health(self, source: SimulatorSource | LiveSource, publisher: Publisher) -> None:
        """Refresh :attr:`health` (inputs, recording, outputs: sent/dropped) and log it."""
        self.health = {**source.health(), "outputs": publisher.health()}
        if self._link:
            self.health["zenoh"] = self._link.health()
        log.info("health: %s", self.health)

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
