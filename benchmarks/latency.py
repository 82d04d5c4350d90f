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
gaps between telegram writes (:class:`seapath.service.daemon.LatencyStats`); also the
latency from the emitter's send of each frame, which adds the delivery and the
reader's own wake-up. The daemon runs with the vessel example's ``[scheduling]``
(SCHED_FIFO 20 for the loop and the IMU reader, on CPU 1, the smoother process on
the other CPU; ``--no-realtime`` for the kernel's default). A SCHED_FIFO 99 probe
pinned to each CPU records when the machine itself stalled (the hypervisor took
the virtual CPU): an output gap it accounts for is counted as the machine's.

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

from seapath.service.daemon import StepProbe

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
from seapath.service.sources import SimulatorEmitter
imu_port, nmea_port, duration = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sent = []
def imu(b):
    sent.append(time.monotonic())         # taken before the send: the daemon may stamp it before sendto returns
    s.sendto(b, ("127.0.0.1", imu_port))
def nmea(b): s.sendto(b, ("127.0.0.1", nmea_port))
# all of the run is simulated first: while sending, the sensors' stand-in takes almost no CPU
SimulatorEmitter(imu, nmea, scenario=sys.argv[4], speedup=1.0).run(duration_s=duration, premake=True)
np.save(sys.argv[5], np.array(sent))      # when each frame left: the sender's own gaps
"""


STALL_PROBE = """
import os, signal, sys, time
import numpy as np
cpu, period, limit, out = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
os.sched_setaffinity(0, {cpu})
os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
stalls, done = [], []
signal.signal(signal.SIGTERM, lambda *_: done.append(1))
while not done:
    t0 = time.monotonic()
    time.sleep(period)
    t1 = time.monotonic()
    if t1 - t0 > period + limit:
        stalls.append((t0 + period, t1))
np.save(out, np.array(stalls).reshape(-1, 2))
"""
STALL_PERIOD_S = 0.002     # the probe's wake-ups: 500 per second per CPU, a few microseconds each
STALL_LIMIT_S = 0.002      # a wake-up later than this is a stall of the whole CPU


def start_stall_probes(tmp: Path) -> list[tuple[subprocess.Popen, Path]]:
    """One process per CPU, pinned, SCHED_FIFO 99: what it cannot run, nothing on that CPU could.

    Nothing in the machine outranks it, so a wake-up of it that comes late by more than
    :data:`STALL_LIMIT_S` means its CPU ran nothing of ours then: the hypervisor took the
    virtual CPU (steal), or the kernel itself held it. An output gap that such stalls
    account for is the machine's, not the daemon's (:func:`output_gaps`). Without the
    permission for SCHED_FIFO a probe exits at once, saves nothing, and no gap is
    attributed to the machine (``machine_stalls.probed`` false).
    """
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    probes = []
    for cpu in cpus:
        out = tmp / f"stalls{cpu}.npy"
        probes.append((subprocess.Popen([sys.executable, "-c", STALL_PROBE, str(cpu), str(STALL_PERIOD_S),
                                         str(STALL_LIMIT_S), str(out)], stderr=subprocess.DEVNULL), out))
    return probes


def stop_stall_probes(probes: list[tuple[subprocess.Popen, Path]]) -> tuple[list[np.ndarray], bool]:
    """Each probe's stalls ``(start, end)`` [s, monotonic]; False if any probe could not run."""
    out, ran = [], True
    for proc, path in probes:
        proc.terminate()
        proc.wait(timeout=10)
        if path.exists():
            out.append(np.load(path))
        else:
            ran = False
    return out, ran and bool(probes)


def stalled_s(stalls: list[np.ndarray], t0: float, t1: float) -> float:
    """The longest time within ``[t0, t1]`` that one CPU was stalled (summed over its stalls)."""
    best = 0.0
    for s in stalls:
        if s.size:
            best = max(best, float(np.clip(np.minimum(s[:, 1], t1) - np.maximum(s[:, 0], t0), 0.0, None).sum()))
    return best


def free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


VESSEL_REALTIME_PRIORITY = 20    # [scheduling] realtime_priority of config/examples/vessel.toml
VESSEL_CPU_WAKE_LATENCY_US = 0   # [scheduling] cpu_wake_latency_us of config/examples/vessel.toml


def vessel_realtime_cpu() -> int:
    """[scheduling] realtime_cpu as config/examples/vessel.toml has it (1), or the last CPU we may use."""
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    return 1 if 1 in cpus and len(cpus) > 1 else (cpus[-1] if len(cpus) > 1 else -1)


def service_config(tmp: Path, imu_port: int, nmea_port: int, out_port: int, zenoh_port: int, scenario: str,
                   zenoh: bool = True, smoother: bool = True, realtime: bool = True, wake_poll: bool = True):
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
                   "lever_arm_imu_to_cg_m": list(scn.lever_imu_to_cg_b),
                   "initial_latitude_deg": scn.start_lat_deg},
        "zenoh": {"enabled": zenoh, "listen_port": zenoh_port},
        "smoother": {"enabled": smoother},
        "scheduling": {"realtime_priority": VESSEL_REALTIME_PRIORITY if realtime else 0,
                       "realtime_cpu": vessel_realtime_cpu() if realtime else -1,
                       "cpu_wake_latency_us": VESSEL_CPU_WAKE_LATENCY_US if wake_poll else -1},
        "log": {"directory": str(tmp / "logs"), "status_interval_s": 3600.0},
    })


def output_gaps(rows: np.ndarray, sent: np.ndarray, limit_s: float = 0.020,
                stalls: list[np.ndarray] | None = None) -> dict:
    """Output gaps over ``limit_s`` and how many of them the sensors' stand-in or the machine made.

    The probe's write times of the IMU steps against the host times at which the
    emitter sent its frames (the same monotonic clock): a gap is the sender's when,
    between the last frame sent before the gap began and the first one after it
    ended, the emitter itself sent nothing for more than ``limit_s``. Of the others, a
    gap is the machine's when a CPU was stalled (``stalls``, :func:`start_stall_probes`)
    for so long within it that without the stall it would have been under ``limit_s``.
    """
    rx, wrote = rows[:, 0], rows[:, 4]
    w = wrote[np.isfinite(rx) & np.isfinite(wrote)]
    gaps = np.diff(w)
    sent = np.sort(sent)
    sender_gaps = np.diff(sent)
    own, by_sender, machine = [], 0, []
    for i in np.flatnonzero(gaps > limit_s):
        lo = max(int(np.searchsorted(sent, w[i], side="right")) - 1, 0)
        hi = int(np.searchsorted(sent, w[i + 1], side="left"))
        seg = sent[lo:hi + 1]
        stall = stalled_s(stalls or [], w[i], w[i + 1])
        if seg.size >= 2 and np.diff(seg).max() > limit_s:
            by_sender += 1
        elif gaps[i] - stall <= limit_s:
            machine.append([float(gaps[i] * 1e3), stall * 1e3])
        else:
            own.append(float(gaps[i] * 1e3))
    return {"gaps_over_20ms": int((gaps > limit_s).sum()), "made_by_sender": by_sender,
            "machine_stalled": len(machine), "machine_stalled_gap_and_stall_ms": machine,
            "daemon_own": len(own), "daemon_own_ms": own,
            "sender_gap_ms_max": float(sender_gaps.max() * 1e3) if sender_gaps.size else math.nan,
            "sender_gaps_over_20ms": int((sender_gaps > limit_s).sum())}


def from_send(rows: np.ndarray, sent: np.ndarray) -> dict:
    """Latency from the emitter's send of each step's oldest frame (not the reader's stamp) to the write.

    Stricter than the issue's measure: it adds the loopback delivery and the reader
    thread's own wake-up before it stamps the chunk. Each step's receive stamp is
    matched with the last frame sent before it (frames go every 5 ms).
    """
    rx, wrote = rows[:, 0], rows[:, 4]
    ok = np.isfinite(rx) & np.isfinite(wrote)
    sent = np.sort(sent)
    if not ok.any() or sent.size == 0:
        return {}
    i = np.searchsorted(sent, rx[ok], side="right") - 1
    good = i >= 0
    lat = (wrote[ok][good] - sent[i[good]]) * 1e3
    stamp = (rx[ok][good] - sent[i[good]]) * 1e3
    return {"latency_ms_p50": float(np.percentile(lat, 50)), "latency_ms_p99": float(np.percentile(lat, 99)),
            "latency_ms_max": float(lat.max()), "over_1ms": int((lat > 1.0).sum()),
            "send_to_stamp_ms_p50": float(np.percentile(stamp, 50)),
            "send_to_stamp_ms_p99": float(np.percentile(stamp, 99))}


def steal_s() -> float:
    """CPU time the hypervisor took from this VM so far (``/proc/stat`` steal, all CPUs), nan if unknown."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return math.nan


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


def run(duration_s: float, scenario: str = "transit", zenoh: bool = True, smoother: bool = True,
        realtime: bool = True, wake_poll: bool = True) -> dict:
    import tempfile
    from seapath.service.daemon import Daemon
    tmp = Path(tempfile.mkdtemp(prefix="seapath-latency-"))
    imu_port, nmea_port, out_port = (free_port(socket.SOCK_DGRAM) for _ in range(3))
    zenoh_port = free_port(socket.SOCK_STREAM)
    # the bridge's receiver runs in its own process, as it would on the ship's network
    sink = subprocess.Popen([sys.executable, "-c", SINK, str(out_port)], preexec_fn=other_machine,
                            stdout=subprocess.PIPE, text=True)
    cfg = service_config(tmp, imu_port, nmea_port, out_port, zenoh_port, scenario, zenoh, smoother, realtime,
                         wake_poll)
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
    probes = start_stall_probes(tmp)
    steal0 = steal_s()
    emitter = subprocess.Popen([sys.executable, "-c", EMITTER, str(imu_port), str(nmea_port), str(duration_s),
                                scenario, str(sent_path)], env=env)
    console = subprocess.Popen([sys.executable, "-m", "seapath", "console", "--connect",
                                f"tcp/127.0.0.1:{zenoh_port}"], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, env=env, preexec_fn=other_machine)
    try:
        emitter.wait(timeout=duration_s + 300)       # it first simulates the whole run
        steal = steal_s() - steal0
        time.sleep(0.5)
        daemon.stop.set()
        thread.join(timeout=60)
    finally:
        console.terminate()
        console.wait(timeout=10)
        sink.terminate()
        received = [int((sink.communicate(timeout=10)[0] or "0").split()[-1] or 0)]
        stalls, probed = stop_stall_probes(probes)
    summary = daemon.latency.summary()
    sent = np.load(sent_path) if sent_path.exists() else np.zeros(0)
    summary["late_steps"] = late_steps(daemon.probe.rows())
    summary["output_gaps"] = output_gaps(daemon.probe.rows(), sent, stalls=stalls)
    summary["machine_stalls"] = {
        "probed": probed, "limit_ms": STALL_LIMIT_S * 1e3,
        "per_cpu": [{"stalls": int(s.shape[0]), "max_ms": float((s[:, 1] - s[:, 0]).max() * 1e3) if s.size else 0.0,
                     "total_ms": float((s[:, 1] - s[:, 0]).sum() * 1e3) if s.size else 0.0} for s in stalls]}
    summary["from_send"] = from_send(daemon.probe.rows(), sent)
    rt = daemon.realtime
    summary["realtime"] = {"priority": cfg.scheduling.realtime_priority, "cpu": cfg.scheduling.realtime_cpu,
                           "threads": sorted(rt.threads) if rt else [], "refused": rt.refused if rt else "",
                           "cpu_wake_latency_us": cfg.scheduling.cpu_wake_latency_us,
                           "wake_latency_held": bool(daemon.wake and daemon.wake.granted),
                           "wake_latency_refused": daemon.wake.refused if daemon.wake else ""}
    summary["steal_s"] = steal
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
    p.add_argument("--no-realtime", action="store_true", help="diagnostic: [scheduling] realtime_priority 0 and "
                   f"realtime_cpu -1 (the vessel example, and this benchmark, use {VESSEL_REALTIME_PRIORITY} and 1)")
    p.add_argument("--no-wake-poll", action="store_true", help="diagnostic: [scheduling] cpu_wake_latency_us -1 "
                   f"(the vessel example, and this benchmark, use {VESSEL_CPU_WAKE_LATENCY_US}: idle CPUs poll)")
    args = p.parse_args(argv)
    if args.quick:
        args.duration = 30.0
    res = run(args.duration, args.scenario, zenoh=not args.no_zenoh, smoother=not args.no_smoother,
              realtime=not args.no_realtime, wake_poll=not args.no_wake_poll)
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
          f"{og['sender_gaps_over_20ms']} over 20 ms); {og['machine_stalled']} while a CPU stalled "
          f"(gap, stall ms: {[[round(x, 1) for x in g] for g in og['machine_stalled_gap_and_stall_ms']]}); "
          f"the daemon's own: {og['daemon_own']} {[round(g, 1) for g in og['daemon_own_ms']]}")
    ms = res["machine_stalls"]
    print("CPU stalls (a SCHED_FIFO 99 probe per CPU late by over "
          f"{ms['limit_ms']:.0f} ms): " + ("; ".join(f"cpu{i} {c['stalls']}, max {c['max_ms']:.1f} ms, total "
                                                  f"{c['total_ms']:.0f} ms" for i, c in enumerate(ms["per_cpu"]))
                                         if ms["probed"] else "not probed (no SCHED_FIFO)"))
    fs = res["from_send"]
    if fs:
        print(f"from the sensors' send instead of the reader's stamp: p50 {fs['latency_ms_p50']:.3f}, p99 "
              f"{fs['latency_ms_p99']:.3f}, max {fs['latency_ms_max']:.1f} ms (send to stamp p50/p99 "
              f"{fs['send_to_stamp_ms_p50']:.3f}/{fs['send_to_stamp_ms_p99']:.3f} ms)")
    r = res["realtime"]
    print(f"real-time scheduling: priority {r['priority']} on CPU {r['cpu']}, threads {r['threads']}"
          + (f", refused: {r['refused']}" if r["refused"] else "")
          + f"; CPU wake-up latency limit {r['cpu_wake_latency_us']} us"
          + (" held" if r["wake_latency_held"] else f" not held {r['wake_latency_refused']}".rstrip())
          + f"; hypervisor steal {res['steal_s']:.2f} s")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
