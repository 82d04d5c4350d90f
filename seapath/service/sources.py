"""Sensor sources for ``seapath run``: the built-in simulator, or the configured inputs.

Problem: the daemon loop takes one block of sensor data per step, whatever
the sensors are, and must never wait for a sensor. Two sources give it that:

* :class:`SimulatorSource` (no ``[[input]]`` configured): the vessel simulator
  gives IMU blocks and time-tagged NMEA lines directly, paced by the daemon.
* :class:`LiveSource`: one reader thread per ``[[input]]`` (serial, UDP, TCP,
  file; :mod:`seapath.io.transports`) fills a bounded queue; each step drains
  every queue without blocking, records the chunks raw
  (:mod:`seapath.service.recording`) and passes them through the deterministic
  :class:`~seapath.io.inputs.InputPipeline`.

:class:`SimulatorEmitter` is the other end of a live installation for tests
and demonstrations: it runs the simulator and writes raw IMU frames and NMEA
lines to file descriptors or sockets (e.g. a pseudo-terminal master), so
``seapath run`` can be exercised with a serial IMU at 115200 Bd, 200 Hz.
"""
from __future__ import annotations

import gc
import logging
import math
import os
import queue
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Protocol

from seapath.config import Config, ConfigError, InputSection, SourceSection
from seapath.io.imu_frame import ImuFrameEncoder, datagram_is_frames
from seapath.io.inputs import InputPipeline
from seapath.io.nmea_in import NmeaDecoder
from seapath.io.nmea_frame import datagram_is_sentences
from seapath.io.transports import (DATA, PARITY, FileReader, InputReader, SerialReader, TcpClientReader, TcpServerReader,
                                   UdpReader)
from seapath.service.health import PipelineFeed, SolutionHealth, feed_records, last_arrivals
from seapath.service.processor import ImuArrays
from seapath.service.recording import RecordingWriter, config_record, gnss_inputs, imu_arrays, input_specs
from seapath.sim.scenarios import SCENARIOS
from seapath.sim.simulator import LiveSimulator

log = logging.getLogger(__name__)


@dataclass
class SourceBlock:
    """One step of sensor data: IMU samples (None: none arrived), NMEA lines to decode, records."""

    imu: ImuArrays | None
    lines: list[tuple[float, str]] = field(default_factory=list)
    records: list[Any] = field(default_factory=list)
    t_rx_imu: float = float("nan")      # host time the oldest IMU chunk of the step arrived (live inputs)
    t_rx_last: dict[str, float] = field(default_factory=dict)   # per input name: its newest chunk's arrival


class Source(Protocol):
    """What the daemon loop needs of its sensors; the simulator and the configured inputs alike.

    ``live``: paced by real sensors on the host clock (latency is measured, the loop sleeps
    until data come); the simulator runs on sensor time. ``recorder``: the raw recording, if
    any. ``imu_ready``: set when IMU data arrive (it ends a wait for the smoother early).
    """

    live: bool
    recorder: RecordingWriter | None
    imu_ready: threading.Event | None

    def adjust_config(self, cfg: Config) -> Config: ...
    def start(self) -> None: ...
    def wait(self, timeout_s: float) -> bool: ...
    def next_block(self) -> SourceBlock: ...
    def records_after_telegrams(self) -> list[Any]: ...

    def health_clock(self, sensor_time: Callable[[], float]) -> Callable[[], float]:
        """The clock of the health states: the host's at each step's drain, or sensor time."""

    def feed_health(self, states: SolutionHealth, block: SourceBlock, events: list[Any],
                    smoother_unhealthy: int) -> None:
        """Tell the sensors' state machines what this step brought."""

    def realtime_threads(self) -> list[tuple[str, int]]:
        """The threads real-time scheduling applies to: (name, native id; 0 = the loop)."""

    def imu_arrival(self, block: SourceBlock) -> tuple[float, float]:
        """Host times the oldest and the newest IMU chunk of the step arrived (nan: not live)."""

    def nmea_counts(self, decoder: NmeaDecoder) -> tuple[int, int]:
        """(accepted, rejected) NMEA sentences so far."""

    def health(self) -> dict[str, Any]: ...
    def close(self) -> None: ...


class SimulatorSource:
    """The built-in simulator, read in blocks of ``block_s`` seconds of sensor time."""

    live = False
    recorder = None
    imu_ready = None

    def __init__(self, section: SourceSection, block_s: float = 0.05) -> None:
        if section.scenario not in SCENARIOS:
            raise ConfigError(f"[source] scenario: expected one of {', '.join(SCENARIOS)}, "
                              f"found {section.scenario!r}")
        self.sim = LiveSimulator(section.scenario, seed=section.seed)
        self.scenario = self.sim.scenario
        self.block_s = block_s

    def adjust_config(self, cfg: Config) -> Config:
        """The simulated installation: lever arms, start latitude and geoid of the scenario."""
        s = self.scenario
        vessel = replace(cfg.vessel, lever_arm_imu_to_cg_m=tuple(s.lever_imu_to_cg_b),
                         lever_arm_imu_to_antenna_m=tuple(s.lever_imu_to_antenna_b),
                         initial_latitude_deg=s.start_lat_deg)
        aiding = replace(cfg.aiding, geoid_separation_m=s.geoid_sep_m)
        log.info("simulator scenario %s (seed %d): %s; lever arms IMU->CG %s m, IMU->antenna %s m",
                 s.name, s.seed, s.description, vessel.lever_arm_imu_to_cg_m, vessel.lever_arm_imu_to_antenna_m)
        return replace(cfg, vessel=vessel, aiding=aiding)

    def start(self) -> None:
        pass

    def wait(self, timeout_s: float) -> bool:
        """Never waits: the next block is made when asked for."""
        return True

    def health_clock(self, sensor_time: Callable[[], float]) -> Callable[[], float]:
        return sensor_time          # perhaps faster than real time: health on sensor time

    def feed_health(self, states: SolutionHealth, block: SourceBlock, events: list[Any],
                    smoother_unhealthy: int) -> None:
        feed_records(states, block.imu.t if block.imu is not None else None, events)

    def realtime_threads(self) -> list[tuple[str, int]]:
        return []

    def imu_arrival(self, block: SourceBlock) -> tuple[float, float]:
        return math.nan, math.nan

    def nmea_counts(self, decoder: NmeaDecoder) -> tuple[int, int]:
        """The counts of the loop's decoder, which decodes the simulator's lines."""
        accepted = decoder.counts.get("accepted", 0)
        return accepted, decoder.total - accepted

    def next_block(self) -> SourceBlock:
        b = self.sim.next_block(self.block_s)
        return SourceBlock(ImuArrays(b.t, b.dtheta, b.dv, b.temperature, b.mag), b.nmea)

    def records_after_telegrams(self) -> list[Any]:
        """Nothing: the simulator's lines come with its block (decoded before the push)."""
        return []

    def health(self) -> dict[str, Any]:
        return {}

    def close(self) -> None:
        pass


def make_reader(section: InputSection, name: str, clock: Callable[[], float] = time.monotonic,
                frames: bool = False) -> InputReader:
    """The reader thread of one ``[[input]]`` section (not started); ``frames``: it speaks the
    raw IMU frame protocol (else NMEA), which sets the UDP reader's test of a datagram."""
    kw: dict[str, Any] = dict(queue_chunks=section.queue_chunks, reconnect_s=section.reconnect_interval_s,
                              clock=clock)
    where = f"[[input]] {name}"
    if section.kind == "serial":
        if not section.path:
            raise ConfigError(f"{where}: kind serial needs path (the device)")
        flow = section.flow_control
        return SerialReader(name, section.path, section.baud, section.data_bits, PARITY[section.parity],
                            section.stop_bits, flow == "rtscts", flow == "xonxoff",
                            "" if section.pps_line == "none" else section.pps_line, section.pps_edge, **kw)
    if section.pps_line != "none":
        raise ConfigError(f"{where}: pps_line needs kind serial, found kind {section.kind}")
    if section.kind == "udp":
        return UdpReader(name, section.address, section.port, section.multicast_group,
                         section.multicast_interface, accept=datagram_is_frames if frames else datagram_is_sentences,
                         **kw)
    if section.kind == "tcp_client":
        if not section.port:
            raise ConfigError(f"{where}: kind tcp_client needs port")
        return TcpClientReader(name, section.address, section.port, **kw)
    if section.kind == "tcp_server":
        return TcpServerReader(name, section.address, section.port, **kw)
    if not section.path:
        raise ConfigError(f"{where}: kind file needs path")
    return FileReader(name, section.path, section.follow, rate_bytes_per_s=section.rate_bytes_per_s, **kw)


# At most this much of one input is decoded in one loop step (at least one chunk): a flood on
# one input (a stream of sync pairs costs the frame decoder 0.2 us a byte) cannot stop the
# 200 Hz loop; the rest waits in the reader's bounded queue (which counts what it must drop).
# 4 KiB a step is 800 kB/s an input at 200 steps/s, twenty times a 2 kHz IMU.
STEP_BYTES = 4096


class LiveSource:
    """The configured inputs: reader threads, raw recording, the input pipeline (module doc)."""

    live = True

    def __init__(self, cfg: Config, clock: Callable[[], float] = time.monotonic,
                 record: bool | None = None) -> None:
        specs = input_specs(cfg)
        names = [s.name for s in specs]
        if len(set(names)) != len(names):
            raise ConfigError(f"[[input]] name: expected distinct names, found {names}")
        try:
            self.pipeline = InputPipeline(specs)
        except ValueError as e:
            raise ConfigError(f"[[input]] role: {e}") from None
        self.clock = clock
        self.readers = [make_reader(sec, spec.name, clock, spec.frames) for sec, spec in zip(cfg.input, specs)]
        self._feed: PipelineFeed | None = None
        self._gnss_inputs = gnss_inputs(cfg)
        record = cfg.recording.enabled if record is None else record
        header = {"format": 1, "inputs": [s.__dict__ for s in specs], "config": config_record(cfg),
                  "applies": True}        # APPLY records: where the smoother's answers were applied
        self.recorder = RecordingWriter(cfg.log.directory, header, cfg.recording) if record else None
        self._unrecorded: tuple[float, list] | None = None     # the last drain, until after its telegrams
        self.steps = 0
        self.t_step = float("nan")          # host time of the last step (the health clock, recorded in the tick)
        self.data_ready = threading.Event()
        self.imu_ready = threading.Event()  # the IMU's data only: it ends the wait for the smoother
        for i, r in enumerate(self.readers):
            r.wakeup = _BothEvents(self.data_ready, self.imu_ready) if i == self.pipeline.imu_index \
                else self.data_ready

    def adjust_config(self, cfg: Config) -> Config:
        return cfg

    def start(self) -> None:
        for r in self.readers:
            r.start()

    def wait(self, timeout_s: float) -> bool:
        """Block until some input queued data or ``timeout_s`` passed; True if data are waiting."""
        ready = self.data_ready.wait(timeout_s)
        self.data_ready.clear()
        return ready

    def health_clock(self, sensor_time: Callable[[], float]) -> Callable[[], float]:
        """The host clock at each step's drain (recorded in the tick: a replay gets the same states)."""
        return lambda: self.t_step

    def feed_health(self, states: SolutionHealth, block: SourceBlock, events: list[Any],
                    smoother_unhealthy: int) -> None:
        """From the input pipeline's counts, dated by their arrival (:class:`PipelineFeed`)."""
        if self._feed is None:
            self._feed = PipelineFeed(states, self._gnss_inputs)
        self._feed.step(self.t_step, self.pipeline.activity(), block.t_rx_last, smoother_unhealthy)

    def realtime_threads(self) -> list[tuple[str, int]]:
        """The loop (the calling thread) and the IMU reader, whose receive stamp starts the latency."""
        imu = self.readers[self.pipeline.imu_index]
        return [("loop", 0)] + ([(f"input {imu.name}", imu.native_id)] if imu.native_id else [])

    def imu_arrival(self, block: SourceBlock) -> tuple[float, float]:
        imu_name = self.readers[self.pipeline.imu_index].name
        return block.t_rx_imu, block.t_rx_last.get(imu_name, math.nan)

    def nmea_counts(self, decoder: NmeaDecoder) -> tuple[int, int]:
        """Every live input's sentence counts (each input decodes its own)."""
        ok = bad = 0
        for inp in self.health()["inputs"].values():
            counts = inp.get("sentences", {})
            ok += counts.get("accepted", 0)
            bad += sum(counts.values()) - counts.get("accepted", 0)
        return ok, bad

    def next_block(self) -> SourceBlock:
        """Everything received since the last call (never blocks)."""
        now = self.clock()
        self.imu_ready.clear()             # set again by IMU data that come after this drain
        chunks = [(i, c) for i, r in enumerate(self.readers) for c in r.drain(max_bytes=STEP_BYTES)]
        self._record()                     # the last step's, if records_after_telegrams() was not called
        if self.recorder is not None:
            self._unrecorded = (now, chunks)   # recorded after the telegrams, in order (records_after_telegrams)
        out = self.pipeline.step(chunks, defer_text=True)   # NMEA: records_after_telegrams()
        self.steps += 1
        imu = self.pipeline.imu_index
        t_rx = min((c.t_rx for i, c in chunks if i == imu and c.kind == DATA), default=float("nan"))
        self.t_step = now
        last = last_arrivals(chunks, [r.name for r in self.readers])
        return SourceBlock(imu_arrays(out.imu), [], out.records, t_rx, last)

    def records_after_telegrams(self) -> list[Any]:
        """The records of the NMEA inputs' chunks drained by the last :meth:`next_block`.

        Decoded after the step's telegrams: a GNSS epoch's lines (0.3 ms of decoding)
        come with an IMU sample, and the sample's telegram need not wait for them; nor for
        the raw recording of the step's chunks, queued here too.
        """
        self._record()
        return self.pipeline.step_text()

    def _record(self) -> None:
        if self._unrecorded is not None:
            now, chunks = self._unrecorded
            self._unrecorded = None
            self.recorder.write_tick(now, chunks)   # type: ignore[union-attr]

    def health(self) -> dict[str, Any]:
        decoded = self.pipeline.health()
        inputs = {r.name: {**r.health(), **decoded.get(r.name, {})} for r in self.readers}
        out: dict[str, Any] = {"inputs": inputs, "pipeline": decoded["pipeline"]}
        if self.recorder is not None:
            out["recording"] = self.recorder.health()
        return out

    def close(self) -> None:
        for r in self.readers:
            r.stop()
        self._record()
        if self.recorder is not None:
            self.recorder.close()


class _BothEvents:
    """Sets two events (an input reader's ``wakeup``: any data, and IMU data)."""

    def __init__(self, a: threading.Event, b: threading.Event) -> None:
        self.a, self.b = a, b

    def set(self) -> None:
        self.b.set()
        self.a.set()


class SimulatorEmitter:
    """Run the simulator and send its sensors as bytes: raw IMU frames and NMEA lines.

    ``imu_write`` / ``nmea_write`` take bytes (``os.write`` on a pty master,
    ``sock.sendall``, ...); a write that fails (an unplugged line) is counted
    and the data are lost, as on a real cable. ``speedup`` > 1 runs faster than
    real time; each IMU frame is written at its own sensor time.
    """

    def __init__(self, imu_write: Callable[[bytes], Any], nmea_write: Callable[[bytes], Any] | None = None,
                 scenario: str = "transit", seed: int = 1, speedup: float = 1.0,
                 block_s: float = 0.05, sensor_time0_s: float = 100.0) -> None:
        self.sim = LiveSimulator(scenario, seed=seed)
        self.imu_write, self.nmea_write = imu_write, nmea_write
        self.speedup, self.block_s = speedup, block_s
        self.encoder = ImuFrameEncoder()
        self.t_offset = sensor_time0_s - self.sim.scenario.t0_s
        self.frames = self.lines = self.write_errors = 0
        self.t = float("nan")              # simulator time of the last frame written (sensor time - t_offset)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self.run, name="sim-emitter", daemon=True)

    def start(self) -> "SimulatorEmitter":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _send(self, write: Callable[[bytes], Any], data: bytes) -> bool:
        try:
            write(data)
            return True
        except OSError:
            self.write_errors += 1
            return False

    LOOKAHEAD_BLOCKS = 3

    def run(self, duration_s: float | None = None, premake: bool = False) -> None:
        """Write frames and lines at their sensor times until ``duration_s`` or :meth:`stop`.

        The simulator makes its blocks a few ahead in a thread of its own: made on the
        spot, each block's first frame came late by the time to make it (several ms,
        more on a busy machine), and a real IMU has no such gaps. With ``premake`` all
        of ``duration_s`` is made before the first frame goes out, so that while
        writing the emitter takes almost no CPU (benchmarks.latency: the sensors stand
        for other machines).
        """
        if premake:
            if duration_s is None:
                raise ValueError("premake needs duration_s")
            made: queue.Queue = queue.Queue()
            t_first = None
            while not self._stop.is_set():
                b = self.sim.next_block(self.block_s)
                made.put(b)
                t_first = float(b.t[0]) if t_first is None else t_first
                if float(b.t[-1]) - t_first >= duration_s:
                    break
            gc.collect()
            gc.freeze()      # the made blocks are never scanned again: no long collection while writing
            self._write_blocks(made, duration_s)
            return
        ahead: queue.Queue = queue.Queue(maxsize=self.LOOKAHEAD_BLOCKS)
        done = threading.Event()

        def make() -> None:
            while not (done.is_set() or self._stop.is_set()):
                b = self.sim.next_block(self.block_s)
                while not (done.is_set() or self._stop.is_set()):
                    try:
                        ahead.put(b, timeout=0.05)
                        break
                    except queue.Full:
                        pass

        maker = threading.Thread(target=make, name="sim-emitter-maker", daemon=True)
        maker.start()
        try:
            self._write_blocks(ahead, duration_s)
        finally:
            done.set()
            maker.join(timeout=5.0)

    def _write_blocks(self, ahead: "queue.Queue[Any]", duration_s: float | None) -> None:
        wall0, t0 = math.nan, None
        while not self._stop.is_set():
            try:
                b = ahead.get(timeout=0.05)
            except queue.Empty:
                continue
            if t0 is None:
                wall0, t0 = time.monotonic(), float(b.t[0])
            lines = list(b.nmea)
            for k in range(b.t.size):
                t = float(b.t[k])
                self._pace(wall0, t - t0)
                self.t = t
                frame = self.encoder.encode(t + self.t_offset, b.dtheta[k], b.dv[k], float(b.temperature[k]),
                                            b.mag[k])
                self.frames += self._send(self.imu_write, frame)
                while lines and lines[0][0] <= t and self.nmea_write is not None:
                    self.lines += self._send(self.nmea_write, (lines.pop(0)[1] + "\r\n").encode("ascii"))
            if duration_s is not None and float(b.t[-1]) - t0 >= duration_s:
                break

    def _pace(self, wall0: float, dt_sensor: float) -> None:
        lag = wall0 + dt_sensor / self.speedup - time.monotonic()
        if lag > 0.0005:
            self._stop.wait(lag)


def fd_writer(fd: int) -> Callable[[bytes], None]:
    """A writer for :class:`SimulatorEmitter` that writes all of ``data`` to a file descriptor."""
    def write(data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(fd, view)
            view = view[n:]
    return write
