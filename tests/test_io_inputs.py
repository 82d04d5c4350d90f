"""The input pipeline: IMU sensor time as time base, NMEA receive times mapped onto it, roles, 1PPS, faults."""
from __future__ import annotations

import math

import pytest

from seapath.fusion.types import GnssFix, Heading, UtcTime
from seapath.io.imu_frame import ImuFrameEncoder, Status
from seapath.io.inputs import InputPipeline, InputSpec
from seapath.io.nmea import sentence
from seapath.io.transports import Chunk

OFFSET = 5000.0            # host monotonic clock minus IMU sensor clock
GGA = sentence("GPGGA,123456.00,6326.12340,N,01023.45670,E,2,12,0.8,12.34,M,39.87,M,,").encode() + b"\r\n"
ZDA = sentence("GPZDA,123457.00,14,05,2024,,").encode() + b"\r\n"
HDT = sentence("HEHDT,123.45,T").encode() + b"\r\n"


def pipeline(*extra: InputSpec) -> InputPipeline:
    return InputPipeline([InputSpec("imu", "imu"), InputSpec("gnss", "gnss"), InputSpec("gyro", "heading"), *extra])


def imu_chunk(enc: ImuFrameEncoder, t: float, latency: float = 0.002, status: int = 0) -> Chunk:
    return Chunk("data", t + OFFSET + latency, enc.encode(t, (0.0, 0.0, 1e-4), (0.0, 0.0, -0.049), 20.0,
                                                          (math.nan,) * 3, status))


def test_nmea_lines_are_time_tagged_on_the_imu_time_base() -> None:
    p, enc = pipeline(), ImuFrameEncoder()
    out = p.step([(0, imu_chunk(enc, 10.0 + 0.005 * k)) for k in range(200)])
    assert out.imu is not None and out.imu.t.size == 200 and out.imu.t[0] == 10.0
    out = p.step([(1, Chunk("data", OFFSET + 11.1, GGA[:30])), (1, Chunk("data", OFFSET + 11.102, GGA[30:])),
                  (2, Chunk("data", OFFSET + 11.2, HDT))])
    assert out.imu is None
    fix, hdg = out.records
    assert isinstance(fix, GnssFix) and fix.t == pytest.approx(11.102 - 0.002, abs=1e-9)   # envelope latency
    assert isinstance(hdg, Heading) and hdg.source == "HEHDT"
    assert p.health()["imu"]["clock_offset_s"] == pytest.approx(OFFSET + 0.002)


def test_lines_before_the_first_imu_frame_and_records_outside_the_role_are_counted() -> None:
    p, enc = pipeline(), ImuFrameEncoder()
    out = p.step([(2, Chunk("data", 1.0, HDT))])
    assert not out.records and p.counts["before_imu_time"] == 1
    p.step([(0, imu_chunk(enc, 10.0))])
    out = p.step([(2, Chunk("data", OFFSET + 10.1, ZDA)), (1, Chunk("data", OFFSET + 10.1, HDT))])
    assert [type(r) for r in out.records] == [Heading] and p.counts["not_for_role"] == 1   # ZDA from the gyro


def test_pps_sharpens_the_utc_mapping() -> None:
    p, enc = pipeline(), ImuFrameEncoder()
    p.step([(0, imu_chunk(enc, 10.0 + 0.005 * k)) for k in range(100)])
    out = p.step([(1, Chunk("pps", OFFSET + 11.0021, b"")), (1, Chunk("data", OFFSET + 11.150, ZDA))])
    (utc,) = out.records
    assert isinstance(utc, UtcTime) and utc.t == pytest.approx(11.0001, abs=1e-9)
    assert utc.utc == 1715690097.0 and p.health()["pipeline"]["utc_pps"] == 1
    out = p.step([(1, Chunk("data", OFFSET + 12.150, sentence("GPZDA,123458.00,14,05,2024,,").encode() + b"\r\n"))])
    assert out.records[0].t == pytest.approx(12.148, abs=1e-9)                  # no pulse: receive time


def test_fault_frames_are_not_navigated_and_magnetometer_fills_the_imu() -> None:
    p = pipeline(InputSpec("mag", "magnetometer"))
    enc, menc = ImuFrameEncoder(), ImuFrameEncoder()
    mag = Chunk("data", OFFSET + 3.0 + 10.002, menc.encode(10.0 - 3.0, (0, 0, 0), (0, 0, 0), math.nan,
                                                           (1e-5, 2e-6, 4e-5), Status.INERTIAL_ABSENT))
    out = p.step([(0, imu_chunk(enc, 10.0)), (3, mag), (0, imu_chunk(enc, 10.005, status=Status.GYRO_FAULT)),
                  (0, imu_chunk(enc, 10.010))])
    assert out.imu.t.tolist() == [10.0, 10.01] and p.counts["imu_fault_frames"] == 1
    assert out.imu.mag[1].tolist() == pytest.approx([1e-5, 2e-6, 4e-5], abs=4e-9)    # 4 nT LSB


def test_exactly_one_imu_input_is_required() -> None:
    with pytest.raises(ValueError, match="exactly one input with role imu"):
        InputPipeline([InputSpec("g", "gnss")])
