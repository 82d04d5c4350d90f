"""Integrity benchmark: is the solution right whenever it says NOMINAL? (issue: integrity)

Runs the simulator over many seeds of harsh and varied cases through the same
Processor and health states as ``seapath replay`` (health on sensor time, per IMU
segment) and scores, per run, against truth:

* **hazardously misleading epochs** (HMI): solution health NOMINAL while
  |roll or pitch error| > max(0.1 deg, 3 sigma), |heading error| > max(1 deg,
  3 sigma) or horizontal position error > max(3 m, 3 sigma) (sigmas as stated in
  the solution). Target 0.
* time to the first NOMINAL, and the share of epochs NOMINAL after it;
* error/sigma RMS of roll, pitch, heading and horizontal position over the epochs
  after ``SETTLE_S`` (target 0.5-2: the stated sigmas are realistic);
* the share of GNSS fixes and velocities the smoother accepted, its restarts;
* roll/pitch/heading RMS after ``SETTLE_S`` (or after the first turn, where the
  case has one), the tilt floor of the drawn accelerometer errors, and the
  horizontal position RMS beside the RMS error of the raw fixes moved to the IMU
  point with the true attitude and lever arm (the filter must not add error).

A case fixes the motion (transit, circle, DP in Hs 1.5 and 3 m, a fast craft
accelerating from half speed), the antenna lever arm (1.5, 15, 40 m), the IMU
mount vibration (0, 0.03, 0.1 deg, at a frequency drawn per seed in 10-50 Hz),
the GNSS rate (5 or 1 Hz), the dual-antenna heading (with or without) and what
the installer configured for the lever arm (right, omitted, 2 m wrong in a
direction drawn per seed); ``mixed`` draws every one of them per seed. Each case
runs over ``--seeds`` seeds (IMU errors, waves, vibration frequency all drawn).

    python -m benchmarks.integrity [--seeds 20] [--duration 400] [--only transit,circle] [--jobs 2]

Prints a table per case and overall and writes ``benchmarks/results/integrity.json``.
"""
from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import platform
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from benchmarks.common import installation_config, roll_pitch_sigma, tilt_misleads
from seapath.fusion import rotation
from seapath.fusion.types import GnssFix
from seapath.io.nmea_in import NmeaDecoder, NmeaGnssAssembler
from seapath.service import health
from seapath.service.processor import ImuArrays, Processor, SolutionBlock
from seapath.sim.imu import TruthBlock
from seapath.sim.motion import Ramp
from seapath.sim.scenarios import Scenario, get_scenario, override
from seapath.sim.sensors import G0
from seapath.sim.simulator import LiveSimulator
from seapath.sim.waves import SeaState, Vibration

RESULTS = Path(__file__).resolve().parent / "results"
SETTLE_S = 120.0
LEVER_DIRECTION = np.array([-8.0, 1.5, -12.0]) / np.linalg.norm([-8.0, 1.5, -12.0])   # aft, starboard, up
BLOCK_S = 0.2                       # health is evaluated per pushed block: one 5 Hz GNSS epoch
SIM_BLOCK_S = 10.0
R_EARTH = 6.371e6


@dataclass(frozen=True)
class Case:
    name: str
    motion: str = "transit"          # transit, circle, dp1.5, dp3, fastcraft
    lever_m: float = 15.0
    vibration_deg: float = 0.0
    gnss_hz: float = 5.0
    heading: bool = True
    lever_config: str = "configured"  # configured, omitted, wrong
    mixed: bool = False              # every factor drawn per seed


CASES = [
    Case("transit"),
    Case("transit vib 0.03", vibration_deg=0.03),
    Case("transit vib 0.1", vibration_deg=0.1),
    Case("transit vib 0.03 1 Hz", vibration_deg=0.03, gnss_hz=1.0),
    Case("transit 1 Hz", gnss_hz=1.0),
    Case("transit lever 1.5 m", lever_m=1.5),
    Case("transit lever 40 m", lever_m=40.0),
    Case("transit lever omitted", lever_config="omitted"),
    Case("transit lever 2 m wrong", lever_config="wrong"),
    Case("transit no HDT", heading=False),
    Case("transit no HDT vib 0.03", heading=False, vibration_deg=0.03),
    Case("circle", "circle"),
    Case("circle no HDT", "circle", heading=False),
    Case("circle 1 Hz vib 0.1", "circle", gnss_hz=1.0, vibration_deg=0.1),
    Case("dp Hs 1.5", "dp1.5"),
    Case("dp Hs 3", "dp3"),
    Case("dp Hs 3 vib 0.1 lever 40 m", "dp3", vibration_deg=0.1, lever_m=40.0),
    Case("dp Hs 1.5 no HDT", "dp1.5", heading=False),
    Case("fastcraft accelerating", "fastcraft"),
    Case("fastcraft accelerating vib 0.1", "fastcraft", vibration_deg=0.1),
    Case("mixed", mixed=True),
]
MOTIONS = ("transit", "circle", "dp1.5", "dp3", "fastcraft")


def draw(case: Case, seed: int) -> tuple[Case, float, np.ndarray]:
    """The case as run for ``seed``: (factors, vibration frequency [Hz], lever-arm error [m, body])."""
    rng = np.random.default_rng([seed, 7919])
    if case.mixed:
        case = replace(case, motion=MOTIONS[rng.integers(len(MOTIONS))],
                       lever_m=float(rng.choice([1.5, 15.0, 40.0])),
                       vibration_deg=float(rng.choice([0.0, 0.03, 0.1])), gnss_hz=float(rng.choice([5.0, 1.0])),
                       heading=bool(rng.integers(2)), lever_config=str(rng.choice(["configured", "omitted", "wrong"])))
    freq = float(rng.uniform(10.0, 50.0))
    u = rng.normal(size=3)
    return case, freq, 2.0 * u / np.linalg.norm(u)


def scenario_of(case: Case, seed: int, duration_s: float) -> tuple[Scenario, np.ndarray]:
    """The simulator scenario and the lever arm the installer configured (body, IMU to antenna)."""
    case, freq, wrong = draw(case, seed)
    m = case.motion
    if m == "transit":
        scn = get_scenario("transit")
    elif m == "circle":
        scn = get_scenario("circle")
    elif m.startswith("dp"):
        scn = get_scenario("dp")
        scn = override(scn, motion__sea=SeaState(hs_m=float(m[2:]), tp_s=8.0 if m == "dp1.5" else 10.0,
                                                   direction_deg=60.0))
    elif m == "fastcraft":
        base = get_scenario("fastcraft")
        scn = override(base, motion__speed_mps=10.0, motion__speed_changes=(Ramp(30.0, 30.0, 10.0),))
    else:
        raise ValueError(f"unknown motion {m!r}")
    lever = tuple(float(x) for x in LEVER_DIRECTION * case.lever_m)
    vib = None
    if case.vibration_deg > 0:
        vib = Vibration(angular_freq_hz=freq, angular_amplitude_rad=math.radians(case.vibration_deg),
                        yaw_amplitude_rad=0.3 * math.radians(case.vibration_deg))
    gnss = replace(scn.gnss, rate_hz=case.gnss_hz)
    scn = replace(scn, seed=seed, duration_s=duration_s, lever_imu_to_antenna_b=lever, gnss=gnss,
                  heading=scn.heading if case.heading else None,
                  motion=replace(scn.motion, vibration=vib))
    if case.lever_config == "omitted":
        configured = np.zeros(3)
    elif case.lever_config == "wrong":
        configured = np.asarray(lever) + wrong
    else:
        configured = np.asarray(lever)
    return scn, configured


def aiding_of(scn: Scenario) -> set[str]:
    return {"gnss", "speedlog"} | ({"heading"} if scn.heading is not None else set())


def simulate_and_solve(scn: Scenario, configured_lever: np.ndarray, duration_s: float) -> dict:
    """One run: the solution with its per-epoch health, the truth, the raw fixes and the smoother's counts."""
    cfg = installation_config(scn)
    cfg = replace(cfg, vessel=replace(cfg.vessel, lever_arm_imu_to_antenna_m=tuple(float(x) for x in configured_lever)))
    aiding = aiding_of(scn)
    sim = LiveSimulator(scn, seed=scn.seed)
    proc = Processor(cfg, None, aiding)
    states = health.sensor_time_health(sorted(aiding & {"gnss", "heading", "speedlog"}), lambda: proc.snapshot.t,
                                       health.rules(cfg.health))
    dec, asm = NmeaDecoder(), NmeaGnssAssembler()
    sols, truths, biases, fixes = [], [], [], []
    t_end = sim.t_s + duration_s
    wall = 0.0
    while sim.t_s < t_end - 1e-9:
        b = sim.next_block(min(SIM_BLOCK_S, t_end - sim.t_s))      # simulated in long blocks (cheaper) ...
        events = []
        for t, line in b.nmea:
            events.extend(asm.feed(dec.decode(line, t)))
        fixes.extend(e for e in events if isinstance(e, GnssFix))
        truths.append(b.truth)
        biases.append(b.accel_bias)
        step = max(1, int(round(BLOCK_S / float(np.median(np.diff(b.t))))) if b.t.size > 1 else 1)
        j = 0
        for i0 in range(0, b.t.size, step):                         # ... and pushed a GNSS epoch at a time
            i1 = min(i0 + step, b.t.size)
            k = j
            while k < len(events) and (events[k].t <= b.t[i1 - 1] or i1 == b.t.size):
                k += 1
            t0 = time.perf_counter()
            blk = proc.push(ImuArrays(b.t[i0:i1], b.dtheta[i0:i1], b.dv[i0:i1], b.temperature[i0:i1],
                                      b.mag[i0:i1]), events[j:k])
            health.feed_records(states, blk.t, events[j:k])
            snap = proc.snapshot
            blk.health = [states.evaluate(snap.status, snap.integrity, snap.integrity_reason)] * blk.t.size
            wall += time.perf_counter() - t0
            sols.append(blk)
            j = k
    proc.flush_events()
    st = proc.gnss.stats() if proc.gnss is not None else {}
    proc.close()
    return {"solution": SolutionBlock.concat(sols), "truth": TruthBlock.concatenate(truths), "fixes": fixes,
            "stats": st, "accel_bias": np.concatenate(biases), "sensor_truth": sim.sensor_truth, "wall_s": wall,
            "motion": sim.motion if hasattr(sim, "motion") else None}


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


def raw_fix_error_rms(fixes: list, truth: TruthBlock, lever: np.ndarray, t_min: float) -> float:
    """RMS horizontal error of the raw fixes moved to the IMU point with the true attitude and lever arm."""
    errs = []
    for f in fixes:
        if f.t < t_min:
            continue
        i = min(int(np.searchsorted(truth.t, f.t)), truth.t.size - 1)
        if abs(truth.t[i] - f.t) > 0.01:
            continue
        C = rotation.euler_to_dcm_point(*truth.euler[i].tolist())
        d = C @ lever                                      # IMU to antenna, NED
        dn = (f.lat - truth.lat[i]) * R_EARTH - d[0]
        de = (f.lon - truth.lon[i]) * R_EARTH * math.cos(truth.lat[i]) - d[1]
        errs.append(math.hypot(dn, de))
    return _rms(np.array(errs))


def tilt_floor_deg(sensor_truth, accel_bias: np.ndarray) -> tuple[float, float]:
    """Roll and pitch error that a straight course cannot separate from the drawn accelerometer errors."""
    f = np.array([0.0, 0.0, -G0])
    df = sensor_truth.accel.C_sb @ f - f + np.mean(accel_bias, axis=0)
    return float(np.degrees(-df[1] / G0)), float(np.degrees(df[0] / G0))


def score(case: Case, seed: int, duration_s: float) -> dict:
    scn, configured = scenario_of(case, seed, duration_s)
    drawn, freq, _ = draw(case, seed)
    r = simulate_and_solve(scn, configured, duration_s)
    s, tr = r["solution"], r["truth"]
    t = s.t - s.t[0]
    heading = tr.euler[:, 2]
    e_roll = s.roll - tr.euler[:, 0]
    e_pitch = s.pitch - tr.euler[:, 1]
    e_head = _wrap(s.heading - heading)
    dn = (s.lat - tr.lat) * R_EARTH
    de = (s.lon - tr.lon) * R_EARTH * np.cos(tr.lat)
    e_pos = np.hypot(dn, de)
    sD = s.sigma_att[:, 2]
    s_roll, s_pitch = roll_pitch_sigma(s.sigma_att, heading)
    s_pos = s.sigma_h
    nominal = np.array([h == "NOMINAL" for h in s.health])
    bad_rp = tilt_misleads(e_roll, e_pitch, s_roll, s_pitch)
    bad_h = np.abs(e_head) > np.maximum(math.radians(1.0), 3 * sD)
    bad_p = e_pos > np.maximum(3.0, 3 * np.where(np.isfinite(s_pos), s_pos, 0.0))
    # a NaN error (no value output) is not misleading; a NaN sigma with a value is judged on the fixed limit
    bad_h &= np.isfinite(e_head)
    bad_p &= np.isfinite(e_pos)
    hmi = nominal & (bad_rp | bad_h | bad_p)
    t_nom = float(t[np.argmax(nominal)]) if nominal.any() else math.nan
    turn_t = first_turn_s(scn)
    t_after = max(SETTLE_S, (turn_t + 60.0) if turn_t is not None else 0.0)
    after = t >= t_after
    late = t >= SETTLE_S
    ratio = lambda e, sg, m: _rms(e[m] / sg[m]) if np.any(m & np.isfinite(sg)) else math.nan   # noqa: E731
    floor_r, floor_p = tilt_floor_deg(r["sensor_truth"], r["accel_bias"][late]) if late.any() else (math.nan, math.nan)
    st = r["stats"]
    frac = lambda n, rej: (1.0 - st.get(rej, 0.0) / st[n]) if st.get(n) else math.nan   # noqa: E731
    return {
        "case": case.name, "seed": seed, "motion": drawn.motion, "lever_m": drawn.lever_m,
        "vibration_deg": drawn.vibration_deg, "vibration_hz": freq if drawn.vibration_deg > 0 else 0.0,
        "gnss_hz": drawn.gnss_hz, "heading": drawn.heading, "lever_config": drawn.lever_config,
        "epochs": int(t.size), "hmi_epochs": int(hmi.sum()), "hmi_attitude": int((nominal & bad_rp).sum()),
        "hmi_heading": int((nominal & bad_h).sum()), "hmi_position": int((nominal & bad_p).sum()),
        "nominal_share_after_first": float(nominal[t >= t_nom].mean()) if nominal.any() else 0.0,
        "time_to_nominal_s": t_nom, "first_turn_s": turn_t,
        "roll_rms_deg": _rms(np.degrees(e_roll[after])), "pitch_rms_deg": _rms(np.degrees(e_pitch[after])),
        "heading_rms_deg": _rms(np.degrees(e_head[after])), "horizontal_rms_m": _rms(e_pos[after]),
        "raw_fix_rms_m": raw_fix_error_rms(r["fixes"], tr, np.asarray(scn.lever_imu_to_antenna_b), s.t[0] + t_after),
        "tilt_floor_roll_deg": floor_r, "tilt_floor_pitch_deg": floor_p,
        "nees_roll": ratio(e_roll, s_roll, late), "nees_pitch": ratio(e_pitch, s_pitch, late),
        "nees_heading": ratio(e_head, sD, late), "nees_horizontal": ratio(e_pos, s_pos, late),
        "fixes_accepted": frac("fixes", "fixes_rejected"), "velocities_accepted": frac("velocities", "velocities_rejected"),
        "smoother_restarts": st.get("restarts", 0.0), "wall_s": r["wall_s"],
        "lever_estimate": st.get("lever_estimate"),
    }


def first_turn_s(scn: Scenario) -> float | None:
    """End of the first turn or speed change [s from start], None on a steady course."""
    ends = [tn.ramps()[1].t_start_s + tn.ramp_s for tn in scn.motion.turns]
    ends += [r.t_start_s + r.duration_s for r in scn.motion.speed_changes]
    return min(ends) if ends else None


def _run(args: tuple[Case, int, float]) -> dict:
    return score(*args)


def summarise(rows: list[dict]) -> dict:
    def agg(rs: list[dict]) -> dict:
        arr = lambda k: np.array([r[k] for r in rs if r[k] is not None], dtype=float)   # noqa: E731
        rmsm = lambda k: float(np.sqrt(np.nanmean(arr(k) ** 2))) if np.isfinite(arr(k)).any() else math.nan  # noqa: E731
        tn = arr("time_to_nominal_s")
        return {"runs": len(rs), "hmi_epochs": int(sum(r["hmi_epochs"] for r in rs)),
                "runs_with_hmi": int(sum(r["hmi_epochs"] > 0 for r in rs)),
                "epochs": int(sum(r["epochs"] for r in rs)),
                "never_nominal": int(np.isnan(tn).sum()),
                "time_to_nominal_median_s": float(np.nanmedian(tn)) if np.isfinite(tn).any() else math.nan,
                "time_to_nominal_max_s": float(np.nanmax(tn)) if np.isfinite(tn).any() else math.nan,
                "roll_rms_deg": rmsm("roll_rms_deg"), "pitch_rms_deg": rmsm("pitch_rms_deg"),
                "heading_rms_deg": rmsm("heading_rms_deg"), "horizontal_rms_m": rmsm("horizontal_rms_m"),
                "raw_fix_rms_m": rmsm("raw_fix_rms_m"),
                "nees_roll": rmsm("nees_roll"), "nees_pitch": rmsm("nees_pitch"),
                "nees_heading": rmsm("nees_heading"), "nees_horizontal": rmsm("nees_horizontal"),
                "fixes_accepted_min": float(np.nanmin(arr("fixes_accepted"))) if len(arr("fixes_accepted")) else math.nan,
                "velocities_accepted_min": float(np.nanmin(arr("velocities_accepted")))
                if len(arr("velocities_accepted")) else math.nan,
                "smoother_restarts": float(np.nansum(arr("smoother_restarts")))}
    cases = {}
    for r in rows:
        cases.setdefault(r["case"], []).append(r)
    return {"cases": {k: agg(v) for k, v in cases.items()}, "overall": agg(rows)}


COLS = [("runs", "{:d}", "runs"), ("hmi_epochs", "{:d}", "HMI"), ("runs_with_hmi", "{:d}", "HMI runs"),
        ("never_nominal", "{:d}", "never NOM"), ("time_to_nominal_median_s", "{:.0f}", "t NOM med"),
        ("time_to_nominal_max_s", "{:.0f}", "t NOM max"), ("roll_rms_deg", "{:.3f}", "roll"),
        ("pitch_rms_deg", "{:.3f}", "pitch"), ("heading_rms_deg", "{:.3f}", "hdg"),
        ("horizontal_rms_m", "{:.2f}", "pos m"), ("raw_fix_rms_m", "{:.2f}", "fix m"),
        ("nees_roll", "{:.2f}", "e/s r"), ("nees_pitch", "{:.2f}", "e/s p"), ("nees_heading", "{:.2f}", "e/s h"),
        ("nees_horizontal", "{:.2f}", "e/s pos"), ("fixes_accepted_min", "{:.2f}", "fix acc"),
        ("velocities_accepted_min", "{:.2f}", "vel acc"), ("smoother_restarts", "{:.0f}", "restarts")]


def table(summary: dict) -> str:
    head = f"{'case':34s} " + " ".join(f"{c[2]:>9s}" for c in COLS)
    lines = [head, "-" * len(head)]
    for name, a in [*summary["cases"].items(), ("OVERALL", summary["overall"])]:
        cells = []
        for key, fmt, _ in COLS:
            v = a[key]
            cells.append(f"{'-':>9s}" if isinstance(v, float) and not math.isfinite(v) else f"{fmt.format(v):>9s}")
        lines.append(f"{name:34s} " + " ".join(cells))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=400.0)
    ap.add_argument("--only", default="", help="comma-separated case names (default: all)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(RESULTS / "integrity.json"))
    a = ap.parse_args(argv)
    names = [x.strip() for x in a.only.split(",") if x.strip()]
    cases = [c for c in CASES if not names or c.name in names]
    if names and len(cases) != len(names):
        print(f"unknown case in {names}; expected some of {[c.name for c in CASES]}", file=sys.stderr)
        return 2
    jobs = [(c, s, a.duration) for c in cases for s in range(a.first_seed, a.first_seed + a.seeds)]
    t0 = time.time()
    with mp.get_context("fork").Pool(a.jobs) as pool:
        rows = pool.map(_run, jobs, chunksize=1)
    summary = summarise(rows)
    print(table(summary))
    print(f"\n{len(rows)} runs of {a.duration:.0f} s in {time.time() - t0:.0f} s wall "
          f"({a.jobs} jobs); HMI = NOMINAL while roll/pitch > max(0.1 deg, 3 sigma), heading > max(1 deg, "
          f"3 sigma) or position > max(3 m, 3 sigma)")
    out = {"command": "python -m benchmarks.integrity " + " ".join(argv if argv is not None else sys.argv[1:]),
           "machine": platform.platform(), "duration_s": a.duration, "settle_s": SETTLE_S,
           "cases": [asdict(c) for c in cases], "summary": summary, "runs": rows}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
