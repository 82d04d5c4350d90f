"""Clock offset and jitter, UTC sharpened by 1PPS, and PPS edge capture on a fake modem line."""
from __future__ import annotations

import random
import time

import pytest

from seapath.fusion.types import UtcTime
from seapath.io.pps import PpsCapture
from seapath.io.timebase import ClockOffset, UtcClock


def test_offset_is_the_latency_envelope_and_jitter_is_reported() -> None:
    rng = random.Random(5)
    c = ClockOffset()
    true_offset = 1234.5
    for k in range(4000):                                # 20 s at 200 Hz, 0.3..5 ms latency
        t = 0.005 * k
        c.update(t, t + true_offset + 0.0003 + rng.expovariate(1 / 0.0015))
    assert c.offset == pytest.approx(true_offset + 0.0003, abs=2e-4)
    assert 0.001 < c.jitter_s < 0.002 and 0.001 < c.latency_s < 0.002
    assert c.to_sensor(c.to_host(17.0)) == pytest.approx(17.0)


def test_offset_restarts_after_a_sensor_clock_jump() -> None:
    c = ClockOffset()
    for k in range(100):
        c.update(0.005 * k, 10.0 + 0.005 * k)
    c.update(0.0, 12.0)                                   # the sensor restarted its clock
    assert c.resets == 1 and c.offset == pytest.approx(12.0)


def test_utc_from_nmea_alone_is_coarse_and_pps_sharpens_it() -> None:
    u = UtcClock()
    coarse = u.utc(UtcTime(t=100.087, utc=1_715_690_096.0))            # ZDA 87 ms after the second
    assert coarse.t == 100.087 and u.counts["utc_coarse"] == 1
    u.pps(101.0002)                                                    # edge of the next second
    sharp = u.utc(UtcTime(t=101.091, utc=1_715_690_097.0))
    assert (sharp.t, sharp.utc) == (101.0002, 1_715_690_097.0) and u.counts["utc_pps"] == 1
    assert u.sentence_latency_s == pytest.approx(0.0908)
    again = u.utc(UtcTime(t=101.3, utc=1_715_690_097.0))               # a second sentence, same pulse
    assert again.t == 101.3                                            # a pulse is used once
    u.pps(102.0002)
    late = u.utc(UtcTime(t=103.5, utc=1_715_690_099.0))                # pulse too old: coarse
    assert late.t == 103.5
    u.pps(104.0)
    frac = u.utc(UtcTime(t=104.2, utc=1_715_690_100.25))               # not a whole second: coarse
    assert frac.t == 104.2 and u.counts["pps_irregular"] == 1          # 102 -> 104: a missed pulse


class FakePort:
    """A port object like pyserial's: ``cd`` and ``cts`` modem lines set by the test."""

    def __init__(self) -> None:
        self.cd = False
        self.cts = False


def test_pps_capture_reports_rising_edges_of_dcd() -> None:
    port = FakePort()
    edges: list[float] = []
    cap = PpsCapture(lambda: port, "dcd", edges.append, poll_s=0.0005)
    cap.start()
    t_set = []
    for _ in range(3):
        time.sleep(0.05)
        port.cd, t = True, time.monotonic()
        t_set.append(t)
        time.sleep(0.02)
        port.cd = False                                   # 20 ms pulse; the falling edge is not reported
    time.sleep(0.05)
    cap.stop()
    assert len(edges) == 3 and cap.counts["edges"] == 3
    assert all(0 <= e - t < 0.01 for e, t in zip(edges, t_set))


def test_pps_capture_falling_edge_and_unsupported_port() -> None:
    port = FakePort()
    edges: list[float] = []
    cap = PpsCapture(lambda: port, "cts", edges.append, edge="falling")
    assert cap.poll_once(None) is False
    port.cts = True
    assert cap.poll_once(False) is True and not edges
    port.cts = False
    cap.poll_once(True)
    assert len(edges) == 1

    class Pty:
        @property
        def cd(self) -> bool:
            raise OSError(25, "Inappropriate ioctl for device")

    cap = PpsCapture(lambda: Pty(), "dcd", edges.append)
    assert cap.poll_once(None) is None and not cap.supported and cap.counts["unsupported"] == 1
