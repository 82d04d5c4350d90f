"""The daemon's link to the smoother process: bounded waits, interrupted waits, late answers,
a worker that dies.

A real worker process (``ProcessSmoother``) answers empty batches; lateness is
forced by asking for a batch's answer before sending the batch.
"""
from __future__ import annotations

import math
import os
import signal
import threading
import time
from types import SimpleNamespace

import pytest

from seapath.fusion.smoother import SmootherConfig
from seapath.service.gnss_aiding import GnssAiding, ProcessSmoother
from simrun import blocks, transit_processor


@pytest.fixture(scope="module")
def link():
    ps = ProcessSmoother(SmootherConfig())
    # the worker imports gtsam and builds its graph first: one answered batch proves it is up
    ps.send("batch", 0, [])
    assert ps.results(0, 60.0) == [] and ps.late == 0
    yield ps
    ps.close()


def test_interrupt_ends_the_wait_and_the_answer_comes_later(link: ProcessSmoother) -> None:
    link.interrupt = threading.Event()
    link.interrupt.set()                      # the next IMU sample is already waiting
    try:
        late_before = link.late
        t0 = time.monotonic()
        assert link.results(1, 5.0) == []
        assert time.monotonic() - t0 < 0.5, "an interrupted wait must not last its full 5 s"
        assert link.late == late_before + 1 and link.late_pending
        link.send("batch", 1, [])                   # the answer comes after the wait ended
        t_end = time.monotonic() + 10.0
        while link.late_pending and time.monotonic() < t_end:
            link.results(-1, 0.01)
        assert not link.late_pending
    finally:
        link.interrupt = None


def test_late_answer_applied_at_the_next_settle_without_a_new_batch(link: ProcessSmoother) -> None:
    aiding = GnssAiding.__new__(GnssAiding)          # only the settle schedule is exercised
    aiding.link, aiding.wait_s, aiding._due, aiding._ready = link, 0.0, [], False
    aiding.journal = aiding.script = None
    aiding._t_posted = aiding._t_checked = 12.0
    aiding.mru = SimpleNamespace(t_prev=12.5)
    applied: list[tuple[list, float]] = []
    aiding.apply = lambda est, t_now: applied.append((est, t_now))   # type: ignore[method-assign]
    aiding._due.append((2, 12.0))
    aiding.settle()                                  # its batch is not even sent yet: late
    assert link.late_pending and applied[0] == ([], 12.0)
    link.send("batch", 2, [])
    t_end = time.monotonic() + 10.0
    while link.late_pending and time.monotonic() < t_end:
        time.sleep(0.005)
        aiding.settle()                              # no batch is due: the late answer still comes
    assert not link.late_pending
    assert applied[-1][1] == 12.5                    # applied at the core's present time


def test_a_killed_smoother_process_is_started_anew_and_aids_again() -> None:
    src, proc, dec, asm = transit_processor(seed=2, smoother="process", defer_motion=False)
    proc.gnss.wait_s = 5.0                                 # answers on time: the test is about the restart
    feed = blocks(src, dec, asm, 70.0)
    t0 = None
    try:
        for b, events in feed:
            proc.push(b.imu, events)
            t0 = b.imu.t[0] if t0 is None else t0
            if b.imu.t[-1] - t0 >= 35.0:
                break
        first = proc.gnss.link.proc
        aided = proc.gnss.counters["smoother_feedback"]
        assert aided > 25 and first.is_alive()
        os.kill(first.pid, signal.SIGKILL)
        first.join(5.0)
        last = None
        for b, events in feed:
            last = proc.push(b.imu, events)
        assert proc.gnss.counters.get("smoother_restarts") == 1 and proc.gnss.link.restarts == 1
        assert proc.gnss.link.proc is not first and proc.gnss.link.proc.is_alive()
        assert proc.gnss.counters["smoother_feedback"] > aided + 25        # the new one aids again (2/s)
        assert last is not None and all(math.isfinite(x) for x in (last.roll[-1], last.lat[-1]))
    finally:
        proc.close()
