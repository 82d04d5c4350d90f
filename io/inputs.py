"""The input pipeline: received chunks in, IMU samples and time-tagged aiding records out.

Problem: the live daemon and ``seapath replay --recording`` must turn the same
bytes into the same navigation input, bit for bit. Everything that depends on
the bytes and their receive times, and on nothing else, lives here: frame and
line decoding, the sensor/host clock offset, time tags, UTC with 1PPS, the
role filter. The reader threads (:mod:`seapath.io.transports`) only stamp
and queue; the recording stores the chunks in the order this pipeline
consumed them.

Assumptions:

* Exactly one input has the role ``imu`` and speaks the raw IMU frame
  protocol (:mod:`seapath.io.imu_frame`); its sensor clock is the navigation
  time base. A ``magnetometer`` input speaks the same protocol (INERTIAL_ABSENT
  set); its latest field reading, if under ``mag_hold_s`` old, fills IMU
  samples that have none. Both boards are assumed mounted in the IMU axes.
* NMEA inputs (gnss, heading, speedlog) carry no usable sensor time: a line's
  time tag is the receive time of the chunk that completed it, mapped to IMU
  sensor time through :class:`~seapath.io.timebase.ClockOffset`. Lines that
  arrive before the first IMU frame cannot be placed and are counted
  (``before_imu_time``), not decoded.
* Each role passes only its records: gnss -> fixes, course, UTC, GST,
  dual-antenna heading; heading -> heading, rate of turn; speedlog -> speed
  log. Others are counted ``not_for_role``.
* IMU frames with a fault bit (GYRO_FAULT, ACCEL_FAULT, INERTIAL_ABSENT) are
  not navigated on (``imu_fault_frames``); the processor sees the gap.
* A frame input's clock that goes back (the unit restarted) is rebased to
  continue from its receive time (``imu_time_rebased``), so navigation goes on.
* 1PPS edges (``pps`` chunks of a gnss input) sharpen the UTC mapping
  (:class:`~seapath.io.timebase.UtcClock`).
"""
from __future__ import annotations

import dataclasses
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Iterable

import numpy as np

from seapath.fusion.types import CourseOverGround, GnssFix, Heading, SpeedLog, UtcTime
from seapath.io.imu_frame import FAULTS, FrameResult, ImuFrameDecoder
from seapath.io.nmea_in import NmeaDecoder, NmeaGnssAssembler, TagSequenceMonitor
from seapath.io.nmea_records import Decoded, GnssErrorStats, RateOfTurn
from seapath.io.streams import LineSplitter
from seapath.io.timebase import ClockOffset, UtcClock
from seapath.io.transports import DATA, PPS, Chunk

_FAULT_BITS = int(FAULTS)     # an int: enum.Flag's & costs microseconds per frame
_NOT_BAD = frozenset({"accepted", "unknown_sentence", "ignored"})
ROLES = ("imu", "gnss", "heading", "speedlog", "magnetometer")
FRAME_ROLES = ("imu", "magnetometer")
ROLE_RECORDS: dict[str, tuple[type, ...]] = {
    "gnss": (GnssFix, CourseOverGround, UtcTime, GnssErrorStats, Heading),
    "heading": (Heading, RateOfTurn),
    "speedlog": (SpeedLog,),
}
ROLE_PRIMARY = {"gnss": GnssFix, "heading": Heading, "speedlog": SpeedLog}   # what makes a role's health


@dataclass(frozen=True)
class InputSpec:
    """What the pipeline needs to know of one input."""

    name: str
    role: str
    protocol: str = "auto"          # "auto", "nmea" or "imu_frame"
    datagrams: bool = False         # each chunk is a complete message (UDP)

    @property
    def frames(self) -> bool:
        return self.protocol == "imu_frame" or (self.protocol == "auto" and self.role in FRAME_ROLES)


@dataclass
class ImuBlock:
    """IMU samples of one step: ``t`` (N,) [s], ``dtheta``/``dv`` (N, 3), ``temperature`` (N,), ``mag`` (N, 3) [T]."""

    t: np.ndarray
    dtheta: np.ndarray
    dv: np.ndarray
    temperature: np.ndarray
    mag: np.ndarray


@dataclass
class StepOutput:
    imu: ImuBlock | None
    records: list[Any] = field(default_factory=list)


class _FrameInput:
    def __init__(self, spec: InputSpec) -> None:
        self.spec = spec
        self.decoder = ImuFrameDecoder()
        self.clock = ClockOffset()
        self.good = 0                       # samples (or field readings) passed on
        self.faults = 0                     # frames with a fault bit
        self.rebase_s = 0.0                 # added to the sensor time after a restart of its clock
        self.t_last = -math.inf             # the latest (rebased) frame time

    def activity(self) -> tuple[int, int]:
        """(good, bad) messages so far: bad are rejected or faulted frames."""
        rejected = sum(v for k, v in self.decoder.counts.items() if k != "accepted")
        return self.good, rejected + self.faults

    def health(self) -> dict[str, Any]:
        c = self.clock
        return {"frames": dict(self.decoder.counts), **self.decoder.stats,
                "clock_offset_s": c.offset, "latency_s": c.latency_s, "latency_jitter_s": c.jitter_s,
                "clock_resets": c.resets}


class _NmeaInput:
    def __init__(self, spec: InputSpec) -> None:
        self.spec = spec
        self.lines = LineSplitter()
        self.decoder = NmeaDecoder()
        self.assembler = NmeaGnssAssembler()
        self.tags = TagSequenceMonitor()
        self.good = 0                       # the role's primary records passed on (ROLE_PRIMARY)

    def activity(self) -> tuple[int, int]:
        """(good, bad) messages so far: bad are rejected sentences (checksum, invalid data, ...);
        sentences we do not use (unknown or ignored types, e.g. GSV) are neither."""
        rejected = sum(v for k, v in self.decoder.counts.items() if k not in _NOT_BAD)
        return self.good, rejected

    def health(self) -> dict[str, Any]:
        lost = sum(self.tags.lost.values())
        return {"sentences": dict(self.decoder.counts), "overlong_lines": self.lines.overlong,
                "tag_lost": lost}


class InputPipeline:
    """Deterministic: the same ``step`` calls give the same outputs (see module doc)."""

    def __init__(self, specs: Iterable[InputSpec], mag_hold_s: float = 1.0) -> None:
        self.specs = list(specs)
        imu = [i for i, s in enumerate(self.specs) if s.role == "imu"]
        if len(imu) != 1 or not self.specs[imu[0]].frames:
            raise ValueError(f"expected exactly one input with role imu speaking imu_frame, found {len(imu)}")
        self.imu_index = imu[0]
        self.inputs = [(_FrameInput(s) if s.frames else _NmeaInput(s)) for s in self.specs]
        self.utc = UtcClock()
        self.mag_hold_s = mag_hold_s
        self._mag: tuple[float, tuple[float, float, float]] | None = None
        self.counts: Counter[str] = Counter()
        self._held: list[tuple[int, Chunk]] = []      # text and PPS chunks of a step(defer_text=True)

    @property
    def imu_clock(self) -> ClockOffset:
        return self.inputs[self.imu_index].clock  # type: ignore[union-attr]

    def step(self, chunks: Iterable[tuple[int, Chunk]], defer_text: bool = False) -> StepOutput:
        """Consume chunks in the given order; return the IMU samples and records they complete.

        ``defer_text``: consume only the frame inputs' chunks now and hold the others
        (NMEA lines, 1PPS) for :meth:`step_text`, which the daemon calls after the
        step's telegrams; a replay of its recording makes the same two calls.
        """
        samples: list[Any] = []
        records: list[Any] = []
        for index, chunk in chunks:
            inp = self.inputs[index]
            if isinstance(inp, _FrameInput):
                self._frames(inp, chunk, samples)
            elif defer_text:
                self._held.append((index, chunk))
            else:
                self._text(inp, chunk, records)
        return StepOutput(self._block(samples), records)

    def step_text(self) -> list[Any]:
        """The records of the chunks held by the last ``step(..., defer_text=True)``, in their order."""
        records: list[Any] = []
        held, self._held = self._held, []
        for index, chunk in held:
            self._text(self.inputs[index], chunk, records)
        return records

    def _text(self, inp: Any, chunk: Chunk, records: list[Any]) -> None:
        if chunk.kind == PPS:
            self._pps(inp, chunk)
        elif chunk.kind == DATA:
            self._lines(inp, chunk, records)

    # ---------------------------------------------------------------- IMU frames
    def _frames(self, inp: _FrameInput, chunk: Chunk, samples: list[Any]) -> None:
        for item in inp.decoder.feed(chunk.data, chunk.t_rx):
            if not isinstance(item, FrameResult):
                continue
            f = self._rebased(inp, item)
            inp.clock.update(f.t, item.t_rx)
            if inp.spec.role == "magnetometer":
                if math.isfinite(f.mag[0]) and math.isfinite(inp.clock.offset):
                    self._mag = (self.imu_clock.to_sensor(inp.clock.to_host(f.t)), f.mag)
                    inp.good += 1
                continue
            if f.status & _FAULT_BITS:
                self.counts["imu_fault_frames"] += 1
                inp.faults += 1
                continue
            inp.good += 1
            samples.append(f)

    def _rebased(self, inp: _FrameInput, item: FrameResult) -> Any:
        """The frame on the input's continuous time base.

        A sensor clock that goes back by more than the clock estimator's ``reset_s``
        (the unit restarted) would stop navigation until it passed its old time again:
        from such a frame on, the input's times are shifted so that they continue from
        the receive time through the last clock offset (counted, ``imu_time_rebased``).
        """
        f = item.frame
        t = f.t + inp.rebase_s
        if t < inp.t_last - inp.clock.reset_s:
            host_to_sensor = item.t_rx - inp.clock.offset if math.isfinite(inp.clock.offset) else inp.t_last
            inp.rebase_s += max(host_to_sensor, inp.t_last + 1e-3) - t
            t = f.t + inp.rebase_s
            self.counts["imu_time_rebased" if inp.spec.role == "imu" else "frame_time_rebased"] += 1
        inp.t_last = max(inp.t_last, t)
        return f if inp.rebase_s == 0.0 else dataclasses.replace(f, t=t)

    def _block(self, frames: list[Any]) -> ImuBlock | None:
        if not frames:
            return None
        t = np.array([f.t for f in frames])
        mag = np.array([f.mag for f in frames])
        if self._mag is not None:
            t_mag, m = self._mag
            fill = np.isnan(mag[:, 0]) & (t - t_mag < self.mag_hold_s)
            mag[fill] = m
        return ImuBlock(t, np.array([f.dtheta for f in frames]), np.array([f.dv for f in frames]),
                        np.array([f.temperature for f in frames]), mag)

    # ---------------------------------------------------------------- NMEA
    def _pps(self, inp: Any, chunk: Chunk) -> None:
        if inp.spec.role != "gnss" or not math.isfinite(self.imu_clock.offset):
            self.counts["pps_unused"] += 1
            return
        self.utc.pps(self.imu_clock.to_sensor(chunk.t_rx))

    def _lines(self, inp: _NmeaInput, chunk: Chunk, records: list[Any]) -> None:
        lines = inp.lines.feed(chunk.data, end_of_message=inp.spec.datagrams)
        if not math.isfinite(self.imu_clock.offset):
            self.counts["before_imu_time"] += len(lines)
            return
        t = self.imu_clock.to_sensor(chunk.t_rx)
        allowed = ROLE_RECORDS.get(inp.spec.role, ())
        for line in lines:
            result = inp.decoder.decode(line, t)
            if isinstance(result, Decoded):
                inp.tags.update(result.tags)
            for rec in inp.assembler.feed(result):
                if not isinstance(rec, allowed):
                    self.counts["not_for_role"] += 1
                elif isinstance(rec, UtcTime):
                    records.append(self.utc.utc(rec))
                else:
                    inp.good += isinstance(rec, ROLE_PRIMARY[inp.spec.role])
                    records.append(rec)

    def activity(self) -> dict[str, tuple[int, int]]:
        """Per input name: (good, bad) message counts so far (for the health states)."""
        return {s.name: inp.activity() for s, inp in zip(self.specs, self.inputs)}

    def health(self) -> dict[str, Any]:
        out = {s.name: inp.health() for s, inp in zip(self.specs, self.inputs)}
        out["pipeline"] = {**self.counts, **self.utc.counts, "pps_sentence_latency_s": self.utc.sentence_latency_s}
        return out
