"""``seapath run``: the navigation daemon.

Without a configuration it runs the built-in vessel simulator as its sensor
source at real time, writes telegrams to stdout and a live one-line status to
stderr. The loop, per block of sensor data (50 ms by default):

1. take the next block from the source: IMU arrays plus time-tagged NMEA lines;
2. decode the NMEA (counted rejections, never fatal) into typed records;
3. push both through the :class:`~seapath.processor.Processor` (same as replay);
4. emit each output port's telegrams at its rate on the sensor time base;
5. write the solution CSV under ``logs/``; refresh the status line;
6. sleep until wall-clock time catches up with sensor time.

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
from .outputs import OutputPort, open_port
from .processor import Processor, Snapshot
from .solution import SolutionWriter
from .sources import SimulatorSource
from .telegrams import TELEGRAMS, compose

log = logging.getLogger(__name__)
DEG = 180.0 / math.pi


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
            bad = [n for n in o.telegrams if n not in TELEGRAMS]
            if bad:
                raise config_mod.ConfigError(f"[[output]] telegrams: unknown {', '.join(bad)}; "
                                             f"expected some of {', '.join(TELEGRAMS)}")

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
        source = SimulatorSource(cfg.source)
        cfg = source.adjust_config(cfg)
        proc = Processor(cfg, calibration)
        decoder, assembler = NmeaDecoder(), NmeaGnssAssembler()
        ports: list[OutputPort] = [open_port(o, self.stdout) for o in cfg.output]
        next_emit = [math.nan] * len(ports)
        writer = self._solution_writer()
        log.info("effective configuration: %s", config_mod.effective(cfg))
        tty = self.stderr.isatty()
        wall0, t0 = time.monotonic(), None
        last_status = -math.inf
        try:
            while not self.stop.is_set():
                imu, lines = source.next_block()
                events = []
                for t, text in lines:
                    events.extend(assembler.feed(decoder.decode(text, t)))
                sol = proc.push(imu, events)
                if writer:
                    writer.write(sol)
                s = proc.snapshot
                t0 = float(imu.t[0]) if t0 is None else t0
                for i, (port, o) in enumerate(zip(ports, cfg.output)):
                    if not (next_emit[i] <= s.t):
                        next_emit[i] = s.t if math.isnan(next_emit[i]) else next_emit[i]
                    while next_emit[i] <= s.t:
                        port.write(compose(o.telegrams, s, o.talker))
                        next_emit[i] += 1.0 / o.rate_hz
                if time.monotonic() - last_status >= cfg.log.status_interval_s:
                    last_status = time.monotonic()
                    bad = decoder.total - decoder.counts.get("accepted", 0)
                    line = status_line(s, decoder.counts.get("accepted", 0), bad)
                    self.stderr.write(("\r" + line + "\033[K") if tty else (line + "\n"))
                    self.stderr.flush()
                if self.duration_s is not None and s.t - t0 >= self.duration_s:
                    break
                if cfg.source.realtime:
                    lag = wall0 + (s.t - t0) / cfg.source.speedup - time.monotonic()
                    if lag > 0:
                        self.stop.wait(lag)
        finally:
            for p in ports:
                p.close()
            if writer:
                writer.close()
            if tty:
                self.stderr.write("\n")
            log.info("stopped at t=%.2f s; counters %s; outputs %s", proc.snapshot.t, proc.snapshot.counters,
                     [(p.describe(), p.sent, p.dropped) for p in ports])
        return 0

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
