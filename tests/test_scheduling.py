"""``[scheduling] realtime_priority``: the loop and the IMU reader run SCHED_FIFO, nothing else does.

Where the machine allows real-time scheduling (root or CAP_SYS_NICE, as in CI
here) the threads are checked to get it, their children not to inherit it, and
the old policy to come back; where it does not, the refusal is checked to be
logged and harmless.
"""
from __future__ import annotations

import io
import logging
import os
import threading
import time
from pathlib import Path

import pytest

from seapath import config
from seapath.service.daemon import Daemon
from seapath.service.scheduling import RealtimeThreads
from loopback import free_udp_port

pytestmark = pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="Linux scheduling policies")


def _policy(tid: int) -> int:
    return os.sched_getscheduler(tid) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)


def _fifo_allowed() -> bool:
    out: list[bool] = []

    def probe() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            out.append(True)
        except OSError:
            out.append(False)
    t = threading.Thread(target=probe)
    t.start()
    t.join()
    return out[0]


class _Parked:
    """A thread that waits until told, and can start a child thread on request."""

    def __init__(self) -> None:
        self.go, self.done, self.child_policy = threading.Event(), threading.Event(), -1
        self.spawn = threading.Event()
        self.thread = threading.Thread(target=self._run)
        self.thread.start()

    def _run(self) -> None:
        while not self.done.is_set():
            if self.spawn.wait(0.01):
                self.spawn.clear()
                c = threading.Thread(target=lambda: setattr(self, "child_policy", _policy(0)))
                c.start()
                c.join()
                self.go.set()

    def child(self) -> int:
        self.spawn.set()
        assert self.go.wait(5.0)
        return self.child_policy

    def close(self) -> None:
        self.done.set()
        self.thread.join()


def test_threads_get_fifo_children_do_not_and_the_policy_comes_back(caplog):
    parked = _Parked()
    try:
        tid = parked.thread.native_id
        assert _policy(tid) == os.SCHED_OTHER
        rt = RealtimeThreads(7)
        with caplog.at_level(logging.INFO, logger="seapath.service.scheduling"):
            ok = rt.apply([("parked", tid)])
        if not _fifo_allowed():
            assert not ok and rt.refused and "refused" in caplog.text
            assert _policy(tid) == os.SCHED_OTHER
            return
        assert ok and rt.threads == {"parked": tid}
        assert _policy(tid) == os.SCHED_FIFO and os.sched_getparam(tid).sched_priority == 7
        assert os.sched_getscheduler(tid) & os.SCHED_RESET_ON_FORK
        assert parked.child() == os.SCHED_OTHER          # a thread it starts runs at normal priority
        rt.restore()
        assert _policy(tid) == os.SCHED_OTHER and os.sched_getparam(tid).sched_priority == 0
    finally:
        parked.close()


def test_priority_zero_changes_nothing():
    rt = RealtimeThreads(0)
    assert not rt.apply([("this", 0)])
    assert _policy(0) == os.SCHED_OTHER and not rt.refused


def test_daemon_runs_its_loop_and_imu_reader_fifo(tmp_path: Path):
    cfg = config.from_dict({
        "input": [{"name": "imu", "kind": "udp", "role": "imu", "address": "127.0.0.1", "port": free_udp_port()},
                  {"name": "gnss", "kind": "udp", "role": "gnss", "address": "127.0.0.1",
                   "port": free_udp_port()}],
        "output": [{"kind": "udp", "address": "127.0.0.1", "port": free_udp_port(), "telegrams": ["PSXN20"]}],
        "smoother": {"enabled": False}, "zenoh": {"enabled": False},
        "scheduling": {"realtime_priority": 3, "realtime_cpu": max(os.sched_getaffinity(0)),
                       "cpu_wake_latency_us": 0},
        "log": {"directory": str(tmp_path / "logs")},
    })
    daemon = Daemon(cfg, stdout=io.StringIO(), stderr=io.StringIO())
    thread = threading.Thread(target=daemon.run)
    thread.start()
    try:
        deadline = time.monotonic() + 10.0
        while (daemon.realtime is None or (_fifo_allowed() and len(daemon.realtime.threads) < 2)
               or (not _fifo_allowed() and not daemon.realtime.refused)) and time.monotonic() < deadline:
            time.sleep(0.02)
        rt = daemon.realtime
        assert rt is not None
        if not _fifo_allowed():
            assert rt.refused and thread.is_alive()        # runs on at normal priority
            return
        assert set(rt.threads) == {"loop", "input imu"}
        assert _policy(thread.native_id) == os.SCHED_FIFO
        reader = next(t for t in threading.enumerate() if t.name == "input-imu")
        assert _policy(reader.native_id) == os.SCHED_FIFO
        gnss = next(t for t in threading.enumerate() if t.name == "input-gnss")
        assert _policy(gnss.native_id) == os.SCHED_OTHER     # only the IMU's reader
        assert _policy(0) == os.SCHED_OTHER                  # nor the test's thread
        cpu = {max(os.sched_getaffinity(0))}
        assert os.sched_getaffinity(thread.native_id) == cpu and os.sched_getaffinity(reader.native_id) == cpu
        report = rt.report()
        assert report["threads"] == ["input imu", "loop"] and report["pinned"] == ["input imu", "loop"] and not report["refused"]
        if _pm_qos() is not None:
            assert daemon.wake is not None and daemon.wake.held and _pm_qos() == 0
    finally:
        daemon.stop.set()
        thread.join(timeout=10)
    assert not thread.is_alive()
    assert daemon.wake is not None and not daemon.wake.held              # given back at the stop


def test_config_range():
    with pytest.raises(config.ConfigError, match=r"\[scheduling\] realtime_priority"):
        config.from_dict({"scheduling": {"realtime_priority": 100}})


def test_pinned_cpu_and_the_smoother_process_elsewhere(tmp_path: Path):
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        pytest.skip("needs two CPUs")
    cpu = cpus[-1]
    parked = _Parked()
    try:
        rt = RealtimeThreads(0, cpu)
        rt.apply([("parked", parked.thread.native_id)])
        assert os.sched_getaffinity(parked.thread.native_id) == {cpu}
        rt.restore()
        assert os.sched_getaffinity(parked.thread.native_id) == set(cpus)
    finally:
        parked.close()
    cfg = config.from_dict({"scheduling": {"realtime_cpu": cpu}})
    others = config.smoother_cpus(cfg)
    assert others == frozenset(cpus) - {cpu}
    from seapath.service.gnss_aiding import GnssAiding, ProcessSmoother
    link = ProcessSmoother(GnssAiding.config(cfg), cpus=others)
    try:
        deadline = time.monotonic() + 30.0
        while os.sched_getaffinity(link.proc.pid) != set(others) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert os.sched_getaffinity(link.proc.pid) == set(others)
        link.restart()                                   # a restarted worker keeps off the CPU too
        deadline = time.monotonic() + 30.0
        while os.sched_getaffinity(link.proc.pid) != set(others) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert os.sched_getaffinity(link.proc.pid) == set(others)
    finally:
        link.close()


def test_a_cpu_we_may_not_use_is_a_config_error():
    from seapath.service.daemon import check_runtime
    bad = max(os.sched_getaffinity(0)) + 1
    cfg = config.from_dict({"scheduling": {"realtime_cpu": bad}})
    with pytest.raises(config.ConfigError, match=r"\[scheduling\] realtime_cpu: expected one of the CPUs"):
        check_runtime(cfg)
    assert config.smoother_cpus(config.Config()) is None


# ---------------------------------------------------------------- [scheduling] cpu_wake_latency_us

def _pm_qos() -> int | None:
    """The kernel's current CPU latency limit [us], or None where the device cannot be read and written."""
    from seapath.service.scheduling import PM_QOS_DEVICE
    if not os.access(PM_QOS_DEVICE, os.R_OK | os.W_OK):
        return None
    fd = os.open(PM_QOS_DEVICE, os.O_RDONLY)
    try:
        return int.from_bytes(os.read(fd, 4), "little", signed=True)
    finally:
        os.close(fd)


def test_wake_latency_is_held_while_open_and_given_back(caplog):
    from seapath.service.scheduling import WakeLatency
    before = _pm_qos()
    wake = WakeLatency(0)
    with caplog.at_level(logging.INFO, logger="seapath.service.scheduling"):
        ok = wake.hold()
    if before is None:
        assert not ok and wake.refused and "refused" in caplog.text and not wake.held
        return
    try:
        assert ok and wake.held and wake.granted and _pm_qos() == 0
        assert "idle CPUs poll" in caplog.text
    finally:
        wake.release()
    assert not wake.held and wake.granted and _pm_qos() == before


def test_wake_latency_goes_with_a_killed_process():
    """kill -9 of the daemon leaves no CPUs spinning: the kernel drops the request with the file."""
    import signal
    import subprocess
    import sys
    before = _pm_qos()
    if before is None or before == 0:
        pytest.skip("needs /dev/cpu_dma_latency, with no other holder of 0")
    child = subprocess.Popen([sys.executable, "-c", "import sys, time\nfrom seapath.service.scheduling import WakeLatency\n"
                              "w = WakeLatency(0)\nprint(w.hold(), flush=True)\ntime.sleep(60)"],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "True"
        assert _pm_qos() == 0
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(10)
    deadline = time.monotonic() + 5.0
    while _pm_qos() != before and time.monotonic() < deadline:
        time.sleep(0.02)
    assert _pm_qos() == before


def test_wake_latency_refused_is_logged_and_harmless(tmp_path: Path, caplog):
    from seapath.service.scheduling import WakeLatency
    wake = WakeLatency(0, device=str(tmp_path / "no-such-device"))
    with caplog.at_level(logging.WARNING, logger="seapath.service.scheduling"):
        assert not wake.hold() and not wake.hold()
    assert caplog.text.count("cpu_wake_latency_us 0 refused") == 1      # once
    assert wake.report() == {"cpu_wake_latency_us": 0, "held": False, "granted": False, "refused": wake.refused}
    wake.release()                                                       # nothing to give back
    assert not WakeLatency(-1).hold() and not WakeLatency(-1).refused    # not asked: nothing done
