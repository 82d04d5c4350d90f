"""Live run on real transports (pty serial IMU at 115200 Bd, 200 Hz + UDP NMEA), raw recording, and
``seapath replay --recording``: the replayed solution is bit-identical to the live one."""
from __future__ import annotations

import dataclasses
import io
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from seapath import config
from seapath.io.transports import serial_pair
from seapath.service.daemon import Daemon
from seapath.service.recording import open_recording, replay_recording
from seapath.service.sources import SimulatorEmitter, fd_writer
from loopback import free_udp_port


def live_config(tmp: Path, imu_path: str, udp_port: int) -> config.Config:
    return config.from_dict({
        "input": [
            {"name": "imu", "kind": "serial", "role": "imu", "path": imu_path, "baud": 115200},
            {"name": "gnss", "kind": "udp", "role": "gnss", "address": "127.0.0.1", "port": udp_port},
        ],
        "output": [{"kind": "file", "path": str(tmp / "out.nmea"), "telegrams": ["GGA", "HDT", "PSXN23"]}],
        "vessel": {"lever_arm_imu_to_antenna_m": [-10.0, 2.0, -15.0], "initial_latitude_deg": 63.4},
        "log": {"directory": str(tmp / "logs")},
        # the default smoother settings: the loop never waits for the smoother, its answers land
        # where they land, and the recording says where (same bytes all the same)
    })


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    return _live_run(tmp_path_factory.mktemp("live"))


def _live_run(tmp: Path, meanwhile=None, sensor_s: float = 16.0, until=None):
    """``sensor_s`` of the simulator sent at 4x to a daemon on a pty and a UDP port;
    ``meanwhile(daemon)`` runs in a thread of its own while it lasts. With ``until(daemon)``
    the sending stops as soon as that holds (``sensor_s`` is then only a bound): what a test
    waits for must not depend on how fast the machine is."""
    master, slave, path = serial_pair()
    udp_port = free_udp_port()
    speedup = 4.0
    # no wall-clock lifetime: the daemon runs until the emitter has sent everything and the daemon
    # has read it and seen the IMU fall silent (on a loaded machine a fixed 5.5 s ended the daemon
    # before the sender, whose write to the full pty then blocked forever)
    stop = threading.Event()
    daemon = Daemon(live_config(tmp, path, udp_port), duration_s=None,
                    stdout=io.StringIO(), stderr=io.StringIO(), stop=stop)
    thread = threading.Thread(target=daemon.run)
    thread.start()
    time.sleep(0.5)                       # the readers open the pty and bind the UDP port
    os.close(slave)
    side = threading.Thread(target=meanwhile, args=(daemon,), daemon=True) if meanwhile else None
    if side is not None:
        side.start()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    emitter = SimulatorEmitter(fd_writer(master), lambda b: tx.sendto(b, ("127.0.0.1", udp_port)), speedup=speedup)
    if until is None:
        emitter.run(duration_s=sensor_s)
    else:
        sender = threading.Thread(target=emitter.run, kwargs={"duration_s": sensor_s}, daemon=True)
        sender.start()
        while sender.is_alive() and not until(daemon):
            time.sleep(0.05)
        emitter.stop()
        sender.join(timeout=60)
    deadline = time.monotonic() + 120.0   # a bound for a hang, not a speed requirement
    while time.monotonic() < deadline and not (
            daemon.states is not None and daemon.states.imu.state == "INVALID" and _frames(daemon) == emitter.frames):
        time.sleep(0.05)
    stop.set()
    thread.join(timeout=60)
    if side is not None:
        side.join(timeout=60)
    os.close(master)
    tx.close()
    return tmp, daemon, emitter


def _frames(daemon) -> int:
    """IMU frames the daemon's loop has taken in so far (its IMU state machine's good messages)."""
    return -1 if daemon.states is None else daemon.states.imu.n_good


def test_replay_of_the_recording_is_bit_identical(live, tmp_path: Path) -> None:
    tmp, daemon, emitter = live
    logs = tmp / "logs"
    live_solution = next(logs.glob("solution-*Z.csv"))
    recording = next(logs.glob("recording-*"))
    assert open_recording(recording).header["config"]["input"][0]["baud"] == 115200
    replayed = tmp_path / "replayed.csv"
    report = replay_recording(recording, replayed)
    assert live_solution.read_bytes() == replayed.read_bytes()
    a, b = dataclasses.asdict(daemon.snapshot), dataclasses.asdict(report.snapshot)
    assert a.keys() == b.keys()
    for key in a.keys() - {"health", "imu_health"}:    # every float of the last epoch, to the last bit
        assert repr(a[key]) == repr(b[key]), key       # (repr of a float is exact; nan == nan here)
    assert daemon.snapshot.health == "INVALID"         # the health states run on the host clock: the
    assert daemon.states.imu.state == "INVALID"        # emitter stopped before the daemon
    assert report.health["imu"]["frames"] == daemon.health["inputs"]["imu"]["frames"]


def test_a_live_smoother_restart_replays_at_the_same_call(tmp_path: Path) -> None:
    """The smoother process killed in the middle of a live run: the watchdog starts a new one,
    and the recording says at which call, so the replay restarts its inline smoother there
    (before, a live restart was not in the recording and the replay went its own way)."""
    killed = []

    def kill_the_smoother(daemon) -> None:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline:
            gnss = daemon._proc.gnss if daemon._proc is not None else None
            if gnss is not None and gnss.counters["smoother_feedback"] > 10:
                os.kill(gnss.link.proc.pid, signal.SIGKILL)
                killed.append(gnss)
                return
            time.sleep(0.02)

    def fed_back_again(daemon) -> bool:
        return bool(killed) and killed[0].counters["smoother_feedback"] > 20

    # restarted, warm again: the data go on until the new smoother has fed back (at most 240 s of them)
    tmp, daemon, _ = _live_run(tmp_path / "live", kill_the_smoother, sensor_s=240.0, until=fed_back_again)
    assert killed and killed[0].counters["smoother_restarts"] == 1
    assert killed[0].counters["smoother_feedback"] > 20          # the new smoother fed back too
    logs = tmp / "logs"
    replayed = tmp_path / "replayed.csv"
    replay_recording(next(logs.glob("recording-*")), replayed)
    assert next(logs.glob("solution-*Z.csv")).read_bytes() == replayed.read_bytes()


def test_live_health_counts_every_frame_and_sentence(live) -> None:
    tmp, daemon, emitter = live
    h = daemon.health
    imu = h["inputs"]["imu"]
    assert imu["frames"]["accepted"] == emitter.frames and imu.get("lost_frames", 0) == 0
    assert imu["connected"] is False and imu["bytes"] == 45 * emitter.frames
    assert 0 < imu["latency_jitter_s"] < 0.05 and math.isfinite(imu["clock_offset_s"])
    gnss = h["inputs"]["gnss"]
    assert gnss["sentences"]["accepted"] == emitter.lines - gnss["sentences"].get("ignored", 0)
    assert h["recording"]["bytes_written"] > 45 * emitter.frames and not h["recording"]["disk_full"]
    assert h["outputs"][f"file {tmp / 'out.nmea'}"]["dropped"] == 0
    rows = (next((tmp / "logs").glob("solution-*Z.csv"))).read_text().splitlines()
    assert len(rows) - 1 == emitter.frames                          # one solution row per IMU frame
    status = rows[0].split(",").index("status")
    assert rows[-1].split(",")[status] in ("ALIGNING", "NOMINAL")
    out = (tmp / "out.nmea").read_bytes()
    assert out.count(b"$INGGA") > 10 and b"$INGGA,1200" in out       # UTC from the GNSS ZDA/RMC


def test_cli_replay_recording(live, tmp_path: Path) -> None:
    tmp, _, _ = live
    recording = next((tmp / "logs").glob("recording-*"))
    out = tmp_path / "cli.csv"
    r = subprocess.run([sys.executable, "-m", "seapath", "replay", "--recording", str(recording),
                        "--solution", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "IMU samples" in r.stderr and out.read_bytes() == next((tmp / "logs").glob("solution-*Z.csv")).read_bytes()
    r = subprocess.run([sys.executable, "-m", "seapath", "replay", "--recording", str(recording), "--imu", "x",
                        "--solution", str(out)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "expected no --imu" in r.stderr
