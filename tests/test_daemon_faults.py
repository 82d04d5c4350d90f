"""Faults the shipboard daemon must survive, on real transports (pty serial IMU, UDP NMEA, UDP output).

Each test runs :class:`seapath.service.daemon.Daemon` in a thread with live inputs fed by
the simulator at real time, breaks something, and reads what the bridge would
read: the telegrams on a UDP port, with their arrival times.

* the IMU cable is pulled and put back: ``$PSXN,20`` says invalid within
  100 ms and the telegrams go on (invalid) meanwhile; valid again after the replug;
* the IMU clock jumps back (a sensor reboot): counted, the daemon navigates on;
* GNSS stops: GGA quality 6 (coasting) and the GNSS health goes DEGRADED, then INVALID;
* GNSS jumps 200 m: the smoother rejects the fixes (counted), the GNSS health is
  DEGRADED, the output position does not follow the jump.
"""
from __future__ import annotations

import io
import math
import os
import socket
import threading
import time
from pathlib import Path

import pynmea2
import pytest

from seapath import config
from seapath.io.nmea import checksum
from seapath.service.daemon import Daemon
from seapath.service.sources import SimulatorEmitter
from seapath.sim.scenarios import get_scenario, override
from benchmarks.faults import FLOOD
from loopback import UdpSink, free_udp_port
from test_io_serial_pty import Cable, wait_for


class Sink(UdpSink):
    """The telegram sink, read as the bridge reads it."""

    def psxn20(self) -> list[tuple[float, tuple[int, ...]]]:
        out = []
        for t, ln in self.lines:
            if ln.startswith("$PSXN,20,"):
                out.append((t, tuple(int(x) for x in ln.split("*")[0].split(",")[2:6])))
        return out

    def gga(self) -> list[tuple[float, pynmea2.GGA]]:
        return [(t, pynmea2.parse(ln, check=True)) for t, ln in self.lines if ln[3:6] == "GGA"]


def daemon_config(tmp: Path, imu: dict, gnss_port: int, out_port: int, **health) -> config.Config:
    scn = get_scenario("transit")
    return config.from_dict({
        "input": [imu, {"name": "gnss", "kind": "udp", "role": "gnss", "address": "127.0.0.1", "port": gnss_port}],
        "output": [{"kind": "udp", "address": "127.0.0.1", "port": out_port, "rate_hz": 50.0,
                    "telegrams": ["PSXN20", "PSXN23", "GGA"], "low_rate_telegrams": ["GGA"], "low_rate_hz": 5.0}],
        "vessel": {"lever_arm_imu_to_antenna_m": list(scn.lever_imu_to_antenna_b),
                   "lever_arm_imu_to_cg_m": list(scn.lever_imu_to_cg_b),
                   "initial_latitude_deg": scn.start_lat_deg},
        "mru": {"level_time_s": 1.0},
        "health": health,
        "zenoh": {"enabled": False},
        "log": {"directory": str(tmp / "logs"), "status_interval_s": 3600.0},
    })


class Rig:
    """Daemon + emitter + sink, started together; ``stop()`` ends all three."""

    def __init__(self, cfg: config.Config, emitter: SimulatorEmitter, sink: Sink, seconds: float) -> None:
        self.sink, self.emitter = sink, emitter
        self.stop_event = threading.Event()
        self.daemon = Daemon(cfg, duration_s=seconds + 5.0, stdout=io.StringIO(), stderr=io.StringIO(),
                             stop=self.stop_event)
        self.thread = threading.Thread(target=self.daemon.run, name="daemon")

    def start(self) -> "Rig":
        self.thread.start()
        time.sleep(0.5)                          # readers open the ports
        self.emitter.start()
        return self

    def stop(self) -> None:
        self.emitter.stop()
        time.sleep(0.2)
        self.stop_event.set()
        self.thread.join(timeout=20)
        self.sink.close()
        assert not self.thread.is_alive()


def udp_imu(tmp: Path, **health) -> tuple[int, int, Sink, config.Config]:
    """Ports of a UDP IMU and a UDP GNSS input, the telegram sink, the daemon's configuration."""
    imu_port, gnss_port, sink = free_udp_port(), free_udp_port(), Sink()
    imu = {"name": "imu", "kind": "udp", "role": "imu", "address": "127.0.0.1", "port": imu_port}
    return imu_port, gnss_port, sink, daemon_config(tmp, imu, gnss_port, sink.port, **health)


def udp_sender(port: int, transform=None):
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def write(data: bytes) -> None:
        if transform is not None:
            data = transform(data)
        tx.sendto(data, ("127.0.0.1", port))
    return write


def test_imu_cable_pulled_outputs_invalid_within_100_ms_and_back(tmp_path: Path) -> None:
    cable = Cable(tmp_path / "ttyIMU")
    cable.plug()
    gnss_port, sink = free_udp_port(), Sink()
    imu = {"name": "imu", "kind": "serial", "role": "imu", "path": str(cable.link), "baud": 115200,
           "reconnect_interval_s": 0.1}
    cfg = daemon_config(tmp_path, imu, gnss_port, sink.port)
    emitter = SimulatorEmitter(cable.write, udp_sender(gnss_port), speedup=1.0)
    rig = Rig(cfg, emitter, sink, 8.0)
    rig.thread.start()
    wait_for(lambda: rig.daemon.states is not None and os.path.exists(cable.link), 10.0)
    time.sleep(0.5)
    os.close(cable.slave)
    cable.slave = None
    emitter.start()
    try:
        wait_for(lambda: rig.daemon.states.imu.state == "NOMINAL"
                 and any(f[3] < 2 for _, f in sink.psxn20()[-5:]), 10.0)
        time.sleep(0.5)
        cable.unplug()
        t_pull = time.monotonic()
        time.sleep(1.0)
        cable.plug()
        t_plug = time.monotonic()
        wait_for(lambda: rig.daemon.states.imu.state == "NOMINAL", 3.0)
        time.sleep(0.5)
    finally:
        rig.stop()
        cable.unplug()
    flags = sink.psxn20()
    before = [f for t, f in flags if t < t_pull]
    assert before and before[-1][3] < 2                                  # valid attitude before
    invalid = [t for t, f in flags if t > t_pull and f == (2, 2, 2, 2)]
    assert invalid and invalid[0] - t_pull <= 0.100, f"invalid after {invalid[0] - t_pull:.3f} s"
    during = [t for t, f in flags if t_pull < t < t_plug]
    gaps = [b - a for a, b in zip(during, during[1:])]
    assert len(during) >= 40 and max(gaps) < 0.06                       # telegrams go on at 50 Hz
    after = [t for t, f in flags if t > t_plug and f[3] < 2]
    assert after, "attitude never valid again after the replug"
    print(f"invalid {1e3 * (invalid[0] - t_pull):.0f} ms after the pull; valid {after[0] - t_plug:.2f} s "
          f"after the replug; health transitions {rig.daemon.states.report()}")
    assert rig.daemon.states.imu.transitions >= 3


def test_imu_clock_jumps_back_daemon_navigates_on(tmp_path: Path) -> None:
    imu_port, gnss_port, sink, cfg = udp_imu(tmp_path)
    emitter = SimulatorEmitter(udp_sender(imu_port), udp_sender(gnss_port), speedup=2.0)
    rig = Rig(cfg, emitter, sink, 10.0).start()
    try:
        time.sleep(3.0)
        emitter.t_offset -= 30.0                      # the sensor rebooted: its clock is 30 s behind
        t_jump = time.monotonic()
        time.sleep(4.0)
        t_end = time.monotonic()
    finally:
        rig.stop()
    flags = sink.psxn20()
    late = [f for t, f in flags if t_jump + 3.0 < t < t_end]
    assert late, "no telegrams after the clock jump"
    assert late[-1][3] < 2, f"attitude not valid again after the jump: {late[-5:]}"
    pipeline = rig.daemon.health["pipeline"]
    print("after the jump:", pipeline, rig.daemon.snapshot.counters)
    assert pipeline["imu_time_rebased"] == 1 and rig.daemon.snapshot.counters["time_backwards"] == 0


def shift_gga(window: tuple[float, float], dlat_deg: float, emitter_ref: list):
    """An NMEA transform: GGA latitude + ``dlat_deg`` while the sensor time is in ``window``."""
    def transform(data: bytes) -> bytes:
        t = emitter_ref[0].t if emitter_ref else 0.0
        text = data.decode("ascii")
        if not (window[0] <= t < window[1]) or text[3:6] != "GGA":
            return data
        f = text.split("*")[0].split(",")
        lat = int(f[2][:2]) + float(f[2][2:]) / 60.0 + dlat_deg
        f[2] = f"{int(lat):02d}{(lat - int(lat)) * 60.0:08.5f}"
        body = ",".join(f)
        return f"{body}*{checksum(body[1:]):02X}\r\n".encode("ascii")
    return transform


@pytest.mark.parametrize("fault", ["stop", "jump"])
def test_gnss_stops_or_jumps(tmp_path: Path, fault: str) -> None:
    imu_port, gnss_port, sink, cfg = udp_imu(tmp_path, gnss_degraded_after_s=0.5, gnss_invalid_after_s=1.5)
    t0 = get_scenario("transit").t0_s
    # an outage of 10 s; a jump of 1.6 s (8 fixes: longer, and ten rejected in a row restart the smoother
    # on the new position, as they should when the antenna really is elsewhere)
    window = (t0 + 24.0, t0 + (34.0 if fault == "stop" else 25.6))
    ref: list = []
    if fault == "stop":
        scn = override("transit", gnss__outages_s=(window,))
        emitter = SimulatorEmitter(udp_sender(imu_port), udp_sender(gnss_port), scenario=scn, speedup=3.0)
    else:
        emitter = SimulatorEmitter(udp_sender(imu_port), udp_sender(gnss_port, shift_gga(window, 0.002, ref)),
                                   speedup=3.0)
    ref.append(emitter)
    rig = Rig(cfg, emitter, sink, 16.0).start()
    states = []
    imu_lost: list[float] = []     # the test's own sender starved by a loaded machine: the IMU is late
    try:
        deadline = time.monotonic() + 25.0
        wait_for(lambda: math.isfinite(emitter.t), 5.0)
        while time.monotonic() < deadline and emitter.t < window[1] + 10.0:
            states.append((emitter.t, rig.daemon.states.sensors["gnss"].state, rig.daemon.states.state,
                           time.monotonic()))
            if rig.daemon.states.imu.state != "NOMINAL":
                imu_lost.append(time.monotonic())
            time.sleep(0.05)
        t_end = time.monotonic()
    finally:
        rig.stop()
    inside = [(g, s) for t, g, s, _ in states
              if (window[0] + 4.0 < t < window[1] if fault == "stop" else window[0] + 0.6 < t < window[1] + 1.0)]
    assert inside and all(g != "NOMINAL" and s in ("DEGRADED", "ALIGNING") for g, s in inside), inside[-5:]
    tail = [g for t, g, s, _ in states if t > window[1] + 9.0]      # the complaint holds 2 s (3 s of data)
    assert tail and tail[-1] == "NOMINAL", states[-5:]
    t_check = next(w for t, _, _, w in states if t > window[0] - 5.0)      # the smoother is running
    lat = [(t, m.latitude, int(m.gps_qual)) for t, m in sink.gga() if t_check < t < t_end]
    # invalid only where the IMU was (its sender, this test, stalled on a loaded machine): not the GNSS fault's
    valid = [(t, la, q) for t, la, q in lat if not any(-0.3 < t - w < 0.6 for w in imu_lost)]
    assert valid and all(q > 0 for _, _, q in valid), f"position invalid ({len(imu_lost)} IMU-late samples)"
    # a step between consecutive epochs beyond what the ship can sail meanwhile (5 Hz at ~5 m/s;
    # epochs left out above leave a longer interval, on the GGA's own clock)
    utc = {t: (m.timestamp.hour * 3600 + m.timestamp.minute * 60 + m.timestamp.second
               + m.timestamp.microsecond * 1e-6) for t, m in sink.gga() if m.timestamp}
    steps = [abs(b[1] - a[1]) * 111e3 - 10.0 * (utc.get(b[0], 0.0) - utc.get(a[0], 0.0))
             for a, b in zip(valid, valid[1:])]
    assert max(steps) < 20.0, f"the output position jumped {max(steps):.0f} m"
    if fault == "stop":
        assert any(q == 6 for _, _, q in valid), "GGA never said coasting (quality 6)"
        assert "INVALID" in [g for _, g, _, _ in states]
    else:
        rejected = rig.daemon.health["smoother"]["fixes_rejected"]
        print("jump: smoother", rig.daemon.health["smoother"])
        assert rejected >= 6                     # 1.6 s of 5 Hz fixes 200 m off: rejected, counted


def test_every_sensor_absent_sends_the_invalid_forms(tmp_path: Path) -> None:
    """Nothing ever arrives (IMU port open but silent, no GNSS): the bridge gets the invalid
    forms at their rates, as on an IMU loss, not silence (issue 22 item 9)."""
    from seapath.io.transports import serial_pair
    master, slave, pty = serial_pair()
    sink = Sink()
    imu = {"name": "imu", "kind": "serial", "role": "imu", "path": pty, "baud": 115200}
    stop = threading.Event()
    d = Daemon(daemon_config(tmp_path, imu, free_udp_port(), sink.port), duration_s=None,
               stdout=io.StringIO(), stderr=io.StringIO(), stop=stop)
    th = threading.Thread(target=d.run, name="daemon")
    th.start()
    try:
        wait_for(lambda: len(sink.psxn20()) >= 25 and len(sink.gga()) >= 3, 20.0)
    finally:
        stop.set()
        th.join(timeout=20)
        sink.close()
        os.close(master)
        os.close(slave)
    assert not th.is_alive()
    assert {f for _, f in sink.psxn20()} == {(2, 2, 2, 2)}                    # all invalid
    assert {g.gps_qual for _, g in sink.gga()} == {0} and all(not g.lat for _, g in sink.gga())
    assert all(ln.startswith("$PSXN,23,,,,") for _, ln in sink.lines if ln.startswith("$PSXN,23"))
    assert d.states is not None and d.states.imu.state == "ABSENT"


def test_junk_flood_on_the_imu_port_neither_starves_the_outputs_nor_loses_good_frames(tmp_path: Path) -> None:
    """5,000 junk datagrams a second on the IMU's UDP port, each with twenty sync pairs (0.3 ms of
    frame decoding each): the outputs dropped to 4.7 Hz with gaps of 1.7 s and frames were lost.
    Now the reader drops what cannot be frames; every good frame is navigated on (issue 22 item 2)."""
    import subprocess
    import sys
    imu_port, gnss_port, sink, cfg = udp_imu(tmp_path)
    emitter = SimulatorEmitter(udp_sender(imu_port), udp_sender(gnss_port), speedup=1.0)
    rig = Rig(cfg, emitter, sink, 12.0).start()
    try:
        wait_for(lambda: emitter.frames > 400, 10.0)
        t0, f0 = time.monotonic(), emitter.frames
        flood = subprocess.run([sys.executable, "-c", FLOOD, str(imu_port), "5000", "4.0", "sync"],
                               capture_output=True, text=True, timeout=60)
        t1, f1 = time.monotonic(), emitter.frames
        time.sleep(0.5)
    finally:
        rig.stop()
    sent = int(flood.stdout)
    assert sent > 10_000, flood.stderr
    reader = rig.daemon.health["inputs"]["imu"]
    # the kernel may drop some of the flood (a full socket buffer): not ours to count
    assert reader["rejected_datagrams"] >= 0.9 * sent and reader.get("dropped_chunks", 0) == 0, reader
    # good frames kept: none dropped by the reader; a loaded machine's kernel may drop a few (1371 of 1380
    # under two CPU hogs beside the flood), which is not ours to count
    assert reader["frames"]["accepted"] >= 0.98 * emitter.frames, (reader, emitter.frames)
    during = [t for t, _ in sink.psxn20() if t0 + 0.2 < t < t1]
    # a rate, not a race: starved it was 10 % of the configured 50 Hz
    assert len(during) >= 0.5 * 50.0 * (t1 - t0 - 0.2), (len(during), t1 - t0)
