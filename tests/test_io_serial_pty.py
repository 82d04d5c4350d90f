"""Serial input through a real pseudo-terminal pair: 115200 Bd, 200 Hz raw IMU frames, unplug and replug.

The device path is a symlink, as /dev/serial/by-id/... is for a USB adapter;
"unplugging" closes the pty master (the reader's next read fails with EIO),
"replugging" creates a new pty and points the symlink at it.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from seapath.io.imu_frame import FrameResult, ImuFrameDecoder
from seapath.io.transports import SerialReader, serial_pair
from seapath.service.sources import SimulatorEmitter


class Cable:
    """The emitter's end of the line: writes go to the current pty master, or fail when unplugged."""

    def __init__(self, link: Path) -> None:
        self.link = link
        self.fd: int | None = None
        self.slave: int | None = None

    def plug(self) -> None:
        master, slave, path = serial_pair()
        tmp = self.link.with_suffix(".new")
        os.symlink(path, tmp)
        os.replace(tmp, self.link)
        self.fd, self.slave = master, slave

    def unplug(self) -> None:
        fd, self.fd = self.fd, None
        for x in (fd, self.slave):
            if x is not None:
                os.close(x)
        self.slave = None

    def write(self, data: bytes) -> None:
        if self.fd is None:
            raise OSError(5, "unplugged")
        os.write(self.fd, data)


def wait_for(cond, timeout: float) -> float:
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise AssertionError("timed out")
        time.sleep(0.002)
    return time.monotonic() - t0


def test_pty_115200_200hz_unplug_replug(tmp_path: Path) -> None:
    cable = Cable(tmp_path / "ttyIMU")
    cable.plug()
    reader = SerialReader("imu", str(cable.link), baud=115200, reconnect_s=0.25)
    reader.start()
    wait_for(lambda: reader.connected, 2.0)
    assert reader.port.baudrate == 115200 and reader.port.parity == "N"
    os.close(cable.slave)                                   # the reader holds the line open now
    cable.slave = None
    emitter = SimulatorEmitter(cable.write, speedup=1.0).start()
    chunks = []
    time.sleep(1.5)
    cable.unplug()
    t_unplug = time.monotonic()
    wait_for(lambda: not reader.connected, 1.0)
    time.sleep(0.5)
    chunks += reader.drain()
    cable.plug()
    t_replug = time.monotonic()
    recovered = wait_for(lambda: reader.counters["connects"] == 2 and not reader.queue.empty(), 2.0)
    time.sleep(1.5)
    emitter.stop()
    time.sleep(0.1)
    chunks += reader.drain()
    reader.stop()
    cable.unplug()

    assert recovered < 2.0, f"reconnect took {recovered:.3f} s"
    print(f"pty replug -> first data: {recovered * 1000:.0f} ms; reader {dict(reader.counters)}")
    dec = ImuFrameDecoder()
    results = [r for c in chunks for r in dec.feed(c.data, c.t_rx)]
    frames = [r.frame for r in results if isinstance(r, FrameResult)]
    assert reader.counters["disconnects"] == 1 and reader.counters["dropped_chunks"] == 0
    # every frame is either received or counted lost from the sequence counter: the outage (and what
    # the pty held before the port was reopened, which pyserial flushes on open) is lost, never garbage
    sent = emitter.frames + emitter.write_errors
    assert len(frames) + dec.stats["lost_frames"] == sent and dec.counts["accepted"] == len(frames)
    assert dec.stats["lost_frames"] >= emitter.write_errors > 0
    assert dec.stats["lost_frames"] <= 200 * (t_replug - t_unplug + recovered + 0.05)   # only the outage
    dt = [b.t - a.t for a, b in zip(frames, frames[1:])]
    assert abs(sorted(dt)[len(dt) // 2] - 0.005) < 1e-9                # 200 Hz sensor time
    rx = [c.t_rx for c in chunks if c.t_rx > t_replug]
    rate = sum(1 for f in frames if f.t > frames[-1].t - 1.0)
    assert 190 <= rate <= 201 and rx                                # real-time 200 Hz after the replug
    assert 45 * 200 < 115200 / 10                                    # the frame rate fits 115200 Bd 8N1


def test_seapath_run_with_a_serial_imu_on_a_pty(tmp_path: Path) -> None:
    """``seapath run --config`` as a user runs it: the simulator emits 200 Hz frames into a pty."""
    import subprocess
    import sys
    master, slave, path = serial_pair()
    cfg = tmp_path / "seapath.toml"
    cfg.write_text(f'''
[[input]]
name = "imu"
kind = "serial"
role = "imu"
path = "{path}"
baud = 115200

[[output]]
kind = "stdout"
telegrams = ["PSXN20", "PSXN23"]
rate_hz = 10.0

[mru]
level_time_s = 1.0

[log]
directory = "{tmp_path / 'logs'}"
''')
    proc = subprocess.Popen([sys.executable, "-m", "seapath", "run", "--config", str(cfg), "--duration", "4"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    emitter = SimulatorEmitter(lambda b: os.write(master, b)).start()
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        emitter.stop()
        os.close(master)
        os.close(slave)
    assert proc.returncode == 0, err
    lines = out.splitlines()
    assert sum(line.startswith("$PSXN,23,") for line in lines) >= 20
    assert any(line.startswith("$PSXN,23,") and line != "$PSXN,23,,,,*38" for line in lines)   # levelled
    assert "LEVELLING" in err and "'imu': {'connected'" in err
    assert list((tmp_path / "logs").glob("recording-*/part-00001.sprec"))
