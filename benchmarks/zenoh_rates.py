"""zenoh delivery benchmark: rates, latency and liveliness loss with real sessions on 127.0.0.1.

Starts ``seapath run`` (built-in simulator, real time) as a separate process
listening on a free loopback port, subscribes from this process with an
explicit endpoint (multicast scouting off), measures over ``--window`` seconds
the attitude, nav and status rates, attitude sequence gaps and the latency from
sample time (payload ``t_unix``) to the subscriber, queries status, config and
version, then kills the daemon with SIGKILL and times the liveliness loss.

    python -m benchmarks.zenoh_rates --window 10     # table on stdout, JSON in benchmarks/results/zenoh.json
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import zenoh

from seapath.tools.console import session_config

RESULTS = Path(__file__).resolve().parent / "results" / "zenoh.json"
BASE = "seapath/bench-vessel/mru1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_port(port: int, proc: subprocess.Popen, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise RuntimeError("the daemon did not listen")


def start(tmp: Path, port: int, duration_s: float) -> subprocess.Popen:
    cfg = tmp / "bench.toml"
    cfg.write_text(f'[vessel]\nname = "bench-vessel"\n[source]\nrealtime = true\n'
                   f'[log]\nsolution_file = false\ndirectory = "{tmp}"\n[zenoh]\nlisten_port = {port}\n')
    return subprocess.Popen([sys.executable, "-m", "seapath", "run", "--config", str(cfg), "--duration",
                             str(duration_s)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


def percentile(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * (len(xs) - 1)))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window", type=float, default=10.0, help="measured window, seconds")
    ap.add_argument("--warmup", type=float, default=2.0, help="seconds after the first sample before measuring")
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    port = free_port()
    arrivals: dict[str, list[tuple[float, dict]]] = {"attitude": [], "nav": [], "status": []}
    lock, alive, gone = threading.Lock(), threading.Event(), []

    def on_sample(s: zenoh.Sample) -> None:
        key = str(s.key_expr).rsplit("/", 1)[-1]
        if key in arrivals:
            now = time.time()
            with lock:
                arrivals[key].append((now, json.loads(s.payload.to_string())))

    def on_live(s: zenoh.Sample) -> None:
        (alive.set() if s.kind == zenoh.SampleKind.PUT else gone.append(time.monotonic()))

    with tempfile.TemporaryDirectory() as tmp:
        proc = start(Path(tmp), port, args.window + args.warmup + 60.0)
        try:
            wait_port(port, proc)
            with zenoh.open(session_config([f"tcp/127.0.0.1:{port}"])) as session:
                session.liveliness().declare_subscriber(BASE, on_live, history=True)
                session.declare_subscriber(f"{BASE}/*", on_sample)
                if not alive.wait(10.0):
                    raise RuntimeError("no liveliness token")
                time.sleep(args.warmup)
                with lock:
                    n0 = {k: len(v) for k, v in arrivals.items()}
                w0 = time.time()
                time.sleep(args.window)
                w1 = time.time()
                with lock:
                    got = {k: v[n0[k]:] for k, v in arrivals.items()}
                queries = {k: sum(1 for r in session.get(f"{BASE}/{k}", timeout=3.0) if r.ok is not None)
                           for k in ("status", "config", "version")}
                t_kill = time.monotonic()
                os.killpg(proc.pid, signal.SIGKILL)
                while not gone and time.monotonic() - t_kill < 10.0:
                    time.sleep(0.01)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    window = w1 - w0
    att = got["attitude"]
    lat_ms = [(recv - d["t_unix"]) * 1e3 for recv, d in att]
    seqs = [d["seq"] for _, d in att]
    res = {"window_s": round(window, 3),
           "rate_hz": {k: round(len(v) / window, 2) for k, v in got.items()},
           "attitude_samples": len(att), "attitude_seq_gaps": (seqs[-1] - seqs[0] + 1 - len(seqs)) if seqs else None,
           "latency_ms": {"median": round(statistics.median(lat_ms), 2), "p99": round(percentile(lat_ms, 0.99), 2),
                          "max": round(max(lat_ms), 2)},
           "queries_answered": queries,
           "liveliness_loss_s": round(gone[0] - t_kill, 3) if gone else None}
    print(f"window {res['window_s']} s: attitude {res['rate_hz']['attitude']} Hz, nav {res['rate_hz']['nav']} Hz, "
          f"status {res['rate_hz']['status']} Hz; attitude gaps {res['attitude_seq_gaps']}")
    print(f"latency sample->subscriber: median {res['latency_ms']['median']} ms, p99 {res['latency_ms']['p99']} ms, "
          f"max {res['latency_ms']['max']} ms")
    print(f"queries answered {queries}; liveliness loss after kill -9: {res['liveliness_loss_s']} s")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=2) + "\n")
    return 0 if res["rate_hz"]["attitude"] >= 195.0 and gone else 1


if __name__ == "__main__":
    sys.exit(main())
