"""When the smoother's states leave its fixed-lag window, and which states share an update.

Two policies of :class:`~seapath.fusion.smoother.GnssSmoother` that set what an
``IncrementalFixedLagSmoother`` update costs, not what it estimates: the keys' time
stamps (the lag marginalises by stamp) and the states held for the next update.
Both step aside while the states of a GNSS outage, and of the return from it, are
in the window (``last_coast_t``, set by the smoother at each coasting state).
"""
from __future__ import annotations

import math

from .smoother_types import SmootherConfig


class WindowPolicy:
    """Key stamps and held states for one smoother (reset its ``last_stamp`` with the smoother)."""

    def __init__(self, cfg: SmootherConfig) -> None:
        self.cfg = cfg
        self.last_coast_t = -math.inf               # the latest coasting state
        self.last_stamp = -math.inf

    def stamp(self, t: float) -> float:
        """A state's time stamp for the fixed lag: the start of its ``marginalize_every_s`` slot.

        The smoother marginalises the keys older than the lag at each update, and that
        is most of an update's cost; with the states of one slot stamped alike they leave
        the window together, once per slot (the window holds ``lag_s`` to ``lag_s`` plus
        one slot). Not while the states of a GNSS outage and of the return from it are in
        the window: the estimate still moves by metres there, and a slot's states leaving
        at once, each linearised where it was, step the output by up to 0.15 m where one
        at a time gives 0.09 m (``tests/test_outage_recovery.py``). Stamps never decrease.
        """
        g = self.cfg.marginalize_every_s
        if g <= 0.0 or self._exact(t):
            stamp = t
        else:
            stamp = max(math.floor(t / g) * g, self.last_stamp)
        self.last_stamp = stamp
        return stamp

    def hold(self, t: float, dt: float, states: int, fix_sigma_m: float = math.inf) -> bool:
        """Whether the state at ``t`` (``states`` new in the graph, ``dt`` after the last, its
        fix's horizontal 1-sigma ``fix_sigma_m``: inf without a fix) waits for the next
        one's update.

        Up to ``states_per_update`` states go into one update, so the smoother updates and
        gives an estimate twice a second at 5 Hz GNSS instead of five times: every fix,
        velocity and heading still has its state and factors, the update takes them
        together (gtsam's cost of an update hardly grows with the states in it: 0.6 ms
        median for up to four, 0.34 ms for one, in the 600 s transit replay), and the MRU's
        attitude feedback comes every 0.2-0.8 s instead of 0.2 s: the gyro drift in between
        (0.005 deg/s turn-on, estimated) is 1e-4 deg. Over seeds 1-5 (transit with and without
        HDT, circle) each run's RMS roll and pitch moved by at most 5e-4 deg, heading by 2e-3
        deg, position by 1 mm (see ARCHITECTURE).

        Not held:

        * the first state of a ``marginalize_every_s`` slot (its update marginalises the
          slot that left the window: with other new states beside it that update took 3-5 ms
          instead of 0.6; without grouping every state is a slot's first), and the last one
          before a new slot, for the same reason;
        * every state for ``hold_after_coast_s`` after a coasting one: back from an outage
          the estimate still moves by decimetres per second and each update anchors the
          output (``tests/test_outage_recovery.py``: 0.13 m steps held, 0.085 m one by one);
        * a state whose fix is better than ``hold_fix_sigma_min_m`` (RTK): between updates
          the output is carried on the MRU's increments from the latest estimate, and the
          up to 0.6 s more that a held state leaves it there costs centimetres, nothing
          against a code or DGPS fix but as much as an RTK one (the car recording of
          ``tests/test_real_data.py``, 1 cm fixes: median distance to them 0.284 m one by
          one, 0.301 m held).
        """
        slot = self._slot                 # t - dt is the previous state's; the next one's guessed with a margin
        return (states < self.cfg.states_per_update and t - self.last_coast_t > self.cfg.hold_after_coast_s
                and fix_sigma_m >= self.cfg.hold_fix_sigma_min_m and slot(t - dt) == slot(t) == slot(t + 1.5 * dt))

    def _slot(self, t: float) -> float:
        """The ``marginalize_every_s`` slot of ``t`` (``t`` itself without grouping)."""
        g = self.cfg.marginalize_every_s
        return math.floor(t / g) if g > 0.0 else t

    def _exact(self, t: float) -> bool:
        """States of an outage, and of the return from it, are in the window at ``t``."""
        return t - self.last_coast_t <= self.cfg.lag_s + 2.0 * self.cfg.marginalize_every_s
