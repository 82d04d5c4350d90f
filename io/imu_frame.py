"""Raw IMU frame protocol of the sensor electronics: layout, encoder, resynchronising decoder.

Problem: the inertial sensor board sends angle and velocity increments at
200 Hz over a serial line (115200 Bd 8N1 gives 11 520 bytes/s; a 45-byte
frame at 200 Hz uses 9 000, 78 %). The host must find frame boundaries in a
byte stream that may start mid-frame, carry line noise or lose bytes, must
never crash on any input, and must know how many frames it missed.

Frame (all little-endian, 45 bytes)::

    off size field         type    scale / meaning
    0   2    sync          u8 u8   0xA5 0x5A
    2   1    length        u8      bytes from offset 3 to the CRC; 40 in version 1.
                                   A longer payload (a later version) is accepted and
                                   its extra bytes ignored; shorter is rejected.
    3   2    sequence      u16     +1 per frame, wraps 65535 -> 0 (loss counting)
    5   4    sensor time   u32     microseconds of the sensor clock at the end of the
                                   increment interval; wraps every 4294.967296 s
                                   (unwrapped by the decoder; gaps < 35 min)
    9   12   dtheta x,y,z  3 x i32 1e-10 rad, angle increments over (t_prev, t],
                                   sensor axes (FRD after calibration); ±0.2147 rad
    21  12   dv x,y,z      3 x i32 1e-8 m/s, velocity increments (specific force
                                   integral) over (t_prev, t]; ±21.47 m/s
    33  2    temperature   i16     0.01 degC; -32768 = unknown
    35  6    mag x,y,z     3 x i16 4 nT (magnetic flux density); -32768 = unknown; ±131 uT
    41  2    status        u16     bit flags, see :class:`Status`
    43  2    CRC           u16     CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no
                                   reflection, no final XOR; check("123456789") = 0x29B1)
                                   over bytes 2..42 (length to status), LSB first

Assumptions: the sensor quantises increments with error feedback (the
rounding residual is carried into the next frame), so sums of increments are
exact to one LSB however long the run; :class:`ImuFrameEncoder` does this.
Increments of a faulted sensor (GYRO_FAULT, ACCEL_FAULT, INERTIAL_ABSENT)
are passed on flagged; the consumer decides (see :mod:`seapath.io.inputs`).

Decoder rules: bytes before a sync pair are garbage (counted, one rejection
per run); a bad length or CRC drops only the first sync byte and searches
again, so a real frame that starts inside a false one is still found; every
accepted frame updates the sequence accounting (lost = forward gap − 1; an
equal sequence is a duplicate; a backward jump is a restart).
"""
from __future__ import annotations

import binascii
import math
import struct
from collections import Counter
from dataclasses import dataclass
from enum import IntFlag

from seapath.io.nmea_records import ACCEPTED, Reason, Rejection

SYNC = b"\xa5\x5a"
PAYLOAD_V1 = 40
FRAME_BYTES = 2 + 1 + PAYLOAD_V1 + 2
MAX_PAYLOAD = 250
DTHETA_LSB_RAD = 1e-10
DV_LSB_MPS = 1e-8
TEMP_LSB_C = 0.01
MAG_LSB_T = 4e-9
TIME_LSB_S = 1e-6
UNKNOWN_I16 = -32768
_PAYLOAD = struct.Struct("<HI3i3ih3hH")
_TIME_WRAP = 1 << 32
_I32 = (-(1 << 31), (1 << 31) - 1)


class Status(IntFlag):
    """Status word bits (bits 9-15 reserved, sent as 0)."""

    GYRO_FAULT = 1 << 0
    ACCEL_FAULT = 1 << 1
    MAG_FAULT = 1 << 2
    TEMP_FAULT = 1 << 3
    GYRO_SATURATED = 1 << 4
    ACCEL_SATURATED = 1 << 5
    CLOCK_FREE_RUNNING = 1 << 6   # sensor clock not disciplined (informational)
    SELF_TEST = 1 << 7
    INERTIAL_ABSENT = 1 << 8      # a magnetometer-only board: increments are not data


FAULTS = Status.GYRO_FAULT | Status.ACCEL_FAULT | Status.INERTIAL_ABSENT


@dataclass(frozen=True)
class ImuFrame:
    """One decoded frame in SI: ``t`` [s] unwrapped sensor time (``time_us`` as sent)."""

    seq: int
    time_us: int
    t: float
    dtheta: tuple[float, float, float]
    dv: tuple[float, float, float]
    temperature: float
    mag: tuple[float, float, float]
    status: int


@dataclass(frozen=True)
class FrameResult:
    """An accepted frame with the exact bytes it came from and its host receive time."""

    frame: ImuFrame
    raw: bytes
    t_rx: float


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data``."""
    return binascii.crc_hqx(data, 0xFFFF)


def _i16(x: float, lsb: float) -> int:
    if not math.isfinite(x):
        return UNKNOWN_I16
    return max(-32767, min(32767, round(x / lsb)))


def pack(seq: int, time_us: int, dtheta_ticks: tuple[int, int, int], dv_ticks: tuple[int, int, int],
         temperature: float, mag: tuple[float, float, float], status: int) -> bytes:
    """A complete frame from integer increments (ticks of 1e-10 rad and 1e-8 m/s)."""
    payload = _PAYLOAD.pack(seq & 0xFFFF, time_us & 0xFFFFFFFF, *dtheta_ticks, *dv_ticks,
                            _i16(temperature, TEMP_LSB_C), *(_i16(m, MAG_LSB_T) for m in mag),
                            int(status) & 0xFFFF)
    body = bytes([len(payload)]) + payload
    return SYNC + body + struct.pack("<H", crc16(body))


class ImuFrameEncoder:
    """The sensor side: SI increments in, frames out, rounding residuals carried forward."""

    def __init__(self, seq0: int = 0) -> None:
        self.seq = seq0
        self._carry = [0.0] * 6

    def encode(self, t: float, dtheta: tuple | list, dv: tuple | list, temperature: float = math.nan,
               mag: tuple | list = (math.nan, math.nan, math.nan), status: int = 0) -> bytes:
        ticks = []
        for i, (x, lsb) in enumerate(zip((*dtheta, *dv), (DTHETA_LSB_RAD,) * 3 + (DV_LSB_MPS,) * 3)):
            exact = x / lsb + self._carry[i]
            n = max(_I32[0], min(_I32[1], round(exact)))
            self._carry[i] = exact - n
            ticks.append(n)
        frame = pack(self.seq, round(t / TIME_LSB_S), tuple(ticks[:3]), tuple(ticks[3:]),  # type: ignore[arg-type]
                     temperature, tuple(mag), status)                                      # type: ignore[arg-type]
        self.seq = (self.seq + 1) & 0xFFFF
        return frame


def _unknown(v: int, lsb: float) -> float:
    return math.nan if v == UNKNOWN_I16 else v * lsb


def datagram_is_frames(data: bytes) -> bool:
    """Whether a datagram is whole frames end to end (sync pair, length byte, payload, CRC; one or
    more): the reader's cheap test (a microsecond) before a datagram is queued. Random bytes, or
    sync pairs scattered through junk (which cost the streaming decoder a CRC each, 0.3 ms a
    datagram), fail it; the CRC is still the decoder's to check."""
    i, n = 0, len(data)
    while i + 3 <= n:
        if data[i] != 0xA5 or data[i + 1] != 0x5A or not PAYLOAD_V1 <= data[i + 2] <= MAX_PAYLOAD:
            return False
        i += data[i + 2] + 5
    return i == n and n > 0


class ImuFrameDecoder:
    """Streaming decoder: ``feed(bytes, t_rx)`` -> frames and counted rejections; never raises.

    ``counts`` holds ``accepted`` and Reason values per frame or garbage run;
    ``stats`` holds ``garbage_bytes``, ``lost_frames``, ``duplicate_frames``,
    ``sequence_restarts``, ``time_wraps``.
    """

    def __init__(self, max_buffer: int = 1 << 16) -> None:
        self._buf = bytearray()
        self._max = max_buffer
        self._last_seq: int | None = None
        self._last_time: int | None = None
        self._wraps = 0
        self.counts: Counter[str] = Counter()
        self.stats: Counter[str] = Counter()

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def feed(self, data: bytes, t_rx: float = math.nan) -> list[FrameResult | Rejection]:
        """Decode what ``data`` completes; keep an incomplete tail for the next call."""
        self._buf += data
        out: list[FrameResult | Rejection] = []
        while True:
            item = self._next(t_rx)
            if item is None:
                break
            out.append(item)
        if len(self._buf) > self._max:       # cannot happen with a sane length byte; belt and braces
            out.append(self._reject(Reason.GARBLED, f"buffer overflow, {len(self._buf)} bytes dropped",
                                    bytes(self._buf), t_rx))
            self._buf.clear()
        return out

    def _reject(self, reason: Reason, message: str, raw: bytes, t_rx: float) -> Rejection:
        self.counts[reason.value] += 1
        return Rejection(t_rx, reason, message, raw)

    def _next(self, t_rx: float) -> FrameResult | Rejection | None:
        buf = self._buf
        start = buf.find(SYNC)
        if start < 0:                      # keep a trailing 0xA5 that may begin a sync pair
            start = len(buf) - 1 if buf[-1:] == SYNC[:1] else len(buf)
        if start > 0:
            junk = bytes(buf[:start])
            del buf[:start]
            self.stats["garbage_bytes"] += len(junk)
            return self._reject(Reason.GARBLED, f"skipped {len(junk)} bytes before a sync pair", junk, t_rx)
        if len(buf) < 3:
            return None
        length = buf[2]
        if not PAYLOAD_V1 <= length <= MAX_PAYLOAD:
            del buf[:1]
            return self._reject(Reason.GARBLED, f"length byte {length}: expected {PAYLOAD_V1}.."
                                                f"{MAX_PAYLOAD}", bytes(SYNC), t_rx)
        n = 3 + length + 2
        if len(buf) < n:
            return None
        raw = bytes(buf[:n])
        crc = int.from_bytes(raw[-2:], "little")
        computed = crc16(raw[2:-2])
        if computed != crc:
            del buf[:1]
            return self._reject(Reason.BAD_CHECKSUM, f"CRC {crc:04X} does not match computed {computed:04X}", raw, t_rx)
        del buf[:n]
        self.counts[ACCEPTED] += 1
        return FrameResult(self._parse(raw), raw, t_rx)

    def _parse(self, raw: bytes) -> ImuFrame:
        seq, time_us, *v = _PAYLOAD.unpack_from(raw, 3)
        self._account_seq(seq)
        if self._last_time is not None and time_us < self._last_time - (1 << 31):
            self._wraps += 1
            self.stats["time_wraps"] += 1
        self._last_time = time_us
        t = (self._wraps * _TIME_WRAP + time_us) * TIME_LSB_S
        dtheta = (v[0] * DTHETA_LSB_RAD, v[1] * DTHETA_LSB_RAD, v[2] * DTHETA_LSB_RAD)
        dv = (v[3] * DV_LSB_MPS, v[4] * DV_LSB_MPS, v[5] * DV_LSB_MPS)
        mag = (_unknown(v[7], MAG_LSB_T), _unknown(v[8], MAG_LSB_T), _unknown(v[9], MAG_LSB_T))
        return ImuFrame(seq, time_us, t, dtheta, dv, _unknown(v[6], TEMP_LSB_C), mag, v[10])

    def _account_seq(self, seq: int) -> None:
        last, self._last_seq = self._last_seq, seq
        if last is None:
            return
        gap = (seq - last) & 0xFFFF
        if gap == 0:
            self.stats["duplicate_frames"] += 1
        elif gap >= 0x8000:
            self.stats["sequence_restarts"] += 1
        else:
            self.stats["lost_frames"] += gap - 1
