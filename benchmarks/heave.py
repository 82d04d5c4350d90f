"""Heave benchmark (issue 6): real-time and delayed heave at the MRU and at a point 20 m away.

Runs simulated seaways (wave periods 4-20 s, significant heave 0.5-3 m) with the
factory-calibrated MEMS grade, GNSS-free (heave is inertial; heading device and
speed log aid the attitude, as in ``benchmarks/mru.py``), through two copies of
the processor of ``seapath run`` fed the same data: the default configuration
(complementary filter, heave period 18 s) and ``[heave] auto = true``. Heave
truth at the point is ``heave_imu + (C_nb r)_d - r_d`` with the true attitude.
Surge and sway are scored on a straight transit against the horizontal
displacement about the (fitted) mean track. Prints a table and writes
``benchmarks/results/heave.json`` (RMS errors, and the largest real-time and
delayed errors at the IMU: ``rt_err_max_m``, ``delayed_err_max_m``).

Table: ``period`` is the complementary filter's heave period, ``advice`` the
period of least predicted error for the measured sea (auto mode only).
Targets: real-time heave RMS error <= max(5 cm, 5 % of the heave RMS), delayed
<= max(2 cm, 2 %), at the MRU and at the point. Scored after ``--settle`` s (real
time) and on delayed epochs after ``--settle - delay`` s.

    python -m benchmarks.heave [--seeds 1] [--duration 1800] [--settle 900] [--cases TEXT] [--no-surge-sway]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from benchmarks.common import installation_config, maxabs, rms
from seapath.fusion.rotation import euler_to_dcm
from seapath.io.nmea_in import NmeaDecoder, NmeaGnssAssembler
from seapath.service.processor import ImuArrays, Processor, SolutionBlock
from seapath.sim.imu import TruthBlock
from seapath.sim.motion import Harmonic
from seapath.sim.scenarios import Scenario, override
from seapath.sim.simulator import LiveSimulator
from seapath.sim.waves import SeaState

RESULTS = Path(__file__).resolve().parent / "results"
AIDING = {"heading", "speedlog"}
POINT_NAME = "transducer"
POINT_B = (-12.0, 15.0, 5.57)          # IMU to the point, body FRD: |r| = 20.0 m
CASES = [
    # name, Hs [m], Tp [s], JONSWAP gamma, extra heave harmonic (amplitude m, period s) or None
    ("short sea Hs 0.5 Tp 5", 0.5, 5.0, 3.3, None),
    ("moderate Hs 1.5 Tp 9", 1.5, 9.0, 3.3, None),
    ("rough Hs 3 Tp 9", 3.0, 9.0, 3.3, None),
    ("long sea Hs 3 Tp 14", 3.0, 14.0, 3.3, None),
    ("swell Hs 1.5 Tp 18", 1.5, 18.0, 6.0, None),
    ("wind sea Hs 1 Tp 6 + 16 s swell 0.5 m", 1.0, 6.0, 3.3, (0.5, 16.0)),
]


def case_scenario(hs: float, tp: float, gamma: float, swell: tuple[float, float] | None, seed: int) -> Scenario:
    """The ``dp`` vessel (zero speed, slow drift) in the case's seaway, no gyrocompass, MEMS grade."""
    base = override("dp", seed=seed, gyrocompass=None, imu_grade="factory_calibrated_mems")
    harmonics = base.motion.harmonics + ((Harmonic("heave", swell[0], swell[1], 30.0),) if swell else ())
    return override(base, motion__sea=SeaState(hs_m=hs, tp_s=tp, gamma=gamma, direction_deg=60.0),
                    motion__harmonics=harmonics)


def configs(scn: Scenario) -> dict[str, object]:
    """The installer's configuration with the monitoring point: manual (fixed 18 s period) and auto (the default)."""
    from seapath.config import MonitoringPointSection

    cfg = installation_config(scn)
    cfg = dataclasses.replace(cfg, monitoring_point=(MonitoringPointSection(POINT_NAME, POINT_B),))
    return {mode: dataclasses.replace(cfg, heave=dataclasses.replace(cfg.heave, auto=mode == "auto"))
            for mode in ("manual", "auto")}


def simulate(scn: Scenario, duration_s: float, cfgs: dict[str, object]) -> tuple[dict, TruthBlock, dict]:
    """Feed one simulated stream to one processor per configuration; solutions, truth, processors."""
    sim = LiveSimulator(scn, seed=scn.seed)
    procs = {k: Processor(c, None, AIDING) for k, c in cfgs.items()}
    dec, asm = NmeaDecoder(), NmeaGnssAssembler()
    sols: dict[str, list[SolutionBlock]] = {k: [] for k in procs}
    truths = []
    while sim.t_s < scn.t0_s + duration_s - 1e-9:
        b = sim.next_block(min(1.0, scn.t0_s + duration_s - sim.t_s))
        events = [r for t, line in b.nmea for r in asm.feed(dec.decode(line, t))]
        for k, p in procs.items():
            sols[k].append(p.push(ImuArrays(b.t, b.dtheta, b.dv, b.temperature, b.mag), events))
        truths.append(b.truth)
    return {k: SolutionBlock.concat(v) for k, v in sols.items()}, TruthBlock.concatenate(truths), procs


def point_truth(tr: TruthBlock, r_b: tuple[float, float, float]) -> np.ndarray:
    """True heave at the point: ``heave_imu + (C_nb r)_d - r_d`` with the true attitude."""
    c = euler_to_dcm(tr.euler[:, 0], tr.euler[:, 1], tr.euler[:, 2])
    return tr.heave + c[:, 2, :] @ np.asarray(r_b) - r_b[2]


def score(sol: SolutionBlock, tr: TruthBlock, settle_s: float) -> dict:
    """Real-time and delayed RMS errors at the IMU and the point (after ``settle_s``)."""
    mo = sol.motion
    k = mo.names.index(POINT_NAME)
    truth_p = point_truth(tr, POINT_B)
    m = (sol.t >= sol.t[0] + settle_s) & mo.heave_settled
    ep = mo.delayed_t
    d = np.isfinite(mo.delayed_heave) & (ep >= sol.t[0] + settle_s - (sol.t[-1] - ep[-1]))
    out = {"heave_rms_m": rms(tr.heave[m]), "point_heave_rms_m": rms(truth_p[m]),
           "rt_err_m": rms(sol.heave[m] - tr.heave[m]), "rt_point_err_m": rms(mo.point_heave[m, k] - truth_p[m]),
           "delayed_err_m": rms(mo.delayed_heave[d] - np.interp(ep[d], tr.t, tr.heave)),
           "delayed_point_err_m": rms(mo.point_delayed_heave[d, k] - np.interp(ep[d], tr.t, truth_p)),
           "rt_err_max_m": maxabs(sol.heave[m] - tr.heave[m]),
           "delayed_err_max_m": maxabs(mo.delayed_heave[d] - np.interp(ep[d], tr.t, tr.heave)),
           "heave_rate_err_mps": rms(sol.heave_rate[m] - np.gradient(tr.heave, tr.t)[m]),
           "divergence_alarm_s": float(np.sum(mo.divergence_alarm) / 200.0),
           "divergence_rms_max_m": float(np.nanmax(mo.heave_divergence)) if np.isfinite(mo.heave_divergence).any()
           else math.nan, "rt_settled_at_s": float(sol.t[np.argmax(mo.heave_settled)]) if mo.heave_settled.any()
           else math.nan, "adaptive_from_s": float(sol.t[np.argmax(mo.heave_adaptive)])
           if mo.heave_adaptive.any() else None, "heave_period_end_s": float(mo.heave_period[-1])}
    return out


def targets(s: dict) -> dict:
    rt = max(0.05, 0.05 * s["heave_rms_m"])
    rt_p = max(0.05, 0.05 * s["point_heave_rms_m"])
    dl, dl_p = max(0.02, 0.02 * s["heave_rms_m"]), max(0.02, 0.02 * s["point_heave_rms_m"])
    return {"rt_target_m": rt, "rt_point_target_m": rt_p, "delayed_target_m": dl, "delayed_point_target_m": dl_p,
            "rt_pass": bool(s["rt_err_m"] <= rt and s["rt_point_err_m"] <= rt_p),
            "delayed_pass": bool(s["delayed_err_m"] <= dl and s["delayed_point_err_m"] <= dl_p)}


def heave_cases(seeds: int, duration: float, settle: float, only: str = "") -> list[dict]:
    rows = []
    for name, hs, tp, gamma, swell in (c for c in CASES if only in c[0]):
        for seed in range(1, seeds + 1):
            scn = case_scenario(hs, tp, gamma, swell, seed)
            t0 = time.perf_counter()
            sols, tr, procs = simulate(scn, duration, configs(scn))
            for mode, sol in sols.items():
                s = score(sol, tr, settle)
                s["auto_period_s"] = procs[mode].motion.auto_period_s
                rows.append({"case": name, "hs_m": hs, "tp_s": tp, "gamma": gamma, "swell": swell, "seed": seed,
                             "mode": mode, **s, **targets(s)})
            print(f"  {name}, seed {seed}: {time.perf_counter() - t0:.0f} s", flush=True)
    return rows


def track_displacement(tr: TruthBlock, span: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """True surge and sway of the IMU over ``span`` (mask): about the fitted straight track, heading frame.

    The track is straight in the local-level frame that travels with the ship
    (constant velocity over ground), so the integral of the true ``vel_n`` minus
    its linear fit is the displacement (a tangent plane would bend a 10 km
    constant-heading track by metres).
    """
    t, v = tr.t[span], tr.vel_n[span, :2]
    pos = np.vstack([np.zeros(2), np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t)[:, None], axis=0)])
    disp = [x - np.polyval(np.polyfit(t, x, 1), t) for x in pos.T]
    psi = tr.euler[span, 2]
    return np.cos(psi) * disp[0] + np.sin(psi) * disp[1], -np.sin(psi) * disp[0] + np.cos(psi) * disp[1]


def surge_sway(duration: float, settle: float) -> dict:
    """Straight transit at 11 m/s in Hs 1.5 m, Tp 9 s: surge/sway against the displacement about the track."""
    scn = override("transit", gyrocompass=None, motion__turns=(), motion__speed_changes=(),
                   motion__sea=SeaState(hs_m=1.5, tp_s=9.0, direction_deg=60.0))
    sols, tr, procs = simulate(scn, duration, configs(scn))
    out = {}
    for mode, sol in sols.items():
        mo, delay = sol.motion, procs[mode].cfg.heave.delayed_heave_delay_s
        span = tr.t >= tr.t[0] + settle - delay
        surge_t, sway_t = track_displacement(tr, span)
        ts = tr.t[span]
        m = (sol.t[span] >= tr.t[0] + settle) & mo.surge_sway_settled[span]
        d = np.isfinite(mo.delayed_surge) & (mo.delayed_t >= ts[0])
        truth_d = [np.interp(mo.delayed_t[d], ts, x) for x in (surge_t, sway_t)]
        out[mode] = {"surge_rms_m": rms(surge_t[m]), "sway_rms_m": rms(sway_t[m]),
                     "surge_err_m": rms(mo.surge[span][m] - surge_t[m]),
                     "sway_err_m": rms(mo.sway[span][m] - sway_t[m]),
                     "delayed_surge_err_m": rms(mo.delayed_surge[d] - truth_d[0]),
                     "delayed_sway_err_m": rms(mo.delayed_sway[d] - truth_d[1]),
                     "settled_fraction_after_settle": float(np.mean(mo.surge_sway_settled[sol.t >= settle]))}
    return out


def print_table(rows: list[dict]) -> None:
    print(f"{'case':38s} {'seed':>4s} {'mode':6s} {'heave':>6s} {'RT err':>7s} {'RT@20m':>7s} {'target':>7s} {'pass':>4s} "
          f"{'DL err':>7s} {'DL@20m':>7s} {'target':>7s} {'pass':>4s} {'period':>6s} {'advice':>6s}")
    for r in rows:
        advice = "-" if not math.isfinite(r["auto_period_s"]) else f"{r['auto_period_s']:.1f}s"
        print(f"{r['case']:38s} {r['seed']:4d} {r['mode']:6s} {100 * r['heave_rms_m']:5.1f}c {100 * r['rt_err_m']:6.2f}c "
              f"{100 * r['rt_point_err_m']:6.2f}c {100 * r['rt_target_m']:6.2f}c {'yes' if r['rt_pass'] else 'NO':>4s} "
              f"{100 * r['delayed_err_m']:6.2f}c {100 * r['delayed_point_err_m']:6.2f}c "
              f"{100 * r['delayed_target_m']:6.2f}c {'yes' if r['delayed_pass'] else 'NO':>4s} "
              f"{r['heave_period_end_s']:5.1f}s {advice:>6s}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--duration", type=float, default=1800.0)
    ap.add_argument("--settle", type=float, default=900.0)
    ap.add_argument("--cases", default="", help="only the cases whose name contains this text")
    ap.add_argument("--no-surge-sway", action="store_true", help="skip the surge/sway transit")
    a = ap.parse_args()
    started = time.time()
    print(f"heave benchmark, MEMS, no GNSS: {a.seeds} seed(s) x {a.duration:.0f} s, scored after {a.settle:.0f} s; "
          f"point {POINT_NAME} at {POINT_B} m (|r| = {math.hypot(*POINT_B):.1f} m); c = cm", flush=True)
    rows = heave_cases(a.seeds, a.duration, a.settle, a.cases)
    ss = {} if a.no_surge_sway else surge_sway(a.duration, a.settle)
    print_table(rows)
    for mode, s in ss.items():
        print(f"surge/sway, straight transit 11 m/s, Hs 1.5 Tp 9, {mode}: surge {100 * s['surge_err_m']:.1f} cm of "
              f"{100 * s['surge_rms_m']:.1f} cm RMS, sway {100 * s['sway_err_m']:.1f} cm of "
              f"{100 * s['sway_rms_m']:.1f} cm RMS; delayed surge {100 * s['delayed_surge_err_m']:.1f} cm, "
              f"sway {100 * s['delayed_sway_err_m']:.1f} cm; settled {100 * s['settled_fraction_after_settle']:.0f} % "
              "of the time after the settling time")
    RESULTS.mkdir(exist_ok=True)
    out = {"benchmark": "heave", "command": "python -m benchmarks.heave", "args": vars(a),
           "point": {"name": POINT_NAME, "lever_arm_imu_to_point_m": POINT_B}, "cases": rows, "surge_sway": ss,
           "machine": {"python": platform.python_version(), "cpu_count": os.cpu_count()},
           "wall_s": time.time() - started}
    (RESULTS / "heave.json").write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {RESULTS / 'heave.json'} in {out['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
