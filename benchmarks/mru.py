"""MRU attitude benchmark (issue: MRU core), without GNSS.

Runs the simulator's scenarios with the factory-calibrated MEMS grade through
the same Processor as ``seapath run``, aided only by a heading device and the
speed log, and scores roll, pitch and heading against truth after the first
``--settle`` seconds. Prints a table and writes ``benchmarks/results/mru.json``.

Each case also records the misleading epochs (the core NOMINAL with roll or pitch off by
more than max(0.1 deg, 3 sigma), summed over the seeds), the RMS of error/sigma for roll
and pitch (its range over the seeds; the issue asks 0.5-2), the heading maximum, the
heave error where the heave filter has settled and, where the case has a position, the
horizontal error (RMS and max), so that ``python -m benchmarks`` can tabulate them.

    python -m benchmarks.mru [--seeds 3] [--duration 600] [--settle 120]
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

from benchmarks.common import Run, maxabs, rms, roll_pitch_sigma, run_scenario, tilt_misleads
from seapath.fusion.mru import Mru, MruConfig
from seapath.sim.scenarios import override
from seapath.sim.simulator import LiveSimulator

RESULTS = Path(__file__).resolve().parent / "results"
CASES = [
    # name, scenario, aiding, target roll/pitch RMS [deg]
    ("transit, heading + speed log", "transit", {"heading", "speedlog"}, 0.1),
    ("dp, heading + speed log", "dp", {"heading", "speedlog"}, 0.1),
    ("circle, heading + speed log", "circle", {"heading", "speedlog"}, 0.2),
    ("circle, heading, NO speed log", "circle", {"heading"}, None),
    ("fastcraft, heading + speed log", "fastcraft", {"heading", "speedlog"}, None),
    ("transit, speed log, NO heading", "transit", {"speedlog"}, None),
    ("transit, NO aiding (gravity only)", "transit", set(), None),
]


def horizontal_error_m(run: Run) -> np.ndarray:
    """Horizontal position error of the IMU point [m], shape (N,) (nan where there is no position)."""
    s, tr = run.solution, run.truth
    dn = (s.lat - tr.lat) * 6.371e6
    de = (s.lon - tr.lon) * 6.371e6 * np.cos(tr.lat)
    return np.hypot(dn, de)


def extra_errors(run: Run, m: np.ndarray) -> dict:
    """Heading max, heave (where the heave filter has settled) and horizontal position RMS/max after ``m``."""
    e = run.errors_deg()
    settled = run.solution.motion.heave_settled if run.solution.motion is not None else np.ones_like(m)
    dh = (run.solution.heave - run.truth.heave)[m & settled]
    dp = horizontal_error_m(run)[m]
    return {"heading_max": maxabs(e["heading"][m]), "heave_rms_m": rms(dh), "heave_max_m": maxabs(dh),
            "horizontal_rms_m": rms(dp), "horizontal_max_m": maxabs(dp)}


def consistency(run: Run, m: np.ndarray) -> dict:
    """Does the core know its accuracy? Misleading epochs (the core NOMINAL with roll or pitch off
    by more than max(0.1 deg, 3 sigma)) over the whole run, and the RMS of error/sigma after ``m``."""
    s, tr = run.solution, run.truth
    e_roll, e_pitch = s.roll - tr.euler[:, 0], s.pitch - tr.euler[:, 1]
    s_roll, s_pitch = roll_pitch_sigma(s.sigma_att, tr.euler[:, 2])
    nominal = np.asarray(s.status) == "NOMINAL"
    return {"misleading_epochs": int((nominal & tilt_misleads(e_roll, e_pitch, s_roll, s_pitch)).sum()),
            "err_sigma_roll": rms(e_roll[m] / s_roll[m]), "err_sigma_pitch": rms(e_pitch[m] / s_pitch[m])}


def accuracy(seeds: int, duration: float, settle: float) -> list[dict]:
    rows = []
    for name, scn, aiding, target in CASES:
        per_seed = []
        for seed in range(1, seeds + 1):
            r = run_scenario(scn, duration, aiding, seed=seed)
            e = r.errors_deg()
            m = r.solution.t >= r.solution.t[0] + settle
            per_seed.append({
                "seed": seed, "roll_rms": rms(e["roll"][m]), "pitch_rms": rms(e["pitch"][m]),
                "heading_rms": rms(e["heading"][m]), "roll_max": maxabs(e["roll"][m]),
                "pitch_max": maxabs(e["pitch"][m]), "alignment_s": r.processor.mru.alignment_time_s,
                "us_per_sample": r.wall_s / r.solution.t.size * 1e6, "samples": int(r.solution.t.size),
                **extra_errors(r, m), **consistency(r, m)})
        worst = {k: _worst(s[k] for s in per_seed) for k in per_seed[0] if k.endswith(("_rms", "_max", "_m"))}
        worst["misleading_epochs"] = sum(s["misleading_epochs"] for s in per_seed)
        for k in ("err_sigma_roll", "err_sigma_pitch"):
            worst[k + "_range"] = [min(s[k] for s in per_seed), max(s[k] for s in per_seed)]
        rows.append({"case": name, "scenario": scn, "aiding": sorted(aiding), "target_rms_deg": target,
                     "worst_over_seeds": worst, "seeds": per_seed,
                     "pass": None if target is None else bool(max(worst["roll_rms"], worst["pitch_rms"]) <= target)})
    return rows


def _worst(values) -> float:
    """The largest of ``values`` ignoring nan (nan if all are)."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return max(finite) if finite else math.nan


def coning(duration: float = 120.0) -> dict:
    """Ideal sensors, 10 Hz 0.002 rad machinery coning: attitude error after 2 minutes."""
    out = {}
    for label, lever in (("IMU at the CG", (0.0, 0.0, 0.0)),
                         ("IMU 5.9 m from the CG, lever arm configured", None)):
        scn = override("coning") if lever is None else override("coning", lever_imu_to_cg_b=lever)
        r = run_scenario(scn, duration + 1.0, set())
        e = r.errors_deg()
        t = r.solution.t
        i0 = int(np.argmax(np.isfinite(r.solution.roll)))
        i = int(np.searchsorted(t, t[0] + duration))
        out[label] = {"roll_deg": float(e["roll"][i]), "pitch_deg": float(e["pitch"][i]),
                      "heading_drift_deg": float(e["heading"][i] - e["heading"][i0]),
                      "pass": max(abs(e["roll"][i]), abs(e["pitch"][i]), abs(e["heading"][i] - e["heading"][i0]))
                      <= 0.002}
        out[label]["pass"] = bool(out[label]["pass"])
    return out


def core_cost(seconds: float = 120.0) -> dict:
    """Cost of the MRU core alone (Mru.add_imu_block) per sample, and the real-time factor."""
    sim = LiveSimulator("transit", seed=1)
    b = sim.next_block(seconds)
    mru = Mru(MruConfig(latitude_rad=math.radians(63.44), lever_imu_to_cg_b=(-5.0, -1.0, 3.0)))
    t0 = time.perf_counter()
    for k in range(0, b.t.size, 200):
        mru.add_imu_block(b.t[k:k + 200], b.dtheta[k:k + 200], b.dv[k:k + 200], b.temperature[k:k + 200])
    wall = time.perf_counter() - t0
    us = wall / b.t.size * 1e6
    return {"us_per_sample": us, "realtime_factor_at_200hz": 1e6 / (us * 200.0), "samples": int(b.t.size)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--settle", type=float, default=120.0)
    a = ap.parse_args()
    started = time.time()
    rows = accuracy(a.seeds, a.duration, a.settle)
    con = coning()
    cost = core_cost()
    print(f"MRU benchmark, no GNSS: {a.seeds} seeds x {a.duration:.0f} s, errors after {a.settle:.0f} s "
          "(worst seed), degrees")
    print(f"{'case':34s} {'roll RMS':>9s} {'pitch RMS':>9s} {'hdg RMS':>8s} {'roll max':>9s} {'pitch max':>9s}"
          f" {'align s':>8s} {'target':>7s} {'pass':>5s} {'mislead':>7s} {'err/sigma r, p':>15s}")
    for r in rows:
        w = r["worst_over_seeds"]
        al = max((s["alignment_s"] or math.inf) for s in r["seeds"])
        tgt = "-" if r["target_rms_deg"] is None else f"{r['target_rms_deg']:.2f}"
        ok = "-" if r["pass"] is None else ("yes" if r["pass"] else "NO")
        print(f"{r['case']:34s} {w['roll_rms']:9.3f} {w['pitch_rms']:9.3f} {w['heading_rms']:8.3f} "
              f"{w['roll_max']:9.3f} {w['pitch_max']:9.3f} {al:8.0f} {tgt:>7s} {ok:>5s} {w['misleading_epochs']:7d} "
              f"{w['err_sigma_roll_range'][0]:.2f}-{w['err_sigma_roll_range'][1]:.2f}, "
              f"{w['err_sigma_pitch_range'][0]:.2f}-{w['err_sigma_pitch_range'][1]:.2f}")
    for label, c in con.items():
        print(f"coning 10 Hz 0.002 rad, ideal sensors, {label}: after 120 s roll {c['roll_deg']:.1e}, "
              f"pitch {c['pitch_deg']:.1e}, heading drift {c['heading_drift_deg']:.1e} deg "
              f"(target 2e-3: {'yes' if c['pass'] else 'NO'})")
    full_us = float(np.mean([s["us_per_sample"] for r in rows for s in r["seeds"]]))
    print(f"MRU core alone: {cost['us_per_sample']:.1f} us/sample ({cost['realtime_factor_at_200hz']:.0f}x real "
          f"time at 200 Hz); full processor (core + heave + position): {full_us:.1f} us/sample "
          f"({1e6 / (full_us * 200):.0f}x)")
    RESULTS.mkdir(exist_ok=True)
    out = {"benchmark": "mru", "command": "python -m benchmarks.mru", "args": vars(a), "cases": rows,
           "coning": con, "core_cost": cost, "processor_us_per_sample": full_us,
           "machine": {"python": platform.python_version(), "cpu_count": __import__("os").cpu_count()},
           "wall_s": time.time() - started}
    (RESULTS / "mru.json").write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {RESULTS / 'mru.json'} in {out['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
