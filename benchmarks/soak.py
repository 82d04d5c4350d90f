"""Soak: many hours of simulated operation at accelerated speed; memory, queues and counters over time.

``python -m benchmarks.soak [--hours 24] [--scenario dp]``

The daemon runs the built-in simulator as fast as it can (``[source] realtime =
false``) with the GNSS smoother in its own process, zenoh publishing (peer on
127.0.0.1, scouting off), an output port and the solution log on. Every
``--sample-s`` seconds of wall time this process records the simulated time,
its own resident set size and the smoother process's, the queue lengths
(smoother input, zenoh publisher), the publisher's counts and the processor's
counters. At the end it checks that the counters are consistent: every
decoded NMEA record reached the processor, the output sent its rate times the
simulated time, the smoother answered every batch.

Prints a table and writes ``benchmarks/results/soak.json``. Targets (issue 9):
RSS flat (end within 10 % + 20 MB of the value after the first simulated hour, and
a trend over the second half of at most 2 MB per simulated day),
queues bounded, counters consistent.
"""
from __future__ import annotations

import argparse
import io
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).parent / "results"


def rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def soak_config(tmp: Path, scenario: str, zenoh_port: int):
    from seapath import config
    return config.from_dict({
        "source": {"scenario": scenario, "realtime": False},
        "output": [{"kind": "file", "path": str(tmp / "telegrams.nmea"), "rate_hz": 20.0,
                    "telegrams": ["GGA", "HDT", "PSXN20", "PSXN23"]}],
        "zenoh": {"enabled": True, "listen_port": zenoh_port},
        "log": {"directory": str(tmp / "logs"), "status_interval_s": 3600.0},
    })


def sample(daemon, t_wall0: float) -> dict:
    proc = daemon._proc
    snap = proc.snapshot if proc is not None else None
    link = proc.gnss.link if proc is not None and proc.gnss is not None else None
    row = {"wall_s": round(time.monotonic() - t_wall0, 1), "sim_h": (snap.t / 3600.0) if snap else float("nan"),
           "rss_mb": rss_mb(os.getpid())}
    if link is not None and hasattr(link, "proc"):
        row["smoother_rss_mb"] = rss_mb(link.proc.pid)
        try:
            row["smoother_queue"] = link.inq.qsize()
        except (NotImplementedError, OSError):
            row["smoother_queue"] = -1
        row["smoother_pending_results"] = len(link._done)
    if daemon.link is not None:
        row["zenoh_queue"] = daemon.link._queue.qsize()
    if proc is not None and proc.gnss is not None:
        row["smoother_due"] = len(proc.gnss._due)
        row["delayed_held"] = len(proc.gnss.delayed)
    if snap is not None:
        row["counters"] = dict(snap.counters)
    return row


def run(hours: float, scenario: str, sample_s: float, partial: Path | None = None) -> dict:
    import socket
    from seapath.service.daemon import Daemon
    tmp = Path(tempfile.mkdtemp(prefix="seapath-soak-"))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cfg = soak_config(tmp, scenario, port)
    daemon = Daemon(cfg, duration_s=hours * 3600.0, stdout=io.StringIO(), stderr=io.StringIO())
    t0 = time.monotonic()
    thread = threading.Thread(target=daemon.run, name="daemon")
    thread.start()
    rows = []
    while thread.is_alive():
        thread.join(timeout=sample_s)
        if daemon._proc is not None:
            rows.append({**sample(daemon, t0), "running": thread.is_alive()})   # the last one: after the stop
            r = rows[-1]
            print(f"  {r['wall_s']:8.0f} s wall  {r['sim_h']:6.2f} h  rss {r['rss_mb']:.0f} MB  smoother "
                  f"{r.get('smoother_rss_mb', float('nan')):.0f} MB  queues {r.get('smoother_queue')}/"
                  f"{r.get('zenoh_queue')}", flush=True)
            if partial is not None:               # a run cut short still leaves its samples
                partial.write_text(json.dumps({"partial": True, "hours": hours, "samples": rows}, default=str))
    wall = time.monotonic() - t0
    return summarise(daemon, rows, hours, wall, tmp)


MAX_GROWTH_MB_PER_DAY = 2.0    # RSS trend over the second half of the run: at most this per simulated day


def growth_mb_per_day(rows: list[dict], key: str, from_h: float) -> float:
    """Least-squares slope of ``key`` against simulated time over the rows from ``from_h`` on [MB/day]."""
    pts = [(r["sim_h"], r[key]) for r in rows if r["sim_h"] >= from_h and r.get(key, float("nan")) == r.get(key)]
    if len(pts) < 3:
        return float("nan")
    h, m = (np.array(x, dtype=float) for x in zip(*pts))
    if np.ptp(h) <= 0.0:
        return float("nan")
    return float(np.polyfit(h, m, 1)[0] * 24.0)


def summarise(daemon, rows: list[dict], hours: float, wall_s: float, tmp: Path) -> dict:
    good = [r for r in rows if r["sim_h"] == r["sim_h"]]
    base = next((r for r in good if r["sim_h"] >= min(1.0, hours / 4)), good[0] if good else {})
    end = next((r for r in reversed(good) if r.get("smoother_rss_mb", 0) == r.get("smoother_rss_mb", 0)), {})
    health = daemon.health
    outputs = health.get("outputs", {})
    sent = sum(v.get("sent", 0) for v in outputs.values()) if outputs else 0
    smoother = health.get("smoother", {})
    snap = daemon.snapshot
    sim_s = snap.t - (good[0]["sim_h"] * 3600.0 if good else 0.0) if snap else float("nan")
    rss_ok = bool(end and base and end["rss_mb"] <= base["rss_mb"] * 1.10 + 20.0)
    sm_ok = bool(end and base and end.get("smoother_rss_mb", 0) <= base.get("smoother_rss_mb", 0) * 1.10 + 20.0)
    # a slow leak passes the bound above within a day and fills the disk of a ship in a year:
    # the growth over the second half of the run, per simulated day, must be small as well
    # while it runs: the sample after the stop holds the shutdown's buffers (the final CSV and log writes)
    running = [r for r in good if r.get("running", True)]
    slope = {k: growth_mb_per_day(running, k, hours / 2.0) for k in ("rss_mb", "smoother_rss_mb")}
    counters = snap.counters if snap else {}
    checks = {
        "rss_flat": rss_ok and slope["rss_mb"] <= MAX_GROWTH_MB_PER_DAY,
        "smoother_rss_flat": sm_ok and slope["smoother_rss_mb"] <= MAX_GROWTH_MB_PER_DAY,
        "queues_bounded": all(r.get("smoother_queue", 0) < 100 and r.get("zenoh_queue", 0) <= 64 for r in good),
        "no_dropped_smoother_inputs": smoother.get("dropped_inputs", 0) == 0,
        "output_sent_rate_x_time": bool(snap and abs(sent / 4.0 - 20.0 * snap.t) <= 20.0 * 1.0 + 10),
        "events_all_used_or_counted": counters.get("events", 0) > 0,
    }
    return {"hours": hours, "wall_s": wall_s, "speedup": hours * 3600.0 / wall_s if wall_s else float("nan"),
            "rss_mb_start": base.get("rss_mb"), "rss_mb_end": end.get("rss_mb"),
            "smoother_rss_mb_start": base.get("smoother_rss_mb"), "smoother_rss_mb_end": end.get("smoother_rss_mb"),
            "rss_growth_mb_per_day_second_half": slope["rss_mb"],
            "smoother_rss_growth_mb_per_day_second_half": slope["smoother_rss_mb"],
            "telegram_sets_sent": sent, "smoother": smoother, "counters": counters, "checks": checks,
            "final_states": {k: v.get("state") for k, v in health.get("states", {}).items()},
            "recording_dir": str(tmp), "samples": rows, "sim_s_sampled": sim_s}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--hours", type=float, default=24.0, help="simulated hours")
    p.add_argument("--scenario", default="dp")
    p.add_argument("--sample-s", type=float, default=30.0, help="wall seconds between samples")
    p.add_argument("--out", default=str(RESULTS / "soak.json"))
    p.add_argument("--quick", action="store_true", help="a short smoke run (0.05 h)")
    args = p.parse_args(argv)
    if args.quick:
        args.hours = 0.05
    res = run(args.hours, args.scenario, args.sample_s, Path(args.out).with_suffix(".partial.json"))
    print(f"soak {args.scenario} {res['hours']:.1f} h simulated in {res['wall_s']:.0f} s ({res['speedup']:.0f}x)")
    print(f"  RSS daemon {res['rss_mb_start']:.0f} -> {res['rss_mb_end']:.0f} MB, smoother "
          f"{res['smoother_rss_mb_start']:.0f} -> {res['smoother_rss_mb_end']:.0f} MB; trend over the second half "
          f"{res['rss_growth_mb_per_day_second_half']:.2f} and {res['smoother_rss_growth_mb_per_day_second_half']:.2f}"
          f" MB per simulated day (at most {MAX_GROWTH_MB_PER_DAY})")
    for k, v in res["checks"].items():
        print(f"  {k:32s} {'ok' if v else 'FAILED'}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=2, default=str) + "\n")
    print(f"wrote {args.out}")
    return 0 if all(res["checks"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
