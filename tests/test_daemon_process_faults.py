"""Process-level faults of ``seapath run``, as systemd and the sea inflict them (issue 9).

The daemon runs as a user runs it, ``seapath run --config FILE`` in a subprocess,
with live inputs on loopback only: 200 Hz raw IMU frames through a real
pseudo-terminal (the serial IMU) and the GNSS NMEA over UDP to 127.0.0.1, both
from :class:`seapath.service.sources.SimulatorEmitter` at real time; its telegrams go
by UDP to a socket of the test. Faults:

* ``kill -9``: the raw recording is readable up to the last flush (<= 1 s),
  the solution CSV up to its last complete line;
* SIGTERM: exit 0 within 2 s, recording and solution complete, no process left;
* a full disk under ``[log] directory`` (a 256 KiB tmpfs; needs root and mount):
  the daemon keeps navigating and sending telegrams, and says so on stderr.

The daemon runs in its own session, so the test can kill whatever it leaves
behind (the smoother process) by process group.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from seapath.io.transports import serial_pair
from seapath.service.recording import open_recording, replay_recording
from seapath.service.sources import SimulatorEmitter, fd_writer
from loopback import UdpSink, free_udp_port

START_TIMEOUT_S = 30.0


class LiveDaemon:
    """``seapath run`` fed by a simulated serial IMU (pty) and UDP GNSS, telegrams to a UdpSink."""

    def __init__(self, tmp: Path, logs: Path) -> None:
        self.tmp, self.logs = tmp, logs
        self.master, self.slave, pty_path = serial_pair()
        os.set_blocking(self.master, False)      # a dead daemon must not block the emitter (write errors)
        self.gnss_port = free_udp_port()
        self.sink = UdpSink()
        self.config = tmp / "seapath.toml"
        self.config.write_text(f'''
[[input]]
name = "imu"
kind = "serial"
role = "imu"
path = "{pty_path}"
baud = 115200

[[input]]
name = "gnss"
kind = "udp"
role = "gnss"
address = "127.0.0.1"
port = {self.gnss_port}

[[output]]
kind = "udp"
address = "127.0.0.1"
port = {self.sink.port}
telegrams = ["GGA", "HDT", "PSXN23"]
rate_hz = 10.0

[vessel]
lever_arm_imu_to_antenna_m = [-10.0, 2.0, -15.0]
initial_latitude_deg = 63.4

[mru]
level_time_s = 1.0

[log]
directory = "{logs}"
status_interval_s = 0.5

[zenoh]
enabled = false
''')
        self.stderr_path = tmp / "stderr.txt"
        self._stderr = open(self.stderr_path, "w")
        self.proc = subprocess.Popen([sys.executable, "-m", "seapath", "run", "--config", str(self.config),
                                      "--duration", "120"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=self._stderr, start_new_session=True, cwd=tmp)
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.emitter: SimulatorEmitter | None = None
        self.emit_start = float("nan")
        self._closed = False

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def wait_started(self) -> None:
        """Until the daemon logged its effective configuration (inputs open), then start the sensors."""
        t0 = time.monotonic()
        while "effective configuration" not in self.stderr():
            if self.proc.poll() is not None:
                raise AssertionError(f"seapath run exited with {self.proc.returncode}:\n{self.stderr()}")
            if time.monotonic() - t0 > START_TIMEOUT_S:
                raise AssertionError("seapath run did not start:\n" + self.stderr())
            time.sleep(0.05)
        time.sleep(0.3)                          # the reader threads open the pty and bind the port
        self.emitter = SimulatorEmitter(fd_writer(self.master),
                                        lambda b: self.tx.sendto(b, ("127.0.0.1", self.gnss_port)))
        self.emit_start = time.monotonic()
        self.emitter.start()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def group_alive(self) -> list[int]:
        """Live (not zombie) processes of the daemon's process group, from /proc."""
        pids = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == self.proc.pid and fields[0] != "Z":
                pids.append(int(stat.parent.name))
        return pids

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self.emitter is not None:
            self.emitter.stop()
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)    # the daemon and anything it left behind
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=10)
        self._stderr.close()
        self.sink.close()
        self.tx.close()
        for fd in (self.master, self.slave):
            os.close(fd)


def recording_dir(logs: Path) -> Path:
    dirs = sorted(logs.glob("recording-*"))
    assert len(dirs) == 1, dirs
    return dirs[0]


def read_ticks(directory: Path) -> tuple[list[float], list[float], list[str]]:
    """(tick host times, DATA chunk receive times, warnings) of a recording."""
    rec = open_recording(directory)
    ticks, data = [], []
    for t, chunks in rec.ticks():
        ticks.append(t)
        data.extend(c.t_rx for _, c in chunks)
    return ticks, data, rec.warnings


def complete_solution_rows(path: Path) -> tuple[list[str], list[list[str]], str]:
    """(header, complete rows, the unfinished tail) of a solution CSV, as a reader after a crash sees it."""
    text = path.read_text(encoding="ascii")
    *lines, tail = text.split("\n")
    header = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    for r in rows:
        assert len(r) == len(header), r
        float(r[0])
    return header, rows, tail


def solution_file(logs: Path) -> Path:
    files = sorted(logs.glob("solution-*Z.csv"))
    assert len(files) == 1, files
    return files[0]


@pytest.fixture
def live(tmp_path: Path):
    daemons: list[LiveDaemon] = []

    def start(logs: Path | None = None) -> LiveDaemon:
        d = LiveDaemon(tmp_path, logs or tmp_path / "logs")
        daemons.append(d)
        d.wait_started()
        return d

    yield start
    for d in daemons:
        d.close()


def test_kill_9_leaves_a_recording_readable_to_the_last_second(live, tmp_path: Path) -> None:
    d = live()
    time.sleep(6.0)
    assert d.alive(), d.stderr()
    frames_at_kill = d.emitter.frames
    t_kill = time.monotonic()
    os.kill(d.proc.pid, signal.SIGKILL)
    d.proc.wait(timeout=5)
    d.emitter.stop()
    assert d.proc.returncode == -signal.SIGKILL
    # nothing it started stays behind (the smoother process, multiprocessing's resource
    # tracker): the workers watch their parent (seapath.service.lifeline); generous, not a race
    deadline = time.monotonic() + 30.0
    while (left := d.group_alive()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not left, f"left behind after kill -9: {[Path(f'/proc/{p}/cmdline').read_bytes()[:80] for p in left]}"

    rec = recording_dir(d.logs)
    ticks, data, warnings = read_ticks(rec)
    assert len(ticks) > 50 and len(data) > 50
    assert t_kill - ticks[-1] <= 1.5, f"last tick {t_kill - ticks[-1]:.2f} s before the kill"
    assert t_kill - data[-1] <= 1.5, f"last data {t_kill - data[-1]:.2f} s before the kill"
    assert all(w.startswith(str(rec)) and "cut short" in w for w in warnings), warnings

    header, rows, tail = complete_solution_rows(solution_file(d.logs))
    assert header[0] == "t" and len(rows) > 200
    t = np.array([float(r[0]) for r in rows])
    dt = float(np.median(np.diff(t)))
    lost_s = (frames_at_kill - len(rows)) * dt
    assert lost_s <= 1.5, f"the solution CSV on disk ends {lost_s:.2f} s of IMU data before the kill"

    report = replay_recording(rec, tmp_path / "replayed.csv")     # the crash recording replays
    assert report.samples > 200
    replayed = (tmp_path / "replayed.csv").read_text().splitlines()
    assert replayed[0].split(",") == header


def test_sighup_reopens_the_log_file_after_logrotate_moved_it(live) -> None:
    d = live()
    log_file = d.logs / "seapath.log"
    deadline = time.monotonic() + 10.0
    while not (log_file.exists() and "effective configuration" in log_file.read_text(errors="replace")):
        assert time.monotonic() < deadline, f"no {log_file}: {d.stderr()[-2000:]}"
        time.sleep(0.1)
    moved = d.logs / "seapath.log.1"
    log_file.rename(moved)                       # what logrotate does, then its postrotate: reload
    d.proc.send_signal(signal.SIGHUP)
    deadline = time.monotonic() + 5.0
    while not (log_file.exists() and "log files reopened" in log_file.read_text(errors="replace")):
        assert d.alive(), d.stderr()[-2000:]
        assert time.monotonic() < deadline, "the daemon did not reopen its log file after SIGHUP"
        time.sleep(0.1)
    assert d.alive() and "effective configuration" in moved.read_text(errors="replace")


def test_sigterm_stops_within_2_s_with_complete_files(live) -> None:
    d = live()
    time.sleep(5.0)
    assert d.alive(), d.stderr()
    frames_at_signal = d.emitter.frames
    t_sig = time.monotonic()
    d.proc.send_signal(signal.SIGTERM)
    try:
        rc = d.proc.wait(timeout=2.0)
    except subprocess.TimeoutExpired:
        d.proc.wait(timeout=30)
        raise AssertionError(f"seapath run took {time.monotonic() - t_sig:.1f} s to stop after SIGTERM")
    stop_s = time.monotonic() - t_sig
    d.emitter.stop()
    assert rc == 0, d.stderr()
    assert "stopped at" in d.stderr()
    deadline = time.monotonic() + 1.0
    while d.group_alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    left = d.group_alive()
    assert not left, f"processes of the daemon outlived it: {left}"

    ticks, data, warnings = read_ticks(recording_dir(d.logs))
    assert warnings == []                                 # every part ends on a complete record
    assert t_sig - ticks[-1] <= 0.5 and ticks[-1] - t_sig <= stop_s
    _, rows, tail = complete_solution_rows(solution_file(d.logs))
    assert tail == ""                                     # the last line is complete
    assert frames_at_signal - len(rows) <= 40             # at most ~0.2 s of frames not navigated


def _mount_tmpfs(where: Path, size: str) -> None:
    if os.geteuid() != 0:
        pytest.skip("a full disk needs a small tmpfs: mount needs root")
    where.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {r.stderr.strip()}")


def _wait_for(d: LiveDaemon, words: str, timeout_s: float) -> bool:
    t0 = time.monotonic()
    while words not in d.stderr() and time.monotonic() - t0 < timeout_s and d.alive():
        time.sleep(0.1)
    return words in d.stderr()


@pytest.fixture
def small_disk(tmp_path: Path):
    """A 1 MiB tmpfs for ``[log] directory``, unmounted at the end (after the daemon is killed)."""
    where = tmp_path / "small"
    _mount_tmpfs(where, "1m")
    yield where
    subprocess.run(["umount", "-l", str(where)], capture_output=True)


def _fill(where: Path, leave_bytes: int) -> Path:
    """Fill the disk up to ``leave_bytes`` free (the daemon's files take the rest within seconds)."""
    st = os.statvfs(where)
    filler = where / "filler.bin"
    filler.write_bytes(b"\0" * max(0, st.f_bavail * st.f_frsize - leave_bytes))
    return filler


def test_full_disk_keeps_navigating_and_says_so(live, small_disk: Path) -> None:
    _fill(small_disk, 128 * 1024)
    d = live(small_disk)
    try:
        assert _wait_for(d, "disk full", 12.0), d.stderr()[-3000:]
        t_full = time.monotonic()
        time.sleep(4.0)
        assert d.alive(), "seapath run died on the full disk:\n" + d.stderr()[-3000:]
        after = d.sink.since(t_full + 1.0)
        assert len(after) >= 3 * 2 * 10, len(after)       # GGA, HDT, PSXN23 at 10 Hz for ~3 s
        assert any(x.startswith(b"$PSXN,23,") and not x.startswith(b"$PSXN,23,,") for x in after)
        err = d.stderr()
        assert "recording: disk full" in err and "navigation continues" in err
        d.proc.send_signal(signal.SIGTERM)                # and a clean stop while the disk is still full
        try:
            rc = d.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            rc = None
        assert rc == 0, "stop on a full disk:\n" + d.stderr()[-2500:]
    finally:
        d.close()                                         # nothing may hold the mount


def test_full_disk_then_space_again_stops_cleanly_with_a_readable_recording(live, small_disk: Path) -> None:
    filler = _fill(small_disk, 128 * 1024)
    d = live(small_disk)
    try:
        assert _wait_for(d, "recording: disk full", 12.0), d.stderr()[-3000:]
        time.sleep(3.0)                                   # several flushes fail
        filler.unlink()                                   # the operator makes room
        assert _wait_for(d, "recording: writing again", 5.0), d.stderr()[-3000:]
        time.sleep(1.0)
        t_sig = time.monotonic()
        d.proc.send_signal(signal.SIGTERM)
        try:
            rc = d.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            rc = None
        assert rc == 0, d.stderr()[-3000:]
        ticks, data, warnings = read_ticks(recording_dir(small_disk))    # what was written replays
        assert t_sig - ticks[-1] <= 0.5, f"recording ends {t_sig - ticks[-1]:.2f} s before the stop"
    finally:
        d.close()
