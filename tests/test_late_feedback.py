"""Smoother answers that come epochs late correct the MRU as well as answers on time.

The daemon never waits for its smoother process, so on a loaded computer an answer
can miss one or several GNSS epochs. Each estimate is for its epoch's time: the
attitude history composes the corrections applied since, and it must compose the
rotations the core really applied. It once composed the matrix ``C_smoother C_mru^T``
it was handed instead; that matrix is orthonormal only to rounding, and late
answers feed it back through the history, so its error grew about 1.6 times per
epoch: the attitude went off within seconds and to NaN within minutes.
"""
from __future__ import annotations

import numpy as np

from simrun import blocks, transit_processor


class LateLink:
    """An inline smoother whose answers are handed over ``lag`` batches late."""

    def __init__(self, link, lag: int) -> None:
        self.link, self.lag, self.asked = link, lag, []

    def send(self, kind, *payload) -> None:
        self.link.send(kind, *payload)

    def results(self, seq: int, wait_s: float = 0.0):
        self.asked.append(seq)
        return self.link.results(self.asked.pop(0), wait_s) if len(self.asked) > self.lag else []

    def stats(self):
        return self.link.stats()

    def close(self) -> None:
        self.link.close()


def _run(lag: int, seconds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, object]:
    """Epochs, attitude (N, 3) and velocity (N, 3) of the output, and the processor."""
    src, proc, dec, asm = transit_processor(seed=3, smoother="inline", defer_motion=False)
    if lag:
        proc.gnss.link = LateLink(proc.gnss.link, lag)
    t, att, vel = [], [], []
    for b, events in blocks(src, dec, asm, seconds):
        sol = proc.push(b.imu, events)
        t.append(sol.t)
        att.append(np.column_stack((sol.roll, sol.pitch, sol.heading)))
        vel.append(sol.vel_n)
    return np.concatenate(t), np.concatenate(att), np.concatenate(vel), proc


def test_answers_three_epochs_late_track_the_answers_on_time() -> None:
    """Attitude and velocity; the velocity, held constant from the estimate's epoch, was
    0.4 m/s off in the seaway (it now carries on with the MRU's acceleration)."""
    t, on_time, vel_on_time, _ = _run(0, 90.0)
    t2, late, vel_late, proc = _run(3, 90.0)
    assert np.array_equal(t, t2)
    assert proc.gnss.counters["smoother_feedback"] > 120            # the late answers were applied (2/s)
    aligned = t > t[0] + 45.0
    diff = np.degrees(np.abs(late[aligned] - on_time[aligned]))
    diff[:, 2] = (diff[:, 2] + 180.0) % 360.0 - 180.0
    assert np.all(np.isfinite(diff))
    assert np.max(np.abs(diff[:, :2])) < 0.015 and np.max(np.abs(diff[:, 2])) < 0.02
    assert np.max(np.abs(vel_late[aligned] - vel_on_time[aligned])) < 0.03
    for _, R in proc.gnss.history.corrections:                      # rotations, to rounding
        assert np.max(np.abs(R @ R.T - np.eye(3))) < 1e-12
