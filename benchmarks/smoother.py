"""GNSS smoother benchmark (issue: GNSS factor-graph smoother).

Simulated scenarios with the factory-calibrated MEMS grade, GNSS 5 Hz over NMEA
(GGA/RMC/VTG/GST, 0.5 m position noise correlated over a minute), dual-antenna
HDT (0.05 deg) where stated, through the same Processor as ``seapath run``.
Errors are those of the 200 Hz output (MRU core corrected by the smoother)
after ``--settle`` seconds. Prints a table and writes
``benchmarks/results/smoother.json``. Each case records roll, pitch, heading,
heave and horizontal position errors (RMS and max), the smoother's update times
and the processor's real-time factor; ``replay`` the whole-replay real-time
factor (files in, CSV out). The outage case also records the way back: the
largest output step (minus ``v dt``) in the 10 s after it, against the fix's
horizontal 1-sigma, and how long until the output was within that sigma of the
aided position (the output blends onto it: ``seapath.fusion.navigator``).

    python -m benchmarks.smoother [--duration 600] [--settle 120] [--seed 1] [--spread-seeds 2,3,4,5]

One seed is one draw of the IMU's residual biases, misalignments and noise: the
accuracy cases are also run on ``--spread-seeds``, and the table after the
main one gives per seed and over all seeds (the RMS of the per-seed RMS), with
the mean roll and pitch errors beside the tilt that the drawn accelerometer bias
and misalignment make unobservable on a straight course (:func:`tilt_floor_deg`).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import Run, installation_config, maxabs, rms, run_scenario
from benchmarks.mru import extra_errors, horizontal_error_m as horizontal_error
from seapath.fusion import earth
from seapath.service.replay import ReplayInputs, run_replay
from seapath.sim import dataset
from seapath.sim.scenarios import override
from seapath.sim.sensors import G0

RESULTS = Path(__file__).resolve().parent / "results"
OUTAGE = (300.0, 360.0)


def score(run, settle: float) -> dict:
    e = run.errors_deg()
    t = run.solution.t
    m = t >= t[0] + settle
    st = run.processor.gnss.stats() if run.processor.gnss is not None else {}
    dv = run.solution.vel_n[m] - run.truth.vel_n[m]
    floor_roll, floor_pitch = tilt_floor_deg(run, m)
    return {"roll_rms": rms(e["roll"][m]), "pitch_rms": rms(e["pitch"][m]), "heading_rms": rms(e["heading"][m]),
            "roll_mean": float(np.nanmean(e["roll"][m])), "pitch_mean": float(np.nanmean(e["pitch"][m])),
            "tilt_floor_roll": floor_roll, "tilt_floor_pitch": floor_pitch,
            "velocity_horizontal_rms_mps": rms(np.hypot(dv[:, 0], dv[:, 1])), "velocity_down_rms_mps": rms(dv[:, 2]),
            "roll_max": maxabs(e["roll"][m]), "pitch_max": maxabs(e["pitch"][m]),
            **extra_errors(run, m),
            "update_ms_median": st.get("update_ms_median"), "update_ms_p99": st.get("update_ms_p99"),
            "update_ms_max": st.get("update_ms_max"), "updates": st.get("updates"), "states": st.get("states"),
            "fixes_rejected": st.get("fixes_rejected"),
            "restarts": st.get("restarts", 0.0), "processor_realtime_factor": (t[-1] - t[0]) / run.wall_s}


def tilt_floor_deg(run: Run, m: np.ndarray) -> tuple[float, float]:
    """The roll and pitch error [deg] that GNSS cannot take out on a straight course.

    Level, the accelerometer triad reads ``C_sb f + b`` for ``f = (0, 0, -g)``: its
    misalignment and its bias (the drawn truth, averaged over the scored epochs) put a
    horizontal specific force on body x and y that cannot be told from a tilt until
    the heading changes. To first order that is a pitch error ``df_x / g`` (bow up) and
    a roll error ``-df_y / g`` (starboard down). Context for the per-seed attitude
    RMS: an estimator at the limit of what a straight course allows shows these
    mean errors, whatever it is.
    """
    f = np.array([0.0, 0.0, -G0])
    df = run.sensor_truth.accel.C_sb @ f - f + np.mean(run.accel_bias[m], axis=0)
    return float(np.degrees(-df[1] / G0)), float(np.degrees(df[0] / G0))


def output_steps_m(run: Run) -> np.ndarray:
    """Horizontal output-to-output steps with the motion taken out, ``|dp - v dt|`` [m], shape (N-1,).

    ``dp`` is the north/east change of the 200 Hz position between consecutive
    outputs, ``v`` the mean of their two velocities: what is left is a jump.
    """
    s = run.solution
    rm, rn = earth.radii(s.lat[:-1])
    dn = np.diff(s.lat) * (rm + s.h[:-1])
    de = np.diff(s.lon) * (rn + s.h[:-1]) * np.cos(s.lat[:-1])
    dt, v = np.diff(s.t), 0.5 * (s.vel_n[1:] + s.vel_n[:-1])
    return np.hypot(dn - v[:, 0] * dt, de - v[:, 1] * dt)


def recovery(run: Run, outage: tuple[float, float], window_s: float = 10.0) -> dict:
    """How the output came back after ``outage``: the largest step over ``window_s`` after it
    (and from the first estimate with a fix on: before it the output still coasts), the fix's
    horizontal sigma, the offset then, and the time from the outage's end until the output was
    within that sigma of the aided position (0 when the step back was within it: no blend)."""
    t, nav = run.solution.t[1:], run.processor.nav
    steps = output_steps_m(run)
    ep = next((e for e in nav.blends if outage[1] - 1.0 <= e.t_start < outage[1] + window_s), None)
    t_back = ep.t_start if ep is not None else outage[1]
    largest = lambda t0: float(np.nanmax(steps[(t >= t0) & (t < outage[1] + window_s)], initial=0.0))
    return {"largest_step_after_m": largest(outage[1]),
            "largest_step_back_m": largest(t_back),       # from the first estimate with the new fix on
            "fix_sigma_h_m": ep.sigma_m if ep is not None else nav.sigma_gnss,
            "offset_at_return_m": ep.offset_m if ep is not None else 0.0,
            "converged_after_s": ep.t_within_sigma - outage[1] if ep is not None else 0.0}


def outage_case(duration: float, settle: float, seed: int) -> dict:
    scn = override("transit", gnss__outages_s=(OUTAGE,))
    run = run_scenario(scn, duration, {"gnss", "heading"}, seed=seed)
    t = run.solution.t
    err = horizontal_error(run)
    e = run.errors_deg()
    inside = (t >= OUTAGE[0]) & (t < OUTAGE[1])
    i_end = int(np.searchsorted(t, OUTAGE[1] - 1e-3)) - 1
    return {"outage_s": OUTAGE, "horizontal_error_end_m": float(err[i_end]),
            "roll_rms_in_outage": rms(e["roll"][inside]), "pitch_rms_in_outage": rms(e["pitch"][inside]),
            **recovery(run, OUTAGE),
            "horizontal_error_5s_after_m": float(err[int(np.searchsorted(t, OUTAGE[1] + 5.0))]),
            "horizontal_error_10s_after_m": float(err[int(np.searchsorted(t, OUTAGE[1] + 10.0))]),
            **{k: v for k, v in score(run, settle).items() if k.endswith(("_rms", "_max", "_rms_m", "_max_m"))}}


def replay_speed(duration: float, seed: int) -> dict:
    """Whole-replay real-time factor: files in, solution CSV out, smoother inline.

    Measured twice: :func:`run_replay` in this process (reading the files,
    processing, writing: its ``wall_s``), and the command ``seapath replay`` in a
    child process, timed from start to exit (interpreter start and imports included).
    """
    with tempfile.TemporaryDirectory() as d:
        info = dataset.write_dataset(d, "transit", duration, seed=seed)
        scn = override("transit", seed=seed)
        imu, nmea = str(info.files["imu.txt"]), str(info.files["nmea.txt"])
        rep = run_replay(ReplayInputs(imu, nmea=nmea), Path(d) / "solution.csv", installation_config(scn),
                         progress=False)
        lever = ",".join(f"{x:g}" for x in scn.lever_imu_to_antenna_b)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "seapath", "replay", "--imu", imu, "--nmea", nmea,
                        f"--lever-arm-antenna={lever}", "--no-progress", "--solution", str(Path(d) / "cli.csv")],
                       check=True, capture_output=True)
        cli_wall = time.perf_counter() - t0
    return {"replay_realtime_factor": rep.realtime_factor, "wall_s": rep.wall_s, "duration_s": rep.duration_s,
            "cli_wall_s": cli_wall, "cli_realtime_factor": rep.duration_s / cli_wall}


SPREAD_CASES = ("transit, GNSS + HDT", "transit, GNSS only", "circle, GNSS only")
SPREAD_QUANTITIES = ("roll_rms", "pitch_rms", "heading_rms", "horizontal_rms_m", "roll_mean", "pitch_mean",
                     "tilt_floor_roll", "tilt_floor_pitch")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--settle", type=float, default=120.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--spread-seeds", default="2,3,4,5", help="more seeds for the accuracy cases ('' for none)")
    a = ap.parse_args()
    if a.duration < OUTAGE[1] + 10.0:
        ap.error(f"--duration must be at least {OUTAGE[1] + 10.0:.0f} s: the outage case ends at {OUTAGE[1]:.0f} s")
    started = time.time()
    cases = {
        "transit, GNSS + HDT + speed log": ("transit", {"gnss", "heading", "speedlog"}, {}),
        "transit, GNSS + HDT": ("transit", {"gnss", "heading"}, {}),
        "transit, GNSS only": ("transit", {"gnss"}, {}),
        "circle, GNSS + HDT": ("circle", {"gnss", "heading"}, {}),
        "circle, GNSS only": ("circle", {"gnss"}, {}),
        "transit, 2 % fixes off by 30 m": ("transit", {"gnss", "heading"},
                                           {"gnss__outlier_fraction": 0.02, "gnss__outlier_m": 30.0}),
    }
    rows = {}
    for name, (scn, aiding, changes) in cases.items():
        run = run_scenario(override(scn, **changes), a.duration, aiding, seed=a.seed)
        rows[name] = score(run, a.settle)
    spread_seeds = [int(x) for x in a.spread_seeds.split(",") if x.strip()]
    spread: dict[str, dict] = {}
    for name in SPREAD_CASES:
        scn, aiding, changes = cases[name]
        per_seed = {a.seed: rows[name]}
        for seed in spread_seeds:
            per_seed[seed] = score(run_scenario(override(scn, **changes), a.duration, aiding, seed=seed), a.settle)
        spread[name] = {"seeds": {str(k): {q: v[q] for q in SPREAD_QUANTITIES} for k, v in per_seed.items()},
                        "rms_over_seeds": {q: float(np.sqrt(np.mean([v[q] ** 2 for v in per_seed.values()])))
                                           for q in SPREAD_QUANTITIES}}
    outage = outage_case(a.duration, a.settle, a.seed)
    speed = replay_speed(a.duration, a.seed)
    clean = rows["transit, GNSS + HDT"]["horizontal_rms_m"]
    worse = rows["transit, 2 % fixes off by 30 m"]["horizontal_rms_m"] / clean - 1.0
    print(f"GNSS smoother benchmark: {a.duration:.0f} s per case, seed {a.seed}, errors after {a.settle:.0f} s")
    print(f"{'case':32s} {'roll':>7s} {'pitch':>7s} {'heading':>8s} {'horiz m':>8s} {'upd med':>8s} {'p99 ms':>7s}"
          f" {'rejected':>8s}")
    for name, r in rows.items():
        print(f"{name:32s} {r['roll_rms']:7.4f} {r['pitch_rms']:7.4f} {r['heading_rms']:8.4f} "
              f"{r['horizontal_rms_m']:8.3f} {r['update_ms_median']:8.2f} {r['update_ms_p99']:7.1f} "
              f"{r['fixes_rejected']:8.0f}")
    print(f"targets: roll/pitch <= 0.02 deg, heading <= 0.05 (HDT) / 0.3 (GNSS only), horizontal <= 0.6 m")
    r = rows["transit, GNSS + HDT"]
    print(f"output velocity (transit, GNSS + HDT): horizontal RMS {r['velocity_horizontal_rms_mps']:.4f} m/s, "
          f"down {r['velocity_down_rms_mps']:.4f} m/s")
    print(f"60 s outage {OUTAGE}: horizontal error at its end {outage['horizontal_error_end_m']:.2f} m "
          f"(target 5), roll/pitch RMS in it {outage['roll_rms_in_outage']:.4f}/{outage['pitch_rms_in_outage']:.4f}"
          f" deg (target 0.05), 5 s after {outage['horizontal_error_5s_after_m']:.2f} m")
    print(f"back from the outage: {outage['offset_at_return_m']:.2f} m to go, largest output step (minus v dt) in "
          f"the 10 s after {outage['largest_step_after_m']:.3f} m ({outage['largest_step_back_m']:.3f} m from the "
          f"first estimate with a fix on) against the fix's 1-sigma {outage['fix_sigma_h_m']:.2f} m (target: below "
          f"it), within that sigma of the aided position after {outage['converged_after_s']:.1f} s")
    if spread_seeds:
        print(f"per seed (IMU biases, misalignments, noise drawn anew), and over seeds {a.seed},{a.spread_seeds}; "
              f"mean roll/pitch error against the straight-course floor of the drawn accelerometer errors:")
        print(f"{'case':24s} {'seed':>5s} {'roll':>7s} {'pitch':>7s} {'heading':>8s} {'horiz m':>8s}"
              f" {'mean r':>7s} {'mean p':>7s} {'floor r':>7s} {'floor p':>7s}")
        for name, sp in spread.items():
            for seed, v in [*sp["seeds"].items(), ("all", sp["rms_over_seeds"])]:
                print(f"{name:24s} {seed:>5s} {v['roll_rms']:7.4f} {v['pitch_rms']:7.4f} {v['heading_rms']:8.4f} "
                      f"{v['horizontal_rms_m']:8.3f} {v['roll_mean']:+7.4f} {v['pitch_mean']:+7.4f} "
                      f"{v['tilt_floor_roll']:+7.4f} {v['tilt_floor_pitch']:+7.4f}")
    print(f"outliers: position RMS {worse * 100:+.1f} % against clean (target <= +10 %)")
    print(f"whole replay (files in, CSV out): {speed['replay_realtime_factor']:.0f}x real time "
          f"({speed['wall_s']:.1f} s for {speed['duration_s']:.0f} s; target 100x); 'seapath replay' command "
          f"{speed['cli_realtime_factor']:.0f}x ({speed['cli_wall_s']:.1f} s, process start included)")
    RESULTS.mkdir(exist_ok=True)
    out = {"benchmark": "smoother", "command": "python -m benchmarks.smoother", "args": vars(a), "cases": rows,
           "spread": spread, "outage": outage, "outliers_position_rms_change": worse, "replay": speed,
           "wall_s": time.time() - started}
    (RESULTS / "smoother.json").write_text(json.dumps(out, indent=2, default=float) + "\n")
    print(f"wrote {RESULTS / 'smoother.json'} in {out['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
