"""The MRU core's per-block output (:class:`MruBlock`) and the builder that collects it.

:class:`~seapath.fusion.mru.Mru` makes one row per IMU sample in plain floats
(cheap) and turns the rows into arrays once per block.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .strapdown import Vec

Array = NDArray[np.float64]


@dataclass
class MruBlock:
    """Outputs of one block of IMU samples (arrays of length N; nan while levelling)."""

    t: Array
    roll: Array
    pitch: Array
    heading: Array
    rate_b: Array         # (N, 3) compensated body rate omega_ib_b [rad/s]
    f_n: Array            # (N, 3) specific force at the IMU in n [m/s^2]
    a_down: Array         # (N,) vertical kinematic acceleration at the IMU, + down [m/s^2]
    status: list[str]
    dtheta_b: Array | None = None   # (N, 3) a-priori compensated increments (eq. 2), before run-time bias
    dv_b: Array | None = None



class BlockBuilder:
    """Collects per-sample outputs in one flat list of floats (cheap) and turns it into arrays once.

    Each sample adds 10 values: roll, pitch, heading, w_b, f_n, a_down (the columns of :meth:`build`).
    """

    _NAN3 = (math.nan, math.nan, math.nan)

    def __init__(self, n: int) -> None:
        self.values: list[float] = []
        self.status: list[str] = []

    def add(self, roll: float, pitch: float, heading: float, w_b: Vec, f_n: Vec, a_down: float,
            status: str) -> None:
        self.values += (roll, pitch, heading, *w_b, *f_n, a_down)
        self.status.append(status)

    def nan(self, status: str, w_b: Vec = _NAN3, f_n: Vec = _NAN3) -> None:
        self.values += (math.nan, math.nan, math.nan, *w_b, *f_n, math.nan)
        self.status.append(status)

    def build(self, t: Array) -> MruBlock:
        a = np.array(self.values, dtype=float).reshape(-1, 10)
        return MruBlock(t=t, roll=a[:, 0], pitch=a[:, 1], heading=a[:, 2], rate_b=a[:, 3:6],
                        f_n=a[:, 6:9], a_down=a[:, 9], status=self.status)
