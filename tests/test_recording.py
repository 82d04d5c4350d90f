"""Raw recording: exact bytes and times back, rotation, bounded disk use, flushed every second, full disk."""
from __future__ import annotations

import logging
import time
from pathlib import Path

import pytest

from seapath.config import RecordingSection
from seapath.errors import InputFormatError
from seapath.io.transports import Chunk
from seapath.service.recording import RecordingWriter, open_recording


def ticks(n: int, size: int = 100) -> list[tuple[float, list[tuple[int, Chunk]]]]:
    return [(10.0 + k * 0.05, [(0, Chunk("data", 10.0 + k * 0.05 - 0.001, bytes([k % 256]) * size)),
                               (1, Chunk("pps", 10.0 + k * 0.05 - 0.002, b""))]) for k in range(n)]


def test_chunks_come_back_exactly_in_order(tmp_path: Path) -> None:
    w = RecordingWriter(tmp_path, {"config": {}}, RecordingSection())
    written = ticks(50)
    for now, chunks in written:
        w.write_tick(now, chunks)
    w.close()
    rec = open_recording(w.directory)
    assert list(rec.ticks()) == written and not rec.warnings
    heads = sum(p.read_bytes().index(b"\n", 20) + 1 for p in rec.parts)
    assert w.health()["bytes_written"] == sum(p.stat().st_size for p in rec.parts) - heads


def test_rotation_and_bounded_total(tmp_path: Path) -> None:
    # a flush writes what is buffered, at most max_buffer_bytes (beyond it the recorder drops and counts):
    # so the bound below holds however late the writer thread runs on a loaded machine
    sec = RecordingSection(max_file_bytes=20_000, max_total_bytes=60_000, flush_interval_s=0.05,
                           max_buffer_bytes=10_000)
    w = RecordingWriter(tmp_path, {"config": {}}, sec)
    for now, chunks in ticks(1500, size=120):                 # ~200 kB in all
        w.write_tick(now, chunks)
        if int(now * 20) % 50 == 0:
            time.sleep(0.06)                                  # let the writer flush and rotate
    w.close()
    parts = sorted(w.directory.glob("part-*.sprec"))
    total = sum(p.stat().st_size for p in parts)
    assert w.stats.files > 5 and w.stats.files_deleted > 0 and len(parts) < w.stats.files
    assert total <= 60_000 + 20_000 + 10_000      # bound + the part being written (a part + one flush)
    rec = open_recording(w.directory)
    assert rec.warnings and "earlier parts were deleted" in rec.warnings[0]
    got = list(rec.ticks())
    assert got and got[-1] == ticks(1500, size=120)[-1]        # the newest data are kept


def test_flushed_within_a_second(tmp_path: Path) -> None:
    w = RecordingWriter(tmp_path, {"config": {}}, RecordingSection(flush_interval_s=1.0))
    w.write_tick(1.0, [(0, Chunk("data", 0.9, b"$GPGGA..."))])
    t0 = time.monotonic()
    while not list(w.directory.glob("part-*.sprec")) or w.stats.bytes_written == 0:
        assert time.monotonic() - t0 < 1.5
        time.sleep(0.02)
    assert list(open_recording(w.directory).ticks()) == [(1.0, [(0, Chunk("data", 0.9, b"$GPGGA..."))])]
    w.close()


def test_full_disk_is_reported_and_nothing_blocks(tmp_path: Path, caplog) -> None:
    sec = RecordingSection(flush_interval_s=0.05, max_buffer_bytes=10_000)
    w = RecordingWriter(tmp_path, {"config": {}}, sec, opener=lambda p: open("/dev/full", "wb"))
    with caplog.at_level(logging.ERROR, logger="seapath.service.recording"):
        t0 = time.perf_counter()
        for now, chunks in ticks(400):
            w.write_tick(now, chunks)
            time.sleep(0.0005)
        loop_s = time.perf_counter() - t0
        time.sleep(0.15)
        w.close()
    assert w.stats.disk_full and w.stats.write_errors >= 1 and w.stats.dropped_bytes > 0
    assert "disk full" in caplog.text and caplog.text.count("disk full") == 1    # reported once per episode
    assert loop_s < 2.0


def test_truncated_part_is_read_as_far_as_it_goes(tmp_path: Path) -> None:
    w = RecordingWriter(tmp_path, {"config": {}}, RecordingSection())
    for now, chunks in ticks(10):
        w.write_tick(now, chunks)
    w.close()
    part = next(w.directory.glob("part-*.sprec"))
    part.write_bytes(part.read_bytes()[:-20])                  # mid-record
    rec = open_recording(w.directory)
    assert len(list(rec.ticks())) == 9 and "cut short" in rec.warnings[0]
    with pytest.raises(InputFormatError, match="expected recording parts"):
        open_recording(tmp_path / "nothing")
