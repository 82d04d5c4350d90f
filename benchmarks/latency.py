"""Service latency: IMU sample arrival to telegram written, with the smoother and zenoh active.

``python -m benchmarks.latency [--duration 240]``

The daemon runs in this process as on a vessel: a raw-IMU-frame input and a
GNSS NMEA input on UDP (loopback), fed at real time (200 Hz IMU, 5 Hz GNSS) by
the simulator in another process; the GNSS smoother in its own process; zenoh
publishing (peer on 127.0.0.1, scouting off) with a ``seapath console``
subscribed from a third process (the emitter, the console and the UDP receiver
stand for other machines: the console and the receiver run as SCHED_IDLE (else
nice 10), so that they take the CPU only when the daemon does not need it; the
emitter simulates the whole run first, then sends each frame on time at normal
priority, as an IMU would); an output port at 200 Hz ($PSXN,23 and
$PSXN,20, with GGA/HDT/ZDA at 1 Hz) on UDP to loopback. The daemon measures,
per loop step, the host time from the arrival of the step's oldest IMU chunk
(the reader thread's receive stamp) to the return of the port writes, and the
gaps between telegram writes (:class:`seapath.daemon.LatencyStats`).

Prints a table and writes ``benchmarks/results/latency.json``. Targets (issue 9):
p99 <= 1 ms, no output gap longer than 20 ms.
"""
from __future__ import annotations

import argparse
import io
import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from seapath.daemon import StepProbe

RESULTS = Path(__file__).parent / "results"
OTHER_MACHINES_NICE = 10     # emitter (the sensors), console and UDP receiver (bridge clients)


def other_machine() -> None:
    """``preexec_fn`` of the stand-ins for other machines: SCHED_IDLE, else nice 10.

    On the vessel the sensors and the bridge clients have CPUs of their own. Here
    they share the daemon's two cores; at nice 10 a stand-in woken by a datagram
    still preempted the daemon on its core (the sender's CPU, CFS wake-up
    preemption of a sleeper) and the daemon lost 3-4 ms inside sendto in 1 % of
    steps. A SCHED_IDLE task never preempts a normal one; it runs when a core is free.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        os.nice(OTHER_MACHINES_NICE)

SINK = """
import signal, socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", int(sys.argv[1])))
n = 0
def done(*_):
    print(n, flush=True)
    sys.exit(0)
signal.signal(signal.SIGTERM, done)
while True:
    s.recv(65536)
    n += 1
"""

EMITTER = """
import socket, sys, time
import numpy as np
from seapath.sources import SimulatorEmitter
imu_port, nmea_port, duration = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sent = []
def imu(b):
    s.sendto(b, ("127.0.0.1", imu_port))
    sent.append(time.monotonic())
def nmea(b): s.sendto(b, ("127.0.0.1", nmea_port))
# all of the run is simulated first: while sending, the sensors' stand-in takes almost no CPU
SimulatorEmitter(imu, nmea, scenario=sys.argv[4], speedup=1.0).run(duration_s=duration, premake=True)
np.save(sys.argv[5], np.array(sent))      # when each frame left: the sender's own gaps
"""


def free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def service_config(tmp: Path, imu_port: int, nmea_port: int, out_port: int, zenoh_port: int, scenario: str,
                   zenoh: bool = True, smoother: bool = True):
    from seapath import config
    from seapath.sim.scenarios import get_scenario
    scn = get_scenario(scenario)
    return config.from_dict({
        "input": [
            {"name": "imu", "kind": "udp", "role": "imu", "address": "127.0.0.1", "port": imu_port},
            {"name": "gnss", "kind": "udp", "role": "gnss", "address": "127.0.0.1", "port": nmea_port},
        ],
        "output": [{"kind": "udp", "address": "127.0.0.1", "port": out_port, "rate_hz": 200.0,
                    "telegrams": ["PSXN23", "PSXN20", "GGA", "HDT", "ZDA"],
                    "low_rate_telegrams": ["GGA", "HDT", "ZDA"], "low_rate_hz": 1.0}],
        "vessel": {"lever_arm_imu_to_antenna_m": list(scn.lever_imu_to_antenna_b),
                   "lever_arm_imu_to_cg_m": [-x for x in scn.lever_cg_to_imu_b],
                   "initial_latitude_deg": scn.start_lat_deg},
        "zenoh": {"enabled": zenoh, "listen_port": zenoh_port},
        "smoother": {"enabled": smoother},
        "log": {"directory": str(tmp / "logs"), "status_interval_s": 3600.0},
    })


def output_gaps(rows: np.ndarray, sent: np.ndarray, limit_s: float = 0.020) -> dict:
    """Output gaps over ``limit_s`` and how many of them the sensors' stand-in made itself.

    The probe's write times of the IMU steps against the host times at which the
    emitter sent its frames (the same monotonic clock): a gap is the sender's when,
    between the last frame sent before the gap began and the first one after it
    ended, the emitter itself sent nothing for more than ``limit_s``.
    """
    rx, wrote = rows[:, 0], rows[:, 4]
    w = wrote[np.isfinite(rx) & np.isfinite(wrote)]
    gaps = np.diff(w)
    sent = np.sort(sent)
    sender_gaps = np.diff(sent)
    own, by_sender = [], 0
    for i in np.flatnonzero(gaps > limit_s):
        lo = max(int(np.searchsorted(sent, w[i], side="right")) - 1, 0)
        hi = int(np.searchsorted(sent, w[i + 1], side="left"))
        seg = sent[lo:hi + 1]
        if seg.size >= 2 and np.diff(seg).max() > limit_s:
            by_sender += 1
        else:
            own.append(float(gaps[i] * 1e3))
    return {"gaps_over_20ms": int((gaps > limit_s).sum()), "made_by_sender": by_sender,
            "daemon_own": len(own), "daemon_own_ms": own,
            "sender_gap_ms_max": float(sender_gaps.max() * 1e3) if sender_gaps.size else math.nan,
            "sender_gaps_over_20ms": int((sender_gaps > limit_s).sum())}


def late_steps(rows: np.ndarray, limit_s: float = 1e-3) -> dict:
    """Where the steps whose telegrams came later than ``limit_s`` after the sample lost their time.

    A step's latency (written - rx) is split into: the previous step still busy after the
    sample arrived (its settle, record, garbage collection phases), the wake-up
    (scheduling, the GIL), decoding, the processor and the telegram writes. Returns the
    p50/p99 of each phase over all steps and, over the late steps, the mean of each part
    and how many steps each part dominated.
    """
    rx, wake, dec, push, wrote, settled, rec, coll = rows.T
    ok = np.isfinite(rx) & np.isfinite(wrote)
    prev = np.vstack([np.full((1, rows.shape[1]), np.nan), rows[:-1]])
    p_wrote, p_settled, p_rec, p_coll = prev[:, 4], prev[:, 5], prev[:, 6], prev[:, 7]
    busy = lambda a, b: np.clip(np.nan_to_num(b - np.maximum(a, rx)), 0.0, None)
    parts = {"prev_publish": busy(np.full_like(rx, -np.inf), p_wrote), "prev_settle": busy(p_wrote, p_settled),
             "prev_record": busy(p_settled, p_rec), "prev_gc": busy(p_rec, p_coll),
             "wake": wake - np.fmax(rx, np.nan_to_num(p_coll, nan=-np.inf)), "decode": dec - wake,
             "push": push - dec, "write": wrote - push}
    lat = wrote - rx
    late = ok & (lat > limit_s)
    pct = lambda a, q: float(np.nanpercentile(a[ok], q) * 1e3) if ok.any() else float("nan")
    out = {"steps": int(ok.sum()), "late": int(late.sum()),
           "phase_ms": {k: {"p50": pct(v, 50), "p99": pct(v, 99)} for k, v in parts.items()},
           "phase_ms_own": {k: {"p50": pct(v, 50), "p99": pct(v, 99)} for k, v in
                            (("settle", settled - wrote), ("record", rec - settled), ("gc", coll - rec))}}
    if late.any():
        stack = np.vstack([np.clip(parts[k][late], 0.0, None) for k in parts])
        out["late_mean_ms"] = {k: float(stack[i].mean() * 1e3) for i, k in enumerate(parts)}
        dom = np.argmax(stack, axis=0)
        out["late_dominated_by"] = {k: int((dom == i).sum()) for i, k in enumerate(parts)}
    return out


def run(duration_s: float, scenario: str = "transit", zenoh: bool = True, smoother: bool = True) -> dict:
    import tempfile
    from seapath.daemon import Daemon
    tmp = Path(tempfile.mkdtemp(prefix="seapath-latency-"))
    imu_port, nmea_port, out_port = (free_port(socket.SOCK_DGRAM) for _ in range(3))
    zenoh_port = free_port(socket.SOCK_STREAM)
    # the bridge's receiver runs in its own process, as it would on the ship's network
    sink = subprocess.Popen([sys.executable, "-c", SINK, str(out_port)], preexec_fn=other_machine,
                            stdout=subprocess.PIPE, text=True)
    cfg = service_config(tmp, imu_port, nmea_port, out_port, zenoh_port, scenario, zenoh, smoother)
    daemon = Daemon(cfg, stdout=io.StringIO(), stderr=io.StringIO())     # stopped after the emitter
    daemon.probe = StepProbe()
    thread = threading.Thread(target=daemon.run, name="daemon")
    thread.start()
    time.sleep(1.0)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    # the simulator stands for the sensors and the console for a client on the bridge: on a vessel they
    # are other machines, here they share the 2 cores, so they run as SCHED_IDLE (other_machine)
    # the sensors' stand-in sends at normal priority (an IMU sends on time), its simulation made beforehand
    sent_path = tmp / "sent.npy"
    emitter = subprocess.Popen([sys.executable, "-c", EMITTER, str(imu_port), str(nmea_port), str(duration_s),
                                scenario, str(sent_path)], env=env)
    console = subprocess.Popen([sys.executable, "-m", "seapath", "console", "--connect",
                                f"tcp/127.0.0.1:{zenoh_port}"], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, env=env, preexec_fn=other_machine)
    try:
        emitter.wait(timeout=duration_s + 300)       # it first simulates the whole run
        time.sleep(0.5)
        daemon.stop.set()
        thread.join(timeout=60)
    finally:
        console.terminate()
        console.wait(timeout=10)
        sink.terminate()
        received = [int((sink.communicate(timeout=10)[0] or "0").split()[-1] or 0)]
    summary = daemon.latency.summary()
    summary["late_steps"] = late_steps(daemon.probe.rows())
    summary["output_gaps"] = output_gaps(daemon.probe.rows(), np.load(sent_path) if sent_path.exists()
                                         else np.zeros(0))
    smoother = daemon.health.get("states", {})
    zen = daemon.health.get("zenoh", {})
    return {"scenario": scenario, "duration_s": duration_s, "zenoh": zenoh, "smoother_enabled": smoother,
            **summary, "udp_datagrams_received": received[0],
            "final_health": {k: v.get("state") for k, v in smoother.items()},
            "zenoh_published": {k: v for k, v in zen.items() if isinstance(v, (int, float))},
            "smoother": {k: daemon.health.get("smoother", {}).get(k) for k in
                         ("updates", "update_ms_median", "update_ms_p99", "late_results", "dropped_inputs",
                          "smoother_feedback")},
            "smoother_active": bool(daemon.snapshot is not None and daemon.snapshot.counters.get("external_updates")),
            "external_updates": (daemon.snapshot.counters.get("external_updates", 0) if daemon.snapshot else 0)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=240.0, help="seconds of real time")
    p.add_argument("--scenario", default="transit")
    p.add_argument("--out", default=str(RESULTS / "latency.json"))
    p.add_argument("--quick", action="store_true", help="a short smoke run (30.0 s)")
    p.add_argument("--no-zenoh", action="store_true", help="diagnostic: zenoh off (the target is with it on)")
    p.add_argument("--no-smoother", action="store_true", help="diagnostic: smoother off (the target is with it)")
    args = p.parse_args(argv)
    if args.quick:
        args.duration = 30.0
    res = run(args.duration, args.scenario, zenoh=not args.no_zenoh, smoother=not args.no_smoother)
    rows = [("latency p50 [ms]", res["latency_ms_p50"], "-"), ("latency p99 [ms]", res["latency_ms_p99"], "<= 1"),
            ("latency max [ms]", res["latency_ms_max"], "-"), ("steps over 1 ms", res["latency_over_1ms"], "-"),
            ("output gap p50 [ms]", res["gap_ms_p50"], "5"), ("output gap max [ms]", res["gap_ms_max"], "<= 20"),
            ("gaps over 20 ms", res["gaps_over_20ms"], "0"),
            ("input gap max [ms]", res["input_gap_ms_max"], "-"), ("input gaps over 20 ms", res["input_gaps_over_20ms"], "-")]
    print(f"service latency, {res['scenario']}, {res['duration_s']:.0f} s, {res['samples']} steps, smoother "
          f"feedback {res['external_updates']}, smoother {res['smoother']}, zenoh {res['zenoh_published']}")
    print(f"{'quantity':24s} {'measured':>10s} {'target':>8s}")
    for name, v, target in rows:
        print(f"{name:24s} {v:10.3f} {target:>8s}" if isinstance(v, float) else f"{name:24s} {v:10d} {target:>8s}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=2, default=str) + "\n")
    ls = res["late_steps"]
    print(f"late steps (> 1 ms): {ls['late']} of {ls['steps']}; mean ms per part: "
          + ", ".join(f"{k} {v:.3f}" for k, v in ls.get("late_mean_ms", {}).items()))
    print("  dominated by: " + ", ".join(f"{k} {v}" for k, v in ls.get("late_dominated_by", {}).items()))
    print("  phase p50/p99 ms: " + ", ".join(f"{k} {v['p50']:.3f}/{v['p99']:.3f}" for k, v in
                                           {**ls["phase_ms"], **ls["phase_ms_own"]}.items()))
    og = res["output_gaps"]
    print(f"output gaps over 20 ms: {og['gaps_over_20ms']}, {og['made_by_sender']} of them while the sensors' "
          f"stand-in itself sent no frame for over 20 ms (its largest gap {og['sender_gap_ms_max']:.1f} ms, "
          f"{og['sender_gaps_over_20ms']} over 20 ms); the daemon's own: {og['daemon_own']} "
          f"{[round(g, 1) for g in og['daemon_own_ms']]}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
