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
"""
from __future__ import annotations

import logging
import os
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
