"""Latency of one ``Processor.push`` + ``Publisher.publish`` per block of IMU samples (the 200 Hz daemon path).

The shipboard daemon processes each IMU sample as it arrives and must write the
telegram within 1 ms (p99) of its arrival. This drives the simulator
(``transit``, the default configuration with the simulated installation, smoother
off) through :class:`~seapath.service.processor.Processor` in blocks of ``--blocks``
samples, decodes the simulator's NMEA lines as the daemon does and publishes the
default output on a ``StringIO``. The first ``--warmup`` seconds (alignment, the
first adaptive heave design) are not timed; the next ``--duration`` seconds are.
Prints p50/p99/max per block size, of the wall time (what the deadline sees, including
preemption by other processes) and of the thread's CPU time (``time.thread_time``: the
cost itself, robust on a shared machine), and writes ``benchmarks/results/push_cost.json``.

    python -m benchmarks.push_cost [--warmup 300] [--duration 300] [--blocks 1,10] [--dump out.npz]

``--dump`` saves every solution column and the published text per block size
(``<dump>.b<size>.npz``), to check that an optimisation leaves the outputs alone.
"""
from __future__ import annotations

import argparse
import io
import json
import platform
import time
from dataclasses import fields, replace
from pathlib import Path

import numpy as np

from seapath import config as config_mod
from seapath.fusion.lever import MotionBlock
from seapath.io.nmea_in import NmeaDecoder, NmeaGnssAssembler
from seapath.outputs.publisher import Publisher
from seapath.service.processor import Processor, SolutionBlock
from seapath.service.sources import SimulatorSource

RESULTS = Path(__file__).resolve().parent / "results"


def _columns(sol: SolutionBlock) -> dict[str, np.ndarray]:
    """Every numeric column of a solution (motion fields prefixed ``motion_``)."""
    out = {f: getattr(sol, f) for f in SolutionBlock.__dataclass_fields__ if f not in ("status", "motion")}
    if sol.motion is not None:
        out.update({f"motion_{f.name}": getattr(sol.motion, f.name) for f in fields(MotionBlock)
                    if f.name != "names"})
    return out


def run(block: int, warmup_s: float, duration_s: float, scenario: str, seed: int,
        keep: bool) -> tuple[np.ndarray, dict[str, np.ndarray] | None, str]:
    """Per-block latency and CPU time [s] (K, 2) over the timed part; the solution columns and published text
    if ``keep``."""
    cfg = config_mod.Config()
    src = SimulatorSource(replace(cfg.source, scenario=scenario, seed=seed))
    cfg = src.adjust_config(cfg)
    proc = Processor(cfg, None, smoother="off")
    dec, asm = NmeaDecoder(), NmeaGnssAssembler()
    text = io.StringIO()
    pub = Publisher(cfg.output, text)
    lat: list[float] = []
    sols: list[SolutionBlock] = []
    t_start = None
    while True:
        b = src.next_block()
        t_start = float(b.imu.t[0]) if t_start is None else t_start
        if b.imu.t[0] - t_start >= warmup_s + duration_s:
            break
        timed = b.imu.t[0] - t_start >= warmup_s
        events = []
        for t, line in b.lines:
            events.extend(asm.feed(dec.decode(line, t)))
        for i in range(0, b.imu.t.size, block):
            t0, c0 = time.perf_counter(), time.thread_time()
            sol = proc.push(b.imu.slice(i, i + block), events if i == 0 else [])
            pub.publish(proc.snapshot, (0.0, 0.0, 0.0))
            if timed:
                lat.append((time.perf_counter() - t0, time.thread_time() - c0))
            if keep:
                sols.append(sol)
    cols = _columns(SolutionBlock.concat(sols)) if keep else None
    return np.array(lat).reshape(-1, 2), cols, text.getvalue()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--warmup", type=float, default=300.0, help="untimed seconds of sensor data first")
    ap.add_argument("--duration", type=float, default=300.0, help="timed seconds of sensor data")
    ap.add_argument("--blocks", default="1,10", help="comma-separated block sizes [samples]")
    ap.add_argument("--scenario", default="transit")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--dump", default="", help="save outputs to <dump>.b<size>.npz")
    args = ap.parse_args()
    rows = []
    print(f"{'block':>6} {'pushes':>7} | wall: {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} | "
          f"cpu: {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} | {'us/sample':>9}")
    for block in (int(x) for x in args.blocks.split(",")):
        lat, cols, text = run(block, args.warmup, args.duration, args.scenario, args.seed, bool(args.dump))
        wall, cpu = (np.percentile(lat[:, k] * 1e3, [50, 99, 100]) for k in (0, 1))
        row = {"block_samples": block, "pushes": int(lat.shape[0]),
               **{f"{name}_{q}_ms": float(v) for name, vals in (("wall", wall), ("cpu", cpu))
                  for q, v in zip(("p50", "p99", "max"), vals)},
               "mean_us_per_sample": float(lat[:, 0].mean() * 1e6 / block)}
        rows.append(row)
        print(f"{block:>6} {lat.shape[0]:>7} |       {wall[0]:>7.3f} {wall[1]:>7.3f} {wall[2]:>7.3f} |      "
              f"{cpu[0]:>7.3f} {cpu[1]:>7.3f} {cpu[2]:>7.3f} | {row['mean_us_per_sample']:>9.1f}")
        if cols is not None:
            np.savez(f"{args.dump}.b{block}.npz", published=np.array(text), **cols)
    RESULTS.mkdir(exist_ok=True)
    out = {"benchmark": "push_cost", "scenario": args.scenario, "seed": args.seed, "warmup_s": args.warmup,
           "duration_s": args.duration, "smoother": "off", "python": platform.python_version(),
           "machine": platform.machine(), "rows": rows}
    (RESULTS / "push_cost.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
