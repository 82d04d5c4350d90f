"""Raw recording of every input, and its replay through the same parsers.

Problem: a survey engineer must be able to reprocess exactly what the sensors
sent, and a developer must be able to reproduce a field problem bit for bit.
So every chunk of bytes the daemon consumed is written, as received and with
its receive time, to rotating files under ``[log] directory``; disk use is
bounded; a full or failing disk is reported and never stops navigation; and
:func:`replay_recording` feeds the chunks through the same
:class:`~seapath.io.inputs.InputPipeline` and
:class:`~seapath.service.processor.Processor` with the same step boundaries, which
gives a solution file identical to the live run's.

File layout (``<directory>/recording-<UTC stamp>/part-00001.sprec``, ...):
a text line ``SEAPATH-RECORDING 1``, one JSON header line (config, inputs,
file index, clock anchors), then records, each
``<u8 type><u16 input><f64 t_rx><u32 length><bytes>`` little-endian (``t_rx`` the
host monotonic clock in seconds, stored bit-exact so that a replay sees the very
same floating-point times as the live run):

* type 1 DATA: bytes from input ``input`` received at host monotonic time ``t_rx_ns``;
* type 2 PPS: a 1PPS edge of input ``input`` (no bytes);
* type 3 TICK: the daemon consumed the chunks before it in one loop step; ``t_rx``
  is the host time of the step (input 0xFFFF);
* type 4 APPLY: where the live run applied the smoother's answers, triples of int64
  ``(settle() call number, batch, the due batch whose wait returned it or -1 for the
  late path)`` (input 0xFFFF, ``t_rx`` 0). The smoother process answers when it can
  (``result_wait_ms`` 0: the loop never waits for it), so the sample an answer lands
  at depends on the machine; a replay runs the smoother inline and applies each answer
  at the recorded call (:meth:`GnssAiding._settle_as_recorded`), which makes the
  replayed solution the live one byte for byte with the default settings. A
  watchdog restart of the smoother (its process died, or it stopped answering) is
  the triple ``(call, -2, 0 died / 1 stuck)``: the replay restarts at that call. Written
  after the step they belong to, so the replay reads one tick ahead.

Assumptions: the writer thread flushes (and fsyncs) at least every
``flush_interval_s`` (<= 1 s); the loop only appends to a bounded memory
buffer (beyond ``max_buffer_bytes`` data are dropped and counted). Rotation at
``max_file_bytes``; when the recordings in the directory exceed
``max_total_bytes`` the oldest parts are deleted (never the one being
written). A replay that starts after deleted parts, or a part cut short by a
crash, is processed as far as it goes, with a warning.
"""
from __future__ import annotations

import dataclasses
import errno
import json
import math
import logging
import os
import struct
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterator

from seapath import config as config_mod
from seapath.calibration import calfile
from seapath.errors import InputFormatError
from seapath.io.inputs import InputPipeline, InputSpec
from seapath.io.transports import DATA, PPS, Chunk
from seapath.outputs.solution import SolutionWriter
from seapath.service import health
from seapath.service.processor import ImuArrays, Processor, RunOptions, SolutionBlock

log = logging.getLogger(__name__)
MAGIC = b"SEAPATH-RECORDING 1\n"
T_DATA, T_PPS, T_TICK, T_APPLY = 1, 2, 3, 4
_APPLY = struct.Struct("<qqq")
NO_INPUT = 0xFFFF
_REC = struct.Struct("<BHdI")
_KIND = {DATA: T_DATA, PPS: T_PPS}
_KIND_OF = {T_DATA: DATA, T_PPS: PPS}


def encode_tick(now: float, chunks: list[tuple[int, Chunk]]) -> bytes:
    """The records of one loop step: its chunks, then a TICK."""
    parts = [_REC.pack(_KIND[c.kind], i, c.t_rx, len(c.data)) + c.data for i, c in chunks]
    parts.append(_REC.pack(T_TICK, NO_INPUT, now, 0))
    return b"".join(parts)


def encode_applies(entries: list[tuple[int, int, int]]) -> bytes:
    """An APPLY record: where the live run applied the smoother's answers (module doc)."""
    body = b"".join(_APPLY.pack(*e) for e in entries)
    return _REC.pack(T_APPLY, NO_INPUT, 0.0, len(body)) + body


def input_specs(cfg: config_mod.Config) -> list[InputSpec]:
    """Pipeline specs of the configured inputs (names default to kind-role-index)."""
    return [InputSpec(s.name or f"{s.kind}-{s.role}-{i}", s.role, s.protocol, s.kind == "udp")
            for i, s in enumerate(cfg.input)]


def build_health(cfg: config_mod.Config, clock: health.Clock) -> health.SolutionHealth:
    """The sensors' state machines: one per ``[[input]]`` (by name), or the simulator's four
    (the daemon; a replay of a recording builds the same, on the recorded tick times)."""
    if not cfg.input:
        return health.sensor_time_health(("gnss", "heading", "speedlog"), clock, health.rules(cfg.health))
    return health.for_inputs(cfg.health, [(spec.name, spec.role) for spec in input_specs(cfg)], clock)


def gnss_inputs(cfg: config_mod.Config) -> list[str]:
    """Names of the inputs with role gnss."""
    return [spec.name for spec in input_specs(cfg) if spec.role == "gnss"]


def config_record(cfg: config_mod.Config) -> dict[str, Any]:
    """The configuration as TOML-shaped data, with the calibration file made absolute."""
    data = {k: v for k, v in dataclasses.asdict(cfg).items() if k != "path"}
    cal = config_mod.calibration_path(cfg)
    if cal is not None:
        data["imu"]["calibration_file"] = str(cal.resolve())
    return data


# ---------------------------------------------------------------- writer

@dataclass
class RecorderStats:
    bytes_written: int = 0
    files: int = 0
    files_deleted: int = 0
    dropped_bytes: int = 0
    write_errors: int = 0
    disk_full: bool = False
    last_error: str = ""


class RecordingWriter:
    """Rotating, bounded, flushed-every-second raw recording (see module doc)."""

    def __init__(self, root: str | Path, header: dict[str, Any], section: config_mod.RecordingSection,
                 opener: Callable[[Path], Any] | None = None) -> None:
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        self.root = Path(root)
        self.directory = self.root / f"recording-{stamp}"
        self.section = section
        self.header = header
        self.opener = opener or (lambda p: open(p, "xb"))
        self.stats = RecorderStats()
        self._buf: list[bytes] = []
        self._buffered = 0
        self._lock = threading.Lock()
        self._file: Any = None
        self._file_bytes = 0
        self._index = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    def write_tick(self, now: float, chunks: list[tuple[int, Chunk]]) -> None:
        """Queue one step's records (never blocks on the disk)."""
        self._queue(encode_tick(now, chunks))

    def write_applies(self, entries: list[tuple[int, int, int]]) -> None:
        """Queue where the smoother's answers were applied, ``(settle call, batch, via)``."""
        if entries:
            self._queue(encode_applies(entries))

    def _queue(self, data: bytes) -> None:
        with self._lock:
            if self._buffered + len(data) > self.section.max_buffer_bytes:
                self.stats.dropped_bytes += len(data)
                return
            self._buf.append(data)
            self._buffered += len(data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10.0)
        self._flush()
        if self._file is not None:
            self._close_file()

    def health(self) -> dict[str, Any]:
        return {"directory": str(self.directory), **dataclasses.asdict(self.stats)}

    def _run(self) -> None:
        while not self._stop.wait(self.section.flush_interval_s):
            self._flush()

    def _flush(self) -> None:
        with self._lock:
            data, self._buf, self._buffered = b"".join(self._buf), [], 0
        if not data:
            return
        try:
            if self._file is None or self._file_bytes >= self.section.max_file_bytes:
                self._rotate()
            self._file.write(data)
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file_bytes += len(data)
            self.stats.bytes_written += len(data)
            if self.stats.disk_full:
                log.warning("recording: writing again after a disk error")
            self.stats.disk_full = False
        except OSError as e:
            self._write_failed(e, len(data))

    def _write_failed(self, e: OSError, n: int) -> None:
        self.stats.dropped_bytes += n
        self.stats.write_errors += 1
        self.stats.last_error = f"{type(e).__name__}: {e}"
        if not self.stats.disk_full:
            what = "disk full" if e.errno in (errno.ENOSPC, errno.EDQUOT) else "write error"
            log.error("recording: %s (%s); navigation continues, raw data are being lost", what, e)
        self.stats.disk_full = True
        if self._file is not None:
            self._close_file()

    def _rotate(self) -> None:
        if self._file is not None:
            self._close_file()
        self.directory.mkdir(parents=True, exist_ok=True)
        self._index += 1
        path = self.directory / f"part-{self._index:05d}.sprec"
        head = dict(self.header, part=self._index, wall_time_utc=time.time(), monotonic_s=time.monotonic())
        blob = MAGIC + json.dumps(head, allow_nan=True).encode() + b"\n"
        self._file = self.opener(path)
        try:
            self._file.write(blob)
            self._file.flush()
        except OSError:
            self._close_file()                   # no header on disk (full): no part; the next flush retries
            self._index -= 1
            path.unlink(missing_ok=True)
            raise
        self._file_bytes = len(blob)
        self.stats.files += 1
        self._enforce_total(path)

    def _close_file(self) -> None:
        f, self._file = self._file, None
        try:
            f.close()
        except OSError as e:
            self.stats.last_error = f"{type(e).__name__}: {e}"

    def _enforce_total(self, current: Path) -> None:
        parts = sorted(self.root.glob("recording-*/part-*.sprec"))
        sizes = {p: p.stat().st_size for p in parts}
        total = sum(sizes.values())
        for p in parts:
            if total <= self.section.max_total_bytes or p == current:
                break
            p.unlink()
            total -= sizes[p]
            self.stats.files_deleted += 1
            log.info("recording: deleted %s to stay within %d bytes", p, self.section.max_total_bytes)


# ---------------------------------------------------------------- reader

@dataclass
class Recording:
    """A recording directory: its header (of the first part) and its ticks."""

    directory: Path
    header: dict[str, Any]
    parts: list[Path]
    warnings: list[str] = field(default_factory=list)
    # settle() call -> [(batch, via)] of the APPLY records read so far (see GnssAiding.script)
    applies: dict[int, list[tuple[int, int]]] = field(default_factory=dict)

    def ticks(self) -> Iterator[tuple[float, list[tuple[int, Chunk]]]]:
        """(step host time, chunks of the step) in recorded order; the APPLY records met on the
        way go into :attr:`applies`."""
        chunks: list[tuple[int, Chunk]] = []
        for part in self.parts:
            for kind, index, t_rx, data in self._records(part):
                if kind == T_TICK:
                    yield t_rx, chunks
                    chunks = []
                elif kind in _KIND_OF:
                    chunks.append((index, Chunk(_KIND_OF[kind], t_rx, data)))
                elif kind == T_APPLY:
                    for settle, seq, via in _APPLY.iter_unpack(data):
                        self.applies.setdefault(settle, []).append((seq, via))

    def _records(self, part: Path) -> Iterator[tuple[int, int, float, bytes]]:
        blob = part.read_bytes()
        pos = blob.index(b"\n", len(MAGIC)) + 1
        while pos + _REC.size <= len(blob):
            kind, index, t_rx, n = _REC.unpack_from(blob, pos)
            end = pos + _REC.size + n
            if end > len(blob) or kind not in (T_DATA, T_PPS, T_TICK, T_APPLY):
                break
            yield kind, index, t_rx, blob[pos + _REC.size:end]
            pos = end
        if pos != len(blob):
            self.warnings.append(f"{part}: cut short at byte {pos} of {len(blob)} (crash or full disk)")


def open_recording(directory: str | Path) -> Recording:
    """Check a recording directory and read its header (raises InputFormatError)."""
    d = Path(directory)
    parts = sorted(d.glob("part-*.sprec"))
    if not parts:
        raise InputFormatError("expected recording parts part-*.sprec in this directory, found none", str(d))
    headers, kept, skipped = [], [], []
    for p in parts:
        with open(p, "rb") as f:
            magic = f.read(len(MAGIC))
            line = f.readline()
        if magic != MAGIC:
            if len(magic) < len(MAGIC) and MAGIC.startswith(magic):    # empty or cut in its first line:
                skipped.append(p.name)                                  # a part opened on a full disk
                continue
            raise InputFormatError(f"expected a file starting with {MAGIC!r}", str(p), 1)
        try:
            headers.append(json.loads(line))
        except ValueError:
            skipped.append(p.name)
            continue
        kept.append(p)
    if not kept:
        raise InputFormatError(f"expected a recording part with a header, found only empty parts {skipped}", str(d))
    rec = Recording(d, headers[0], kept)
    if skipped:
        rec.warnings.append(f"skipped parts without a complete header (full disk or crash): {', '.join(skipped)}")
    if headers[0].get("part") != 1:
        rec.warnings.append(f"{parts[0].name} is part {headers[0].get('part')}: earlier parts were deleted; "
                            "the solution will differ from the live run until it has converged")
    return rec


# ---------------------------------------------------------------- replay

class NavStepper:
    """Push IMU blocks and records into the processor; records wait while no IMU sample arrives.

    Used by the daemon and by :func:`replay_recording`, so both call the
    processor in exactly the same way.
    """

    def __init__(self, proc: Processor) -> None:
        self.proc = proc
        self._held: list[Any] = []

    def push(self, imu: ImuArrays | None, records: list[Any]) -> SolutionBlock | None:
        if imu is None or imu.t.size == 0:
            self._held.extend(records)
            return None
        events, self._held = self._held + records, []
        return self.proc.push(imu, events)


def imu_arrays(block: Any) -> ImuArrays | None:
    """The processor's ImuArrays of a pipeline ImuBlock (None stays None)."""
    if block is None:
        return None
    return ImuArrays(block.t, block.dtheta, block.dv, block.temperature, block.mag)


@dataclass
class RecordingReport:
    ticks: int = 0
    samples: int = 0
    wall_s: float = 0.0
    health: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    snapshot: Any = None


def recorded_config(rec: Recording) -> config_mod.Config:
    """The configuration the live run used, from the recording header."""
    return config_mod.from_dict(rec.header["config"], path="")


def replay_recording(directory: str | Path, solution_path: str | Path,
                     cfg: config_mod.Config | None = None) -> RecordingReport:
    """Reprocess a recording; the solution file equals the live run's (same config and parts)."""
    rec = open_recording(directory)
    cfg = cfg or recorded_config(rec)
    cal_path = config_mod.calibration_path(cfg)
    # the smoother's answers where the live run applied them (filled as the ticks are read)
    run = RunOptions(script=rec.applies if rec.header.get("applies") else None)
    proc = Processor(cfg, calfile.load_calibration(cal_path) if cal_path else None, run=run)
    ticks = rec.ticks()
    ahead = next(ticks, None)          # one tick read ahead: its APPLY records are the step before's
    pipeline = InputPipeline(input_specs(cfg))
    stepper = NavStepper(proc)
    report = RecordingReport()
    start = time.perf_counter()
    t_tick = [math.nan]
    states = build_health(cfg, lambda: t_tick[0])
    feed = health.PipelineFeed(states, gnss_inputs(cfg))
    names = [sp.name for sp in input_specs(cfg)]
    with SolutionWriter(solution_path) as out:
        while ahead is not None:
            (t_tick[0], chunks), ahead = ahead, next(ticks, None)
            step = pipeline.step(chunks, defer_text=True)       # as LiveSource.next_block
            feed.step(t_tick[0], pipeline.activity(), health.last_arrivals(chunks, names),
                      proc.gnss.counters.get("smoother_unhealthy", 0) if proc.gnss is not None else 0)
            sol = stepper.push(imu_arrays(step.imu), step.records)
            report.ticks += 1
            snap = proc.snapshot
            state = states.evaluate(snap.status, snap.integrity, snap.integrity_reason)
            proc.add_events(pipeline.step_text())   # as the daemon: after the step's telegrams
            proc.settle()
            if sol is not None:
                sol.health = [state] * sol.t.size
                out.write(sol)
                report.samples += sol.t.size
    report.wall_s = time.perf_counter() - start
    report.health = pipeline.health()
    report.warnings = rec.warnings
    report.snapshot = proc.snapshot
    return report
