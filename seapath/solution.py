"""The solution file: CSV with a header, one row per IMU epoch.

Columns (degrees, metres, m/s; heave + down at the IMU point)::

    t,lat,lon,h,vn,ve,vd,roll,pitch,heading,heave,
    heave_rate,sigma_roll,sigma_pitch,sigma_heading,sigma_horizontal,quality,status

``sigma_roll``/``sigma_pitch``/``sigma_heading`` are the 1-sigma attitude errors
about north, east and down in degrees (about the body axes for small tilts);
``sigma_horizontal`` is the horizontal position 1-sigma [m]; ``quality`` is the GGA
quality (0 invalid, 1/2/4/5 GNSS, 6 dead reckoning); ``status`` is the attitude
state (LEVELLING, ALIGNING, NOMINAL). Unknown values are empty fields.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import TextIO

import numpy as np

from .processor import SolutionBlock

COLUMNS = ("t", "lat", "lon", "h", "vn", "ve", "vd", "roll", "pitch", "heading", "heave", "heave_rate",
           "sigma_roll", "sigma_pitch", "sigma_heading", "sigma_horizontal", "quality", "status")
_FORMATS = ("%.5f", "%.9f", "%.9f", "%.3f", "%.4f", "%.4f", "%.4f", "%.5f", "%.5f", "%.5f", "%.4f", "%.4f",
            "%.5f", "%.5f", "%.5f", "%.3f")


class SolutionWriter:
    """Appends solution blocks to a CSV file; flushes on request and on close."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: TextIO = open(self.path, "w", encoding="ascii", newline="\n")
        self._f.write(",".join(COLUMNS) + "\n")
        self.rows = 0

    def write(self, b: SolutionBlock) -> None:
        deg = 180.0 / math.pi
        cols = np.column_stack([b.t, b.lat * deg, b.lon * deg, b.h, b.vel_n, b.roll * deg, b.pitch * deg,
                                b.heading * deg, b.heave, b.heave_rate, b.sigma_att * deg, b.sigma_h])
        lines = []
        for row, q, st in zip(cols.tolist(), b.quality.tolist(), b.status):
            fields = [("" if not math.isfinite(x) else fmt % x) for fmt, x in zip(_FORMATS, row)]
            fields.append(str(q))
            fields.append(st)
            lines.append(",".join(fields))
        if lines:
            self._f.write("\n".join(lines) + "\n")
        self.rows += len(lines)

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self) -> "SolutionWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_solution(path: str | Path) -> dict[str, np.ndarray]:
    """Read a solution CSV back into columns (numbers as float arrays, nan for empty)."""
    with open(path, encoding="ascii") as f:
        header = f.readline().strip().split(",")
        rows = [line.rstrip("\n").split(",") for line in f if line.strip()]
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        col = [r[j] if j < len(r) else "" for r in rows]
        if name == "status":
            out[name] = np.array(col)
        else:
            out[name] = np.array([float(x) if x else math.nan for x in col])
    return out
