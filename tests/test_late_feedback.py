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


def _attitude(lag: int, seconds: float) -> tuple[np.ndarray, np.ndarray, object]:
    src, proc, dec, asm = transit_processor(seed=3, smoother="inline", defer_motion=False)
    if lag:
        proc.gnss.link = LateLink(proc.gnss.link, lag)
    t, att = [], []
    for b, events in blocks(src, dec, asm, seconds):
        sol = proc.push(b.imu, events)
        t.append(sol.t)
        att.append(np.column_stack((sol.roll, sol.pitch, sol.heading)))
    return np.concatenate(t), np.concatenate(att), proc


def test_answers_three_epochs_late_track_the_answers_on_time() -> None:
    t, on_time, _ = _attitude(0, 90.0)
    t2, late, proc = _attitude(3, 90.0)
    assert np.array_equal(t, t2)
    assert proc.gnss.counters["smoother_feedback"] > 300            # the late answers were applied
    aligned = t > t[0] + 45.0
    diff = np.degrees(np.abs(late[aligned] - on_time[aligned]))
    diff[:, 2] = (diff[:, 2] + 180.0) % 360.0 - 180.0
    assert np.all(np.isfinite(diff))
    assert np.max(np.abs(diff[:, :2])) < 0.015 and np.max(np.abs(diff[:, 2])) < 0.02
    for _, R in proc.gnss.history.corrections:                      # rotations, to rounding
        assert np.max(np.abs(R @ R.T - np.eye(3))) < 1e-12
