"""Raw IMU frame protocol: layout, exact round trip, resynchronisation, loss counting, never raises."""
from __future__ import annotations

import math
import random
import struct

import numpy as np
import pytest

from seapath.io.imu_frame import (FRAME_BYTES, SYNC, FrameResult, ImuFrameDecoder, ImuFrameEncoder, Status,
                                  crc16, pack)
from seapath.io.nmea_records import Reason, Rejection


def frames(n: int, seq0: int = 0, t0: float = 1.0) -> list[bytes]:
    enc = ImuFrameEncoder(seq0)
    return [enc.encode(t0 + 0.005 * k, (1e-4, -2e-4, 3e-5), (0.001, 0.0, -0.049), 21.5, (1.5e-5, -2e-6, 4.5e-5))
            for k in range(n)]


def accepted(results: list) -> list[FrameResult]:
    return [r for r in results if isinstance(r, FrameResult)]


def test_layout_golden_frame() -> None:
    """A hand-built frame: every field at the documented offset, scale and byte order."""
    f = pack(0x1234, 5_000_000, (10_000, -20_000, 3), (1_000, 0, -4_900_000), 21.5, (1.5e-5, math.nan, 4e-9),
             int(Status.MAG_FAULT))
    assert len(f) == FRAME_BYTES == 45 and f[:2] == SYNC and f[2] == 40
    assert f[3:5] == bytes.fromhex("3412") and struct.unpack_from("<I", f, 5)[0] == 5_000_000
    assert struct.unpack_from("<3i", f, 9) == (10_000, -20_000, 3)
    assert struct.unpack_from("<3i", f, 21) == (1_000, 0, -4_900_000)
    assert struct.unpack_from("<h3hH", f, 33) == (2150, 3750, -32768, 1, 4)
    assert struct.unpack_from("<H", f, 43)[0] == crc16(f[2:43])
    assert crc16(b"123456789") == 0x29B1                              # CRC-16/CCITT-FALSE check value
    fr = accepted(ImuFrameDecoder().feed(f, 7.0))[0]
    assert fr.raw == f and fr.t_rx == 7.0
    assert fr.frame.t == 5.0 and fr.frame.dtheta == (1e-6, -2e-6, 3e-10) and fr.frame.temperature == 21.5
    assert math.isnan(fr.frame.mag[1]) and fr.frame.mag[0] == pytest.approx(1.5e-5) and fr.frame.status == 4


def test_round_trip_and_error_feedback_keeps_the_integral() -> None:
    """Increments below one LSB are not lost: the sum over 10 000 frames is exact to one LSB."""
    enc, dec = ImuFrameEncoder(), ImuFrameDecoder()
    tiny = 3.3e-11                                   # a third of the 1e-10 rad LSB per frame
    data = b"".join(enc.encode(0.005 * k, (tiny, 0.0, 1e-3), (0.0, 0.0, -0.049)) for k in range(1, 10_001))
    got = accepted(dec.feed(data))
    assert len(got) == 10_000
    total = sum(f.frame.dtheta[0] for f in got)
    assert abs(total - 10_000 * tiny) <= 1e-10
    assert sum(f.frame.dtheta[2] for f in got) == pytest.approx(10.0, abs=1e-9)
    assert np.allclose([f.frame.t for f in got], 0.005 * np.arange(1, 10_001), atol=1e-9)


def test_resynchronises_after_garbage_and_split_reads() -> None:
    rng = random.Random(3)
    good = frames(300)
    stream = bytearray()
    for k, f in enumerate(good):
        if k % 10 == 0:
            stream += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60)))
        if k % 37 == 5:
            stream += SYNC + bytes([40]) + bytes(20)              # a false, truncated frame
        stream += f
    dec = ImuFrameDecoder()
    out: list = []
    i = 0
    while i < len(stream):
        n = rng.randrange(1, 64)
        out += dec.feed(bytes(stream[i:i + n]), float(i))
        i += n
    got = accepted(out)
    assert [g.raw for g in got] == good                            # every real frame, nothing else
    assert dec.counts["accepted"] == 300 and dec.stats["lost_frames"] == 0
    assert dec.counts["garbled"] > 0 and dec.stats["garbage_bytes"] > 0
    assert all(isinstance(r, Rejection) and r.raw for r in out if not isinstance(r, FrameResult))


def test_lost_duplicate_and_restarted_sequences_are_counted() -> None:
    f = frames(10, seq0=65530)                                     # wraps 65535 -> 0 inside
    dec = ImuFrameDecoder()
    dec.feed(b"".join(f[:3] + f[5:]))                               # 2 lost across the wrap
    assert dec.stats["lost_frames"] == 2
    dec.feed(f[9])
    assert dec.stats["duplicate_frames"] == 1
    dec.feed(frames(1, seq0=60000)[0])                             # a backward jump: restart
    assert dec.stats["sequence_restarts"] == 1


def test_bad_crc_is_counted_and_does_not_hide_the_next_frame() -> None:
    a, b = frames(2)
    bad = bytearray(a)
    bad[20] ^= 0x01
    out = ImuFrameDecoder().feed(bytes(bad) + b)
    reasons = [r.reason for r in out if isinstance(r, Rejection)]
    assert Reason.BAD_CHECKSUM in reasons and [g.raw for g in accepted(out)] == [b]


def test_sensor_time_wrap_is_unwrapped() -> None:
    enc = ImuFrameEncoder()
    t_wrap = 2**32 * 1e-6
    data = [enc.encode(t_wrap - 0.01 + 0.005 * k, (0, 0, 0), (0, 0, 0)) for k in range(4)]
    dec = ImuFrameDecoder()
    t = [g.frame.t for g in accepted(dec.feed(b"".join(data)))]
    assert np.allclose(t, t_wrap - 0.01 + 0.005 * np.arange(4)) and dec.stats["time_wraps"] == 1


def test_longer_payload_of_a_later_version_is_accepted() -> None:
    f = frames(1)[0]
    payload = f[3:-2] + b"\x01\x02\x03"
    body = bytes([len(payload)]) + payload
    v2 = SYNC + body + struct.pack("<H", crc16(body))
    got = accepted(ImuFrameDecoder().feed(v2))
    assert len(got) == 1 and got[0].frame.dtheta == accepted(ImuFrameDecoder().feed(f))[0].frame.dtheta


def test_random_bytes_never_raise_and_every_rejection_counted() -> None:
    rng = random.Random(11)
    dec = ImuFrameDecoder()
    good = frames(50)
    n_out = 0
    for k in range(3000):
        blob = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 80)))
        if k % 7 == 0:
            blob += SYNC + blob[:3]
        if k % 60 == 0:
            blob += good[k // 60]
        n_out += len(dec.feed(blob))
    assert dec.total == n_out and dec.counts["accepted"] >= 49
