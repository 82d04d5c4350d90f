"""The solution CSV: the column-wise writer gives the text of formatting field by field.

:class:`~seapath.outputs.solution.SolutionWriter` formats each column once per run of
identical values and each repeated column once; the reference here formats
every field of every row (``fmt % x``, empty where not finite) and joins them,
the definition of the file. Blocks with unknown values, negative zeros, runs,
repeated columns, monitoring points, no motion and no health.
"""
from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import numpy as np

from seapath.fusion.lever import POINT_QUANTITIES, MotionBlock, point_columns
from seapath.io.codec import DEG_PER_RAD
from seapath.outputs.solution import (_FORMATS, _POINT_FORMATS, BASE_COLUMNS, MOTION_COLUMNS, SolutionWriter,
                                      motion_header)
from seapath.service.processor import SolutionBlock

NAMES = ("cg", "crane")


def tricky(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Values with NaN, inf, signed zeros, runs of one value and rounding edges of the 4-decimal formats."""
    x = rng.normal(size=shape) * 10.0 ** rng.integers(-6, 3, size=shape)
    pick = rng.random(shape)
    x[pick < 0.05] = math.nan
    x[(pick >= 0.05) & (pick < 0.07)] = -0.0
    x[(pick >= 0.07) & (pick < 0.08)] = 0.0
    x[(pick >= 0.08) & (pick < 0.09)] = math.inf
    x[(pick >= 0.09) & (pick < 0.11)] = 0.03125              # a tie of %.4f (round half even)
    x[(pick >= 0.11) & (pick < 0.12)] = -0.00004
    if rng.random() < 0.4 and x.size:                          # a column of runs
        x[...] = np.repeat(x[::7], 7, axis=0)[:shape[0]]
    return x


def motion(rng: np.random.Generator, n: int) -> MotionBlock:
    parts = {}
    for f in fields(MotionBlock):
        if f.name == "names":
            continue
        shape = (n, len(NAMES), 3) if f.name == "point_vel_n" else (n, len(NAMES)) if f.name.startswith("point") \
            else (n,)
        flag = f.name in ("heave_adaptive", "heave_settled", "surge_sway_settled", "divergence_alarm")
        parts[f.name] = rng.random(shape) < 0.5 if flag else tricky(rng, shape)
    parts["point_heave"][:, 0] = parts["heave"]                 # the CG at the IMU: columns repeated
    parts["point_lat"][:, 0] = rng.normal(size=n)
    return MotionBlock(names=NAMES, **parts)


def block(rng: np.random.Generator, n: int, with_motion: bool, with_health: bool) -> SolutionBlock:
    b = SolutionBlock(t=np.arange(n) * 0.005 + rng.random(), lat=tricky(rng, (n,)), lon=tricky(rng, (n,)),
                      h=tricky(rng, (n,)), vel_n=tricky(rng, (n, 3)), roll=tricky(rng, (n,)),
                      pitch=tricky(rng, (n,)), heading=tricky(rng, (n,)), heave=tricky(rng, (n,)),
                      heave_rate=tricky(rng, (n,)), rate_b=tricky(rng, (n, 3)),
                      sigma_att=np.repeat(tricky(rng, (1, 3)), n, axis=0), sigma_h=tricky(rng, (n,)),
                      quality=rng.integers(0, 7, n), status=list(rng.choice(["NOMINAL", "ALIGNING"], n)),
                      motion=motion(rng, n) if with_motion else None,
                      health=list(rng.choice(["NOMINAL", "DEGRADED"], n)) if with_health else None)
    if with_motion:
        b.motion.point_lat[:, 0] = b.lat                         # lat in degrees on both sides
    return b


def field(fmt: str, x: float) -> str:
    return fmt % x if math.isfinite(x) else ""


def reference_lines(b: SolutionBlock, names: tuple[str, ...]) -> list[str]:
    """Row by row, field by field: the definition of the file."""
    d = DEG_PER_RAD
    head = np.column_stack([b.t, b.lat * d, b.lon * d, b.h, b.vel_n, b.roll * d, b.pitch * d,
                            b.heading * d, b.heave, b.heave_rate, b.sigma_att * d, b.sigma_h]).tolist()
    health = b.health if b.health is not None else [""] * b.t.size
    n_motion = len(MOTION_COLUMNS) + len(names) * len(POINT_QUANTITIES)
    tails = [[""] * n_motion] * b.t.size
    if b.motion is not None:
        cols = [(np.asarray(getattr(b.motion, c), dtype=float), fmt) for c, fmt in MOTION_COLUMNS]
        per_point = point_columns(b.motion)
        cols += [(per_point[f"{p}_{q}"] * (DEG_PER_RAD if q in ("lat", "lon") else 1.0), _POINT_FORMATS[q])
                 for p in names for q in POINT_QUANTITIES]
        tails = [[field(fmt, float(c[i])) for c, fmt in cols] for i in range(b.t.size)]
    return [",".join([*(field(fmt, x) for fmt, x in zip(_FORMATS, row)), str(q), st, hs, *tail])
            for row, q, st, hs, tail in zip(head, b.quality.tolist(), b.status, health, tails)]


def test_writer_text_is_the_field_by_field_text(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    blocks = [block(rng, n, m, h) for n, m, h in [(200, True, True), (1, True, True), (0, True, True),
                                                   (57, False, True), (300, True, False), (3, False, False)]]
    path = tmp_path / "s.csv"
    with SolutionWriter(path) as w:
        for b in blocks:
            w.write(b)
    lines = path.read_text(encoding="ascii").split("\n")
    assert lines[0] == ",".join(BASE_COLUMNS + motion_header(NAMES)) and lines[-1] == ""
    assert lines[1:-1] == [line for b in blocks for line in reference_lines(b, NAMES)]
    assert w.rows == sum(b.t.size for b in blocks) == len(lines) - 2
    text = path.read_text()
    assert "-0.0000" in text and "0.0312," in text and ",," in text
