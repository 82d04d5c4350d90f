"""The speed log in the MRU core: the latest speeds, their filtered derivatives, and
eq. (12)'s manoeuvre acceleration made of them (the seed paper's block 11 correction of
the direction of gravity during turns and speed changes).
"""
from __future__ import annotations

import math

from .strapdown import Vec
from .types import SpeedLog


class SpeedLogState:
    """Latest speed-log speeds and their filtered time derivatives."""

    def __init__(self, tau_s: float) -> None:
        self.tau_s = tau_s
        self.t = -math.inf
        self.u = self.w = math.nan
        self.du = self.dw = 0.0

    def add(self, m: SpeedLog) -> None:
        w = m.transverse if math.isfinite(m.transverse) else 0.0
        dt = m.t - self.t
        if math.isfinite(self.u) and 0.0 < dt < 10.0:
            k = dt / (self.tau_s + dt)
            self.du += k * ((m.longitudinal - self.u) / dt - self.du)
            self.dw += k * ((w - self.w) / dt - self.dw)
        elif not (0.0 < dt < 10.0):
            self.du = self.dw = 0.0
        self.t, self.u, self.w = m.t, m.longitudinal, w

    def acceleration_n(self, t: float, heading: float, yaw_rate: float, timeout_s: float) -> Vec:
        """Eq. (12): horizontal kinematic acceleration from the speed log and the yaw rate (zero
        without a log reading younger than ``timeout_s``)."""
        if not (math.isfinite(self.u) and t - self.t < timeout_s):
            return (0.0, 0.0, 0.0)
        ax = self.du - yaw_rate * self.w
        ay = self.dw + yaw_rate * self.u
        ch, sh = math.cos(heading), math.sin(heading)
        return (ch * ax - sh * ay, sh * ax + ch * ay, 0.0)

    def velocity_n(self, t: float, heading: float, timeout_s: float) -> Vec | None:
        """The log's water-relative velocity in n at ``heading`` (None without a recent reading)."""
        if not (math.isfinite(self.u) and t - self.t < timeout_s):
            return None
        ch, sh = math.cos(heading), math.sin(heading)
        return (ch * self.u - sh * self.w, sh * self.u + ch * self.w, 0.0)
