"""A real client: gpsd (Debian 12: 3.22) reads our NMEA from our TCP server output and reports
our position, speed, course and heading. Skipped, with the reason, where gpsd is not installed
(``apt-get install gpsd gpsd-clients``; .ci/run installs it when it can).

What is sent follows TELEGRAMS.md §6.1: GGA, RMC, VTG, ZDA, HDT; never PASHR (it stops gpsd 3.22's
TPV output) and no GST beside HDT (3.22 writes broken ATT JSON for that pair).
"""
from __future__ import annotations

import json
import shutil
import socket
import subprocess
import threading
import time

import pytest

from seapath.config import OutputSection
from seapath.io.nmea import KNOT_MPS
from seapath.outputs.publisher import Publisher
from test_telegrams import worked_state

pytestmark = pytest.mark.skipif(not (shutil.which("gpsd") and shutil.which("gpspipe")),
                                reason="gpsd/gpspipe not installed (apt-get install gpsd gpsd-clients)")


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_gpsd_reports_our_position_and_heading() -> None:
    sec = OutputSection(kind="tcp_server", address="127.0.0.1", port=0, rate_hz=2.0,
                        telegrams=("GGA", "RMC", "VTG", "ZDA", "HDT"))
    pub = Publisher((sec,))
    stop = threading.Event()

    def feed() -> None:
        s = worked_state()
        t0, u0, k = s.t, s.utc, 0
        while not stop.is_set():
            s.t, s.utc = t0 + 0.1 * k, u0 + 0.1 * k
            pub.publish(s)
            k += 1
            stop.wait(0.1)

    feeder = threading.Thread(target=feed)
    feeder.start()
    gport = free_tcp_port()
    gpsd = subprocess.Popen(["gpsd", "-N", "-n", "-b", "-S", str(gport), f"tcp://127.0.0.1:{pub.ports[0].port}"],
                            stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(0.8)
        out = subprocess.run(["gpspipe", "-w", "-n", "16", f"127.0.0.1:{gport}"], capture_output=True,
                             text=True, timeout=30)
    finally:
        stop.set()
        feeder.join()
        gpsd.terminate()
        gpsd.wait(timeout=5)
        pub.close()
    reports = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    tpv = [r for r in reports if r["class"] == "TPV" and "lat" in r]
    att = [r for r in reports if r["class"] == "ATT"]
    assert tpv and att, out.stdout + out.stderr
    s = worked_state()
    last = tpv[-1]
    assert last["lat"] == pytest.approx(63 + 26.12340 / 60, abs=1e-8)
    assert last["lon"] == pytest.approx(10 + 23.45670 / 60, abs=1e-8)
    assert last["altHAE"] == pytest.approx(52.21) and last["mode"] == 3 and last["status"] == 2
    assert last["speed"] == pytest.approx(10.50 * KNOT_MPS, abs=0.01) and last["track"] == pytest.approx(120.10)
    assert last["time"].startswith("2024-05-14T12:3")
    assert att[-1]["heading"] == pytest.approx(123.45)
    assert s.quality == 2
