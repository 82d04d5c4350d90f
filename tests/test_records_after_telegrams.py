"""Aiding records are applied after the sample that passes their time, after its telegrams.

The daemon writes a sample's telegrams before it decodes the NMEA lines that
came with it, applies their records and hands a batch to the smoother
(``InputPipeline.step(defer_text=True)``, ``Processor.add_events``/``settle``).
What must hold: the pipeline gives the same records, only later; a record
inside the span of the sample that passes it reaches the smoother in the same
order as if it had come first; and one-sample pushes give the same bits as
whole blocks, which is what makes a recording replay to the live run's bytes.
"""
from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from seapath.fusion.types import GnssFix
from seapath.io.imu_frame import ImuFrameEncoder
from seapath.io.inputs import InputPipeline, InputSpec
from seapath.io.nmea import sentence
from seapath.io.transports import Chunk
from seapath.service.gnss_aiding import GnssAiding
from simrun import blocks, transit_processor

OFFSET = 5000.0
GGA = sentence("GPGGA,123456.00,6326.12340,N,01023.45670,E,2,12,0.8,12.34,M,39.87,M,,").encode() + b"\r\n"
HDT = sentence("GPHDT,123.45,T").encode() + b"\r\n"


def _chunks(enc: ImuFrameEncoder, t0: float, n: int) -> list[tuple[int, Chunk]]:
    frames = [(0, Chunk("data", t0 + 0.005 * k + OFFSET + 0.002,
                        enc.encode(t0 + 0.005 * k, (0.0, 0.0, 1e-4), (0.0, 0.0, -0.049), 20.0, (math.nan,) * 3, 0)))
              for k in range(n)]
    return frames + [(1, Chunk("data", t0 + 0.005 * n + OFFSET + 0.001, GGA)),
                     (1, Chunk("data", t0 + 0.005 * n + OFFSET + 0.0015, HDT))]


def test_deferred_text_gives_the_same_records_after_the_imu() -> None:
    specs = [InputSpec("imu", "imu"), InputSpec("gnss", "gnss")]
    now, later = InputPipeline(specs), InputPipeline(specs)
    e1, e2 = ImuFrameEncoder(), ImuFrameEncoder()
    for t0 in (10.0, 11.0):
        a = now.step(_chunks(e1, t0, 200))
        b = later.step(_chunks(e2, t0, 200), defer_text=True)
        assert np.array_equal(a.imu.t, b.imu.t) and b.records == []
        assert later.step_text() == a.records and len(a.records) == 2
        assert later.step_text() == []                        # held chunks are handed over once
    assert later.activity() == now.activity()


def _aiding() -> tuple[GnssAiding, list]:
    """A GnssAiding on a stand-in MRU whose link records the batches sent."""
    sent: list = []
    link = SimpleNamespace(send=lambda kind, seq, items: sent.append(list(items)),
                           results=lambda seq, wait_s=0.0: [], late_pending=False)
    mru = SimpleNamespace(levelled=True, heading_known=True, q=np.array([1.0, 0.0, 0.0, 0.0]),
                          kf=SimpleNamespace(sigma_attitude=np.full(3, 1e-3)), external_until=math.inf, t_prev=None)
    return GnssAiding(link, mru, SimpleNamespace()), sent  # type: ignore[arg-type]


def _block(t: np.ndarray) -> SimpleNamespace:
    n = t.size
    return SimpleNamespace(dtheta_b=np.full((n, 3), 1e-5) * t[:, None], dv_b=np.full((n, 3), 1e-3),
                           roll=np.zeros(n), pitch=np.zeros(n), heading=np.zeros(n))


def _stream(batches: list) -> list:
    """The messages as the smoother meets them: IMU messages split into samples."""
    out = []
    for batch in batches:
        for kind, payload in batch:
            if kind == "imu":
                out.extend(("imu", float(t), tuple(d)) for t, d in zip(payload[0], payload[1]))
            else:
                out.append((kind, float(payload[0].t) if kind != "init" else None))
    return out


def test_a_record_handed_over_after_the_sample_that_passes_it_keeps_its_place() -> None:
    fix = GnssFix(t=1.2025, lat=1.1, lon=0.18, h=10.0, quality=2)
    t = np.round(np.arange(1, 251) * 0.005, 6)               # 1.2025 lies inside the span of sample 1.205
    k = int(np.searchsorted(t, fix.t))
    before, sent_before = _aiding()                          # the record first, then the sample past it
    before.on_imu(t[:k], _block(t[:k]))                      # type: ignore[arg-type]
    before.settle()
    before.on_fix(fix)
    before.on_imu(t[k:k + 1], _block(t[k:k + 1]))            # type: ignore[arg-type]
    before.settle()
    after, sent_after = _aiding()                            # the daemon: the sample, its telegrams, the record
    after.on_imu(t[:k], _block(t[:k]))                       # type: ignore[arg-type]
    after.settle()
    after.on_imu(t[k:k + 1], _block(t[k:k + 1]))             # type: ignore[arg-type]
    after.on_fix(fix)
    after.settle()
    assert _stream(sent_after) == _stream(sent_before)
    assert [len(b) for b in sent_after] == [len(b) for b in sent_before]   # same batches: one answer each
    stream = _stream(sent_after)
    i = [m[0] for m in stream].index("fix")
    imu_times = [m[1] for m in stream if m[0] == "imu"]
    assert [m[1] for m in stream[:i] if m[0] == "imu"] == imu_times[:k] and imu_times[k] > fix.t
    # a record at or after the newest increment waits for the next segment, as before
    late, sent_late = _aiding()
    late.on_imu(t[:k + 1], _block(t[:k + 1]))                # type: ignore[arg-type]
    late.on_fix(replace(fix, t=float(t[k])))
    late.settle()
    assert _stream(sent_late)[-1][0] == "fix" and late._epoch_waiting


def _run(one_sample: bool, seconds: float = 30.0) -> tuple[list, dict]:
    """The transit with GNSS lines dated between samples; daemon schedule or whole blocks."""
    from seapath.service.processor import SolutionBlock

    src, proc, dec, asm = transit_processor(seed=2, smoother="inline", defer_motion=one_sample)
    sols, applied_in_push = [], 0
    # lines received 2.5 ms after their epoch: inside the span of the next sample
    for b, events in blocks(src, dec, asm, seconds, line_delay_s=0.0025):
        if not one_sample:
            sols.append(proc.push(b.imu, events))
            continue
        for i in range(b.imu.t.size):
            mine = [e for e in events if e.t <= b.imu.t[i]]
            events = [e for e in events if e.t > b.imu.t[i]]
            n_before = proc.counters["events"]
            sols.append(proc.push(b.imu.slice(i, i + 1), []))
            applied_in_push += proc.counters["events"] - n_before
            proc.add_events(mine)                 # decoded after the telegrams
            proc.settle()
        proc.add_events(events)
    proc.flush_events()
    stats = {**proc.gnss.stats(), "applied_in_push": applied_in_push, "events": proc.counters["events"]}
    proc.close()
    return [SolutionBlock.concat(sols)], stats


def test_one_sample_pushes_with_records_after_the_telegrams_give_the_bits_of_whole_blocks() -> None:
    (daemon,), st_d = _run(True)
    (whole,), st_b = _run(False)
    assert st_d["applied_in_push"] == 0                      # no record between a sample and its telegrams
    assert st_d["events"] == st_b["events"] > 500
    assert st_d["smoother_feedback"] == st_b["smoother_feedback"] > 20      # two a second
    assert st_d.get("smoother_errors", 0) == 0
    for f in ("roll", "pitch", "heading", "lat", "lon", "h", "heave"):
        a, b = getattr(daemon, f), getattr(whole, f)
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), f
