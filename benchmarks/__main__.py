"""The benchmark suite in one command: accuracy and performance over the simulator scenarios.

Problem: each benchmark module (``benchmarks/mru.py``, ``smoother.py``,
``heave.py``, ``zenoh_rates.py``, ``fuzz_decoders.py`` and, where present,
``latency.py`` and ``soak.py``) prints its own table and writes its own JSON;
the figures a reader wants side by side (errors per scenario with and without
each aiding source, costs, real-time factors, latency, memory) are spread over
them. This runs each module in its own process (``python -m benchmarks.<name>``),
records its exit status, wall time and peak resident memory (``os.wait4``), and
builds ``SUMMARY.md``, one Markdown page of tables, from the JSON files.

A module that fails is recorded in the summary and the others still run; the
exit status is then 1. ``--quick`` passes each module short-duration flags (a
smoke run: the figures are not the reference ones) and keeps its JSON under
``benchmarks/results/quick/``, leaving the full results in place.

    python -m benchmarks                     # the full suite, about 20 min on 2 cores
    python -m benchmarks --quick             # a smoke run, about 7 min
    python -m benchmarks --only mru,smoother # some modules
    python -m benchmarks --summary-only      # rebuild SUMMARY.md from the JSON files
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterator

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
MODULES = ("mru", "smoother", "heave", "zenoh_rates", "fuzz_decoders", "latency", "soak")
OPTIONAL = ("latency", "soak")          # run only if the module exists
QUICK_ARGS = {
    "mru": ["--seeds", "1", "--duration", "300", "--settle", "120"],
    "smoother": ["--duration", "400", "--settle", "120"],
    "heave": ["--duration", "600", "--settle", "300", "--no-surge-sway"],
    "zenoh_rates": ["--window", "3", "--warmup", "1"],
    "fuzz_decoders": ["--count", "20000"],
}
RUNS_FILE = "runs.json"
DASH = "–"


@dataclass
class ModuleRun:
    """One benchmark process: arguments, exit code, wall time [s], peak resident memory [MiB]."""

    name: str
    args: list[str]
    returncode: int
    wall_s: float
    max_rss_mib: float
    finished_unix: float


def available(names: list[str]) -> list[str]:
    """The modules among ``names`` that exist (optional ones may not yet)."""
    return [n for n in names if (HERE / f"{n}.py").is_file()]


def module_args(name: str, quick: bool) -> list[str]:
    """The flags for ``name``: none for the full run; the short ones for ``--quick``.

    A module without an entry in :data:`QUICK_ARGS` gets ``--quick`` if its
    argument parser declares it, and its defaults otherwise.
    """
    if not quick:
        return []
    if name in QUICK_ARGS:
        return list(QUICK_ARGS[name])
    return ["--quick"] if '"--quick"' in (HERE / f"{name}.py").read_text() else []


def run_module(name: str, args: list[str]) -> ModuleRun:
    """Run ``python -m benchmarks.<name> ARGS`` from the repository root; its output goes to ours."""
    print(f"== python -m benchmarks.{name} {' '.join(args)}".rstrip(), flush=True)
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", f"benchmarks.{name}", *args], cwd=HERE.parent)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    rss_mib = usage.ru_maxrss / 1024.0            # kilobytes on Linux
    print(f"== {name}: exit {proc.returncode}, {wall:.0f} s, peak RSS {rss_mib:.0f} MiB", flush=True)
    return ModuleRun(name, args, proc.returncode, wall, rss_mib, time.time())


@contextlib.contextmanager
def diverted(source: Path, dest: Path) -> Iterator[None]:
    """Move the JSON files a module writes into ``source`` to ``dest``, restoring what was there."""
    before = {p.name: p.read_bytes() for p in source.glob("*.json")}
    try:
        yield
    finally:
        dest.mkdir(parents=True, exist_ok=True)
        for p in source.glob("*.json"):
            if before.get(p.name) != p.read_bytes():
                shutil.copyfile(p, dest / p.name)
                if p.name in before:
                    p.write_bytes(before[p.name])
                else:
                    p.unlink()


def record_runs(results: Path, runs: list[ModuleRun]) -> None:
    """Merge ``runs`` into ``results/runs.json`` (one entry per module, the newest)."""
    path = results / RUNS_FILE
    old = load_json(path) or {}
    old.update({r.name: asdict(r) for r in runs})
    results.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(old, indent=2) + "\n")


def run_suite(names: list[str], quick: bool, results: Path) -> list[ModuleRun]:
    """Run each module in turn; their JSON files end up in ``results`` (moved there if it is not theirs)."""
    runs = []
    for name in names:
        args = module_args(name, quick)
        same = results.resolve() == RESULTS.resolve()
        with contextlib.nullcontext() if same else diverted(RESULTS, results):
            runs.append(run_module(name, args))
        record_runs(results, runs)
    return runs


# ---------------------------------------------------------------- the summary


def load_json(path: Path) -> Any:
    """The JSON document at ``path`` (NaN allowed), or None if there is none or it does not parse."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def num(x: Any, fmt: str = ".3f", scale: float = 1.0) -> str:
    """A number for the table; a dash for missing or non-finite values."""
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return DASH
    return format(x * scale, fmt)


def pair(row: dict, rms_key: str, max_key: str, fmt: str = ".3f", scale: float = 1.0) -> str:
    """``RMS / max`` of one quantity."""
    a, b = num(row.get(rms_key), fmt, scale), num(row.get(max_key), fmt, scale)
    return DASH if a == b == DASH else f"{a} / {b}"


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def aiding_label(case: str) -> str:
    """The aiding (and condition) of a case: its name after the scenario, ``"transit, GNSS + HDT"``."""
    return case.split(", ", 1)[1] if ", " in case else case


def accuracy_rows(mru: dict | None, smoother: dict | None) -> list[list[str]]:
    """One row per scenario and aiding set: roll, pitch, heading [deg], heave [cm], position [m]."""
    items: list[tuple[str, dict, str]] = []
    for c in (mru or {}).get("cases", []):
        items.append((c["case"], {**c, **c.get("worst_over_seeds", {})}, "mru"))
    for name, c in (smoother or {}).get("cases", {}).items():
        items.append((name, c, "smoother"))
    if smoother and "outage" in smoother:
        items.append(("transit, GNSS + HDT, 60 s GNSS outage", smoother["outage"], "smoother"))
    for name, sp in (smoother or {}).get("spread", {}).items():
        seeds = ",".join(sp.get("seeds", {}))
        items.append((f"{name}, RMS over seeds {seeds}", sp["rms_over_seeds"], "smoother"))
    rows = []
    for case, r, src in sorted(items, key=lambda x: x[0].split(", ")[0]):
        rows.append([r.get("scenario", case.split(", ")[0]), aiding_label(case),
                     pair(r, "roll_rms", "roll_max"), pair(r, "pitch_rms", "pitch_max"),
                     pair(r, "heading_rms", "heading_max"), pair(r, "heave_rms_m", "heave_max_m", ".1f", 100.0),
                     pair(r, "horizontal_rms_m", "horizontal_max_m", ".2f"), src])
    return rows


def accuracy_section(mru: dict | None, smoother: dict | None) -> list[str]:
    rows = accuracy_rows(mru, smoother)
    if not rows:
        return []
    notes = []
    for name, doc in (("mru", mru), ("smoother", smoother)):
        if doc:
            a = doc.get("args", {})
            seeds = f", worst of {a['seeds']} seeds" if a.get("seeds", 1) > 1 else f", seed {a.get('seed', 1)}"
            notes.append(f"`{name}`: {num(a.get('duration'), '.0f')} s per case, scored after "
                         f"{num(a.get('settle'), '.0f')} s{seeds}")
    head = ["scenario", "aiding", "roll deg", "pitch deg", "heading deg", "heave cm", "position m", "from"]
    return (["## Accuracy per scenario and aiding (RMS / max)", "",
             "Errors of the 200 Hz output against the simulator's truth; heave where the heave filter has "
             "settled; position at the IMU point. " + "; ".join(notes) + ".", ""] + table(head, rows) + [""])


def heave_section(heave: dict | None) -> list[str]:
    """Per seaway and mode, worst over seeds: real-time and delayed heave error at the IMU and the point."""
    if not heave or not heave.get("cases"):
        return []
    worst: dict[tuple[str, str], dict] = {}
    for c in heave["cases"]:
        w = worst.setdefault((c["case"], c["mode"]), dict(c))
        for k, v in c.items():
            if k.endswith("_m") and isinstance(v, (int, float)) and math.isfinite(v) and v > w.get(k, -1.0):
                w[k] = v
    rows = [[case, mode, num(w.get("heave_rms_m"), ".1f", 100.0), pair(w, "rt_err_m", "rt_err_max_m", ".2f", 100.0),
             pair(w, "delayed_err_m", "delayed_err_max_m", ".2f", 100.0), num(w.get("rt_point_err_m"), ".2f", 100.0),
             num(w.get("delayed_point_err_m"), ".2f", 100.0)] for (case, mode), w in worst.items()]
    a = heave.get("args", {})
    head = ["seaway", "mode", "heave RMS cm", "real-time cm", "delayed cm", "real-time @20 m", "delayed @20 m"]
    return (["## Heave (errors RMS / max, cm; at 20 m RMS)", "",
             f"MEMS, no GNSS, {num(a.get('duration'), '.0f')} s, scored after {num(a.get('settle'), '.0f')} s, "
             f"worst of {a.get('seeds', 1)} seed(s); `manual` = heave period 18 s, `auto` = `[heave] auto`.", ""]
            + table(head, rows) + [""])


def smoother_perf(smoother: dict | None) -> list[list[str]]:
    if not smoother:
        return []
    rows = []
    for name, c in smoother.get("cases", {}).items():
        rows.append([f"smoother update, {name}", f"median {num(c.get('update_ms_median'), '.2f')} ms, p99 "
                     f"{num(c.get('update_ms_p99'), '.2f')} ms, max {num(c.get('update_ms_max'), '.1f')} ms"
                     + (f" ({num(c['states'] / c['updates'], '.1f')} states an update)" if c.get("updates") else "")
                     + "; "
                     f"processor {num(c.get('processor_realtime_factor'), '.0f')}x real time", "smoother"])
    rp = smoother.get("replay", {})
    if rp:
        cli = (f"; `seapath replay` command {num(rp.get('cli_realtime_factor'), '.0f')}x "
               f"({num(rp.get('cli_wall_s'), '.1f')} s, process start included)" if "cli_wall_s" in rp else "")
        rows.append(["replay real-time factor", f"{num(rp.get('replay_realtime_factor'), '.0f')}x for "
                     f"{num(rp.get('duration_s'), '.0f')} s at 200 Hz, smoother and heave "
                     f"({num(rp.get('wall_s'), '.1f')} s){cli}", "smoother"])
    return rows


def mru_perf(mru: dict | None) -> list[list[str]]:
    if not mru or "core_cost" not in mru:
        return []
    c = mru["core_cost"]
    full = mru.get("processor_us_per_sample")
    return [["MRU core per sample", f"{num(c.get('us_per_sample'), '.1f')} µs "
             f"({num(c.get('realtime_factor_at_200hz'), '.0f')}x real time at 200 Hz); whole processor "
             f"{num(full, '.1f')} µs", "mru"]]


def find_percentiles(doc: Any, path: str = "") -> Iterator[tuple[str, dict]]:
    """Every dict in ``doc`` that holds a median (or p50) and a p99: (its path, the dict)."""
    if isinstance(doc, dict):
        keys = {k.split("_")[0] for k in doc}
        if keys & {"p50", "median"} and "p99" in keys:
            yield path or "latency", doc
            return
        for k, v in doc.items():
            yield from find_percentiles(v, f"{path}.{k}" if path else k)


def percentile_text(d: dict) -> str:
    def get(prefixes: tuple[str, ...]) -> Any:
        return next((v for k, v in d.items() if k.split("_")[0] in prefixes), None)
    unit = " ms" if any(k.endswith("_ms") for k in d) else ""
    return (f"p50 {num(get(('p50', 'median')), '.1f')}{unit}, p99 {num(get(('p99',)), '.1f')}{unit}, "
            f"max {num(get(('max',)), '.1f')}{unit}")


def service_latency(d: dict) -> list[list[str]]:
    """benchmarks/latency.py's figures: sample arrival to telegram written, and the output gaps."""
    if "latency_ms_p50" not in d:
        return [[f"service latency, {label}", percentile_text(v), "latency"] for label, v in find_percentiles(d)]
    lat = (f"p50 {num(d['latency_ms_p50'], '.2f')} ms, p99 {num(d['latency_ms_p99'], '.2f')} ms, "
           f"max {num(d['latency_ms_max'], '.1f')} ms over {d.get('samples', '?')} steps "
           f"({d.get('duration_s', '?')} s, {d.get('scenario', '')}; smoother and zenoh active")
    rt = d.get("realtime")
    if rt:
        lat += (f"; SCHED_FIFO {rt['priority']} on CPU {rt['cpu']}" if rt.get("threads") and rt["priority"]
                else "; normal scheduling")
    lat += ")"
    fs = d.get("from_send")
    if fs:
        lat += (f"; from the sensors' send (adds delivery and the reader's wake-up): p50 "
                f"{num(fs['latency_ms_p50'], '.2f')} ms, p99 {num(fs['latency_ms_p99'], '.2f')} ms")
    gaps = (f"max {num(d['gap_ms_max'], '.1f')} ms, {d.get('gaps_over_20ms', '?')} over 20 ms; the IMU input's own "
            f"gaps: max {num(d.get('input_gap_ms_max'), '.1f')} ms, {d.get('input_gaps_over_20ms', '?')} over 20 ms")
    og = d.get("output_gaps")
    if og:
        gaps += (f"; {og['made_by_sender']} of the output gaps while the sensors' stand-in itself sent no frame "
                 f"for over 20 ms (its largest gap {num(og['sender_gap_ms_max'], '.1f')} ms)")
        if "machine_stalled" in og:
            ms = d.get("machine_stalls", {})
            worst = max((c["max_ms"] for c in ms.get("per_cpu", [])), default=float("nan"))
            gaps += (f", {og['machine_stalled']} inside a stall of the machine itself (a SCHED_FIFO 99 probe per "
                     f"CPU: {sum(c['stalls'] for c in ms.get('per_cpu', []))} stalls over 2 ms, the longest "
                     f"{num(worst, '.1f')} ms)")
        gaps += f", the daemon's own: {og['daemon_own']}"
    return [["service latency, IMU sample arrival to telegram written", lat, "latency"],
            ["output gaps at 200 Hz", gaps, "latency"]]


def latency_perf(zenoh: dict | None, latency: dict | None) -> list[list[str]]:
    rows = service_latency(latency) if latency else []
    if zenoh and "latency_ms" in zenoh:
        z, r = zenoh["latency_ms"], zenoh.get("rate_hz", {})
        rows.append(["zenoh, sample time to subscriber", f"{percentile_text({f'{k}_ms': v for k, v in z.items()})}; "
                     f"attitude {num(r.get('attitude'), '.0f')} Hz, liveliness loss "
                     f"{num(zenoh.get('liveliness_loss_s'), '.3f', 1.0)} s", "zenoh_rates"])
    return rows


def soak_perf(soak: dict | None) -> list[list[str]]:
    """The memory and timing figures of the soak run: its numeric entries whose names say so."""
    words = ("rss", "mem", "growth", "leak", "latency", "drift", "duration", "hours")
    flat = dict(flatten(soak or {}))
    picked = [(k, v) for k, v in flat.items() if any(w in k.lower() for w in words)][:10]
    return [[f"soak, {k}", num(v, ".3g"), "soak"] for k, v in picked]


def flatten(doc: Any, path: str = "") -> Iterator[tuple[str, float]]:
    """The numeric leaves of ``doc`` with dotted paths."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from flatten(v, f"{path}.{k}" if path else str(k))
    elif isinstance(doc, (int, float)) and not isinstance(doc, bool):
        yield path, float(doc)


def fuzz_perf(fuzz: dict | None) -> list[list[str]]:
    if not fuzz or not fuzz.get("seconds"):
        return []
    return [["decoder fuzz", f"{fuzz.get('count', 0):,} inputs in {num(fuzz['seconds'], '.1f')} s "
             f"({num(fuzz.get('count', 0) / fuzz['seconds'] / 1e3, '.0f')} k/s), no exception escaped",
             "fuzz_decoders"]]


def memory_perf(runs: dict | None) -> list[list[str]]:
    return [[f"peak memory, `benchmarks.{n}`", f"{num(r.get('max_rss_mib'), '.0f')} MiB RSS", "runs"]
            for n, r in (runs or {}).items()]


def performance_section(docs: dict[str, Any]) -> list[str]:
    rows = (mru_perf(docs["mru"]) + smoother_perf(docs["smoother"]) + latency_perf(docs["zenoh"], docs["latency"])
            + fuzz_perf(docs["fuzz_decoders"]) + soak_perf(docs["soak"]) + memory_perf(docs["runs"]))
    return ["## Performance", ""] + table(["what", "figure", "from"], rows) + [""] if rows else []


def runs_section(runs: dict | None) -> list[str]:
    if not runs:
        return []
    rows = [["`" + " ".join([f"python -m benchmarks.{n}", *r.get("args", [])]) + "`",
             "ok" if r.get("returncode") == 0 else f"**FAILED** (exit {r.get('returncode')})",
             num(r.get("wall_s"), ".0f"), num(r.get("max_rss_mib"), ".0f"),
             time.strftime("%Y-%m-%d %H:%M", time.gmtime(r.get("finished_unix", 0)))]
            for n, r in runs.items()]
    return (["## Runs", ""] + table(["command", "status", "wall s", "peak RSS MiB", "finished (UTC)"], rows) + [""])


JSON_FILES = {"mru": "mru.json", "smoother": "smoother.json", "heave": "heave.json", "zenoh": "zenoh.json",
              "fuzz_decoders": "fuzz_decoders.json", "latency": "latency.json", "soak": "soak.json",
              "runs": RUNS_FILE}


def build_summary(results: Path, title: str = "Benchmark summary") -> str:
    """The Markdown summary of the JSON files in ``results`` (any may be missing)."""
    docs = {k: load_json(results / f) for k, f in JSON_FILES.items()}
    failed = [n for n, r in (docs["runs"] or {}).items() if r.get("returncode") != 0]
    lines = [f"# {title}", "", f"Built by `python -m benchmarks` from `{results.name}/*.json`; "
             f"Python {platform.python_version()}, {os.cpu_count()} CPUs.", ""]
    if failed:
        lines += [f"**Failed:** {', '.join(failed)} (see the runs table; their figures may be stale or missing).", ""]
    lines += accuracy_section(docs["mru"], docs["smoother"]) + heave_section(docs["heave"])
    lines += performance_section(docs) + runs_section(docs["runs"])
    return "\n".join(lines).rstrip() + "\n"


def write_summary(results: Path, title: str = "Benchmark summary") -> str:
    text = build_summary(results, title)
    results.mkdir(parents=True, exist_ok=True)
    (results / "SUMMARY.md").write_text(text)
    return text


README = HERE.parent / "README.md"
README_MARKERS = ("<!-- SUMMARY -->", "<!-- /SUMMARY -->")


def update_readme(summary: str, readme: Path = README) -> bool:
    """Put ``summary`` between the README's SUMMARY markers (headings two levels down); False without them."""
    if not readme.exists():
        return False
    text = readme.read_text(encoding="utf-8")
    start, end = README_MARKERS
    if start not in text or end not in text:
        return False
    body = [ln for ln in summary.splitlines() if not ln.startswith("# ")]
    body = [("##" + ln) if ln.startswith("## ") else ln for ln in body]
    block = (f"{start}\n### Summary (`benchmarks/results/SUMMARY.md`, as produced by `python -m benchmarks`)\n"
             + "\n".join(body).rstrip() + f"\n\n{end}")
    head, rest = text.split(start, 1)
    readme.write_text(head + block + rest.split(end, 1)[1], encoding="utf-8")
    return True


def parse_only(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in MODULES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of {','.join(MODULES)}, found {text!r}")
    return names


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short durations (smoke run); results in results/quick/")
    ap.add_argument("--only", type=parse_only, help=f"comma-separated subset of {','.join(MODULES)}")
    ap.add_argument("--summary-only", action="store_true", help="rebuild SUMMARY.md from the JSON files only")
    ap.add_argument("--results", type=Path, help="directory of the JSON files, runs.json and SUMMARY.md (default "
                    "benchmarks/results, benchmarks/results/quick with --quick); the modules' files in "
                    "benchmarks/results are restored after each run when it is another")
    a = ap.parse_args(argv)
    results = a.results or (RESULTS / "quick" if a.quick else RESULTS)
    runs: list[ModuleRun] = []
    if not a.summary_only:
        names = available(a.only or list(MODULES))
        missing = sorted(set(a.only or ()) - set(names))
        if missing:
            print(f"not found, skipped: {', '.join(f'benchmarks/{n}.py' for n in missing)}", file=sys.stderr)
        runs = run_suite(names, a.quick, results)
    title = "Benchmark summary (quick smoke run, not the reference figures)" if a.quick else "Benchmark summary"
    summary = write_summary(results, title)
    print(summary)
    print(f"wrote {results / 'SUMMARY.md'}")
    if not a.quick and a.results is None and update_readme(summary):
        print(f"updated the summary in {README}")
    failed = [r.name for r in runs if r.returncode != 0]
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
