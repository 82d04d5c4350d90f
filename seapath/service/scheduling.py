"""Real-time scheduling of the 200 Hz path (``[scheduling] realtime_priority``).

On a shared two-core machine a sample that arrives while both cores run other
work (the smoother process, zenoh's threads, a bridge client) waits for the
scheduler: with normal priority the daemon's loop thread can sit runnable for
tenths of a millisecond, and the telegram is late. With a SCHED_FIFO priority
the kernel runs the loop thread, and the IMU input's reader thread whose receive
stamp starts the latency, as soon as they are woken.

Only these two threads get it. The flag SCHED_RESET_ON_FORK makes every thread
and process they start (a restarted smoother worker, a reopened zenoh session)
begin at normal priority again, so nothing else runs real-time by inheritance.
Both threads sleep between samples; the kernel's real-time throttling (95 % of
each second by default) keeps a runaway loop from locking up a core.

A refused request (no CAP_SYS_NICE, RLIMIT_RTPRIO too low, not Linux) is logged
once and the daemon runs on at normal priority: latency is a quality of the
service, never a reason to stop navigating.

``[scheduling] cpu_wake_latency_us`` (:class:`WakeLatency`) is the other half.
Between two samples the CPUs idle for about 5 ms; a halted CPU (on a virtual
machine: a vCPU the host has given to somebody else) wakes slowly and with cold
caches, and the whole path then takes longer. The limit is held through the
kernel's PM QoS interface ``/dev/cpu_dma_latency`` for as long as the file is
open: 0 lets the idle CPUs only poll. The kernel drops the request when the
process ends, however it ends (kill -9 included), so a crashed daemon leaves no
spinning CPUs behind.
"""
from __future__ import annotations

import logging
import os
import struct
from typing import Iterable

log = logging.getLogger(__name__)


class RealtimeThreads:
    """Gives threads SCHED_FIFO at one priority (and one CPU) and gives each its old ones back on :meth:`restore`."""

    def __init__(self, priority: int, cpu: int = -1) -> None:
        self.priority, self.cpu = priority, cpu
        self.threads: dict[str, int] = {}             # name -> native thread id, the ones that got it (kept)
        self._saved: list[tuple[int, int, int]] = []  # (tid, policy, priority) before
        self._cpus: list[tuple[int, set[int]]] = []   # (tid, CPUs) before
        self.pinned: list[str] = []                   # the threads put on :attr:`cpu` (kept)
        self.refused = ""

    def apply(self, threads: Iterable[tuple[str, int]]) -> bool:
        """``threads``: (name, native id; 0 = the calling thread). True when all of them got it."""
        threads = list(threads)
        if self.cpu >= 0:
            self._pin(threads)
        if self.priority <= 0:
            return False
        if not hasattr(os, "SCHED_FIFO"):
            self._refuse("this platform has no SCHED_FIFO")
            return False
        policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
        ok = True
        for name, tid in threads:
            try:
                before = (tid, os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
                os.sched_setscheduler(tid, policy, os.sched_param(self.priority))
            except OSError as e:
                self._refuse(f"{name}: {e}")
                ok = False
                continue
            self._saved.append(before)
            self.threads[name] = tid
        if self.threads:
            log.info("real-time scheduling: SCHED_FIFO priority %d for %s", self.priority,
                     ", ".join(self.threads))
        return ok

    def report(self) -> dict:
        """For the daemon's health (the zenoh ``status`` query): what was asked and what was given."""
        return {"realtime_priority": self.priority, "realtime_cpu": self.cpu, "threads": sorted(self.threads),
                "pinned": sorted(self.pinned), "refused": self.refused}

    def _pin(self, threads: list[tuple[str, int]]) -> None:
        """All of them on :attr:`cpu`: the loop wakes on the reader's CPU without an inter-processor interrupt."""
        for name, tid in threads:
            try:
                before = set(os.sched_getaffinity(tid))
                os.sched_setaffinity(tid, {self.cpu})
            except OSError as e:
                log.warning("[scheduling] realtime_cpu %d refused for %s (%s); it runs on any CPU",
                            self.cpu, name, e)
                continue
            self._cpus.append((tid, before))
            self.pinned.append(name)
        if self.pinned:
            log.info("CPU %d for %s", self.cpu, ", ".join(self.pinned))

    def restore(self) -> None:
        """Back to the policies and CPUs they had (the calling thread may go on with other work, as in tests)."""
        for tid, policy, prio in reversed(self._saved):
            try:
                os.sched_setscheduler(tid, policy, os.sched_param(prio))
            except OSError:
                pass          # the thread has ended
        for tid, cpus in reversed(self._cpus):
            try:
                os.sched_setaffinity(tid, cpus)
            except OSError:
                pass
        self._saved.clear()
        self._cpus.clear()

    def _refuse(self, why: str) -> None:
        if not self.refused:
            log.warning("[scheduling] realtime_priority %d refused (%s); running at normal priority, "
                        "latency may suffer (grant CAP_SYS_NICE or LimitRTPRIO, docs/INSTALL.md)",
                        self.priority, why)
        self.refused = why


PM_QOS_DEVICE = "/dev/cpu_dma_latency"


class WakeLatency:
    """Holds a PM QoS limit on the CPUs' wake-up latency [us] while open (``limit_us`` < 0: none asked)."""

    def __init__(self, limit_us: int, device: str = PM_QOS_DEVICE) -> None:
        self.limit_us, self.device = limit_us, device
        self._fd: int | None = None
        self.granted = False               # the kernel took the limit (kept after release)
        self.refused = ""

    @property
    def held(self) -> bool:
        return self._fd is not None

    def hold(self) -> bool:
        """Open the device and write the limit (a 32-bit integer); True when the kernel took it."""
        if self.limit_us < 0 or self._fd is not None:
            return self._fd is not None
        try:
            fd = os.open(self.device, os.O_WRONLY | getattr(os, "O_CLOEXEC", 0))
        except OSError as e:
            return self._refuse(str(e))
        try:
            os.write(fd, struct.pack("=i", self.limit_us))
        except OSError as e:
            os.close(fd)
            return self._refuse(str(e))
        self._fd, self.granted = fd, True
        log.info("CPU wake-up latency held at %d us (%s)%s", self.limit_us, self.device,
                 ": idle CPUs poll" if self.limit_us == 0 else "")
        return True

    def release(self) -> None:
        """Close the device: the kernel's default idle states again."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def report(self) -> dict:
        return {"cpu_wake_latency_us": self.limit_us, "held": self.held, "granted": self.granted,
                "refused": self.refused}

    def _refuse(self, why: str) -> bool:
        if not self.refused:
            log.warning("[scheduling] cpu_wake_latency_us %d refused (%s); the CPUs idle as the kernel "
                        "chooses, latency may suffer (write access to %s, docs/INSTALL.md)",
                        self.limit_us, why, self.device)
        self.refused = why
        return False
