"""Coasting on real data: the car recording with GNSS withheld for 30 s while moving (issue: integrity).

Replays ``shared/datasets/gnss_imu_drive`` (car roof, low-cost MEMS IMU at 100 Hz,
RTK GNSS at 4 Hz; provenance and licence in that folder's README) with
``config/examples/gnss_imu_drive.toml``, once per outage, withholding both the
positions and the velocities for ``--length`` seconds starting ``--starts``
seconds after the first fix. Scores, per outage, the largest horizontal error of
the output against the withheld RTK fixes with the horizontal 1-sigma the output
stated there and the largest error/sigma, the error at its end, and the time
after the outage until the output is back within 0.5 m of the fixes; beside them
the median error with all fixes. The target of the issue: median of the largest
errors <= 10 m.

    python -m benchmarks.car_outages [--data ../shared/datasets/gnss_imu_drive] [--starts 120,212,302]

What was found (README row; figures from this command): from the aided attitude at
the start of an outage, integrating the recorded gyros alone (the smoother's biases
removed, no erection) reproduces the core's attitude through the outage (roll to 0.05,
pitch and heading to 0.3 deg),
and it departs from the GNSS-aided attitude by about 1 deg within 5-10 s, in the
90 deg turn of the first outage and the hard braking of the third; integrating the
accelerometers with the aided attitude instead stays within 0.35 m/s over 30 s.
Disabling the erection during the outage changes nothing. The dataset's README
finds the accelerometers reading 5-7 % high against the GNSS accelerations (f_x 1.07,
f_y 1.05): a scale error the smoother, which has biases but no scale factors,
absorbs as tilt while aided, so the aided attitude is not a truth either. That
ratio is not a scale factor to correct, though: the same replay with dv_x / 1.07
and dv_y / 1.05 coasted worse (largest errors 100.5, 80.7, 49.9 m against 76.6,
77.0, 34.6 m), so online scale-factor states are not the missing piece here. Nor is
the gyro noise (1.47 deg/s on y at 100 Hz with the engine running): 84 % of it is
narrow-band at 30-40 Hz and integrates to 0.04 deg over 5 s of the static start.
What the coasting is sensitive to is the IMU's time against GNSS: the converted
file carries the author's -0.125 s logging-delay correction; the same replays with
the IMU times moved by +0.04, +0.10, +0.125 and +0.20 s gave medians of 55.6, 42.2,
24.5 and 31.3 m (and -0.04 s: 84.1 m). A latency between the two that the smoother
does not model is absorbed as tilt and bias in every acceleration, which is what
then coasts badly. Tried and not kept: the latency as a variable of the graph (per
state, chained like the lever arm; the position factor ``- c d``, the velocity
factor ``- a d`` with the antenna's velocity c and acceleration a). It found
28 +- 2 ms and coasted to a median of 58.3 m (58.7, 58.3, 30.0), but on the data
shifted by +0.125 s it found -33 ms instead of about -97 ms: on a car the latency
trades with the along-track lever arm (both move the antenna along the velocity)
and did not come out as a clean offset, and our simulator has no GNSS latency to
check it against. Both are the next step for it.

The dataset is not part of this repository; without it the benchmark says so and exits 2.
Prints a table and writes ``benchmarks/results/car_outages.json``.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np

from seapath import config
from seapath.io import textfiles
from seapath.outputs.solution import read_solution
from seapath.service.replay import ReplayInputs, run_replay

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
CONFIG = ROOT / "config" / "examples" / "gnss_imu_drive.toml"
LEVER = (0.0, -0.05, 0.0)
EARTH_R = 6.371e6


def horizontal_error_at_fixes(sol: dict, fixes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, horizontal distance [m], the output's stated horizontal 1-sigma [m]) at each fix epoch."""
    idx = np.minimum(np.searchsorted(sol["t"], fixes.t), len(sol["t"]) - 1)
    ok = np.abs(sol["t"][idx] - fixes.t) < 0.006
    dn = (np.radians(sol["lat"][idx[ok]]) - fixes.lat[ok]) * EARTH_R
    de = (np.radians(sol["lon"][idx[ok]]) - fixes.lon[ok]) * EARTH_R * np.cos(fixes.lat[ok])
    return fixes.t[ok], np.hypot(dn, de), sol["sigma_horizontal"][idx[ok]]


def withheld(src: Path, dst: Path, t0: float, t1: float) -> None:
    """``src`` without its data lines with t0 <= t < t1, written to ``dst``."""
    keep = [l for l in src.read_text().splitlines()
            if l.startswith("#") or not l.strip() or not (t0 <= float(l.split()[0]) < t1)]
    dst.write_text("\n".join(keep) + "\n")


def replay(data: Path, work: Path, gap: tuple[float, float] | None) -> dict:
    gnss, vel = data / "gnss.txt", data / "gnss_vel.txt"
    if gap is not None:
        withheld(gnss, work / "gnss.txt", *gap)
        withheld(vel, work / "gnss_vel.txt", *gap)
        gnss, vel = work / "gnss.txt", work / "gnss_vel.txt"
    out = work / "solution.csv"
    rep = run_replay(ReplayInputs(str(data / "imu.txt"), gnss=str(gnss), gnss_vel=str(vel)), out,
                     config.load(CONFIG), lever_arm_antenna=LEVER, progress=False)
    sol = read_solution(out)
    t, err, sig = horizontal_error_at_fixes(sol, textfiles.read_gnss_positions(data / "gnss.txt"))
    row = {"restarts": int(rep.smoother.get("restarts", 0)), "integrity": list(rep.integrity)}
    if gap is None:
        row["median_error_m"] = float(np.median(err))
        return row
    inside = (t >= gap[0]) & (t < gap[1])
    after = t >= gap[1]
    back = t[after][np.flatnonzero(err[after] < 0.5)]
    k = int(np.argmax(err[inside]))
    row.update(start_s=gap[0], max_error_m=float(err[inside].max()),
               end_error_m=float(err[inside][-1]), sigma_at_max_m=float(sig[inside][k]),
               error_over_sigma_max=float(np.max(err[inside] / sig[inside])),
               recovered_after_s=float(back[0] - gap[1]) if back.size else None)
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "datasets" / "gnss_imu_drive")
    ap.add_argument("--starts", default="120,212,302", help="outage starts, seconds after the first fix")
    ap.add_argument("--length", type=float, default=30.0)
    ap.add_argument("--json", type=Path, default=RESULTS / "car_outages.json")
    args = ap.parse_args(argv)
    if not (args.data / "imu.txt").exists():
        print(f"dataset not found at {args.data}", file=sys.stderr)
        return 2
    t_first = float(textfiles.read_gnss_positions(args.data / "gnss.txt").t[0])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base = replay(args.data, Path(tmp), None)
        for s in (float(x) for x in args.starts.split(",")):
            rows.append(replay(args.data, Path(tmp), (t_first + s, t_first + s + args.length)))
            rows[-1]["start_s"] = s
    print(f"car recording, all fixes: median horizontal error {base['median_error_m']:.3f} m")
    print(f"{'outage':>8} {'max m':>8} {'sigma m':>8} {'err/sig':>8} {'end m':>8} {'back s':>8} {'restarts':>9}")
    for r in rows:
        back = "never" if r["recovered_after_s"] is None else f"{r['recovered_after_s']:.1f}"
        print(f"{r['start_s']:8.0f} {r['max_error_m']:8.1f} {r['sigma_at_max_m']:8.1f} {r['error_over_sigma_max']:8.2f} "
              f"{r['end_error_m']:8.1f} {back:>8} {r['restarts']:9d}")
    med = float(np.median([r["max_error_m"] for r in rows]))
    print(f"median of the largest errors: {med:.1f} m (target <= 10 m)")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"machine": platform.platform(), "length_s": args.length,
                                     "with_fixes": base, "outages": rows,
                                     "median_max_error_m": med}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
