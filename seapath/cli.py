"""Command line: ``seapath run | simulate | replay | check-config | calibrate | console``.

Argument parsing only; the work is done by library classes. Errors on bad
files, flags or configuration print one line naming the file, line or key and
what was expected, and exit with status 2.
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
from multiprocessing import util
from pathlib import Path
from typing import Sequence

from seapath import config, logsetup
from seapath.calibration import calfile
from seapath.calibration import fit as calibrate
from seapath.errors import InputFormatError, SeapathError
from seapath.service.daemon import Daemon, check_runtime
from seapath.service.processor import AIDING
from seapath.service.recording import replay_recording
from seapath.service.replay import ReplayInputs, run_replay
from seapath.sim import dataset, scenarios
from seapath.tools.console import DEFAULT_CONNECT, Console
from seapath.tools.report import write_report

EXIT_USAGE = 2


def _triple(text: str) -> tuple[float, float, float]:
    try:
        parts = tuple(float(x) for x in text.split(","))
    except ValueError:
        parts = ()
    if len(parts) != 3 or not all(math.isfinite(x) for x in parts):
        raise argparse.ArgumentTypeError(f"expected three finite numbers X,Y,Z in metres, found {text!r}")
    return parts  # type: ignore[return-value]


def _aiding(text: str) -> set[str]:
    if text.strip() == "none":
        return set()
    items = {x.strip() for x in text.split(",") if x.strip()}
    bad = items - set(AIDING)
    if bad or not items:
        raise argparse.ArgumentTypeError(
            f"expected 'none' or a comma-separated list of {','.join(AIDING)}, found {text!r}")
    return items


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, found {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="seapath", description="Integrated GNSS/MRU navigation service for ships.")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run the navigation daemon (built-in simulator without a config)")
    r.add_argument("--config", help="TOML configuration file")
    r.add_argument("--duration", type=_positive, help="stop after this many seconds of sensor time")

    s = sub.add_parser("simulate", help="write a simulated dataset in the replay formats plus truth.csv")
    s.add_argument("--scenario", required=True, help="scenario name (see 'seapath simulate --list')")
    s.add_argument("--duration", type=_positive, required=True, help="seconds")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--seed", type=int, default=1)

    rp = sub.add_parser("replay", help="process recorded files as fast as possible")
    rp.add_argument("--recording", help="raw recording directory of seapath run (logs/recording-...); "
                    "replaces --imu/--nmea/--gnss")
    rp.add_argument("--imu", help="IMU increments file (required unless --recording)")
    rp.add_argument("--nmea", help="time-tagged NMEA log")
    rp.add_argument("--gnss", help="GNSS position file")
    rp.add_argument("--gnss-vel", help="GNSS velocity file")
    rp.add_argument("--lever-arm-antenna", type=_triple, help="IMU to GNSS antenna, body FRD, metres: X,Y,Z")
    rp.add_argument("--aiding", type=_aiding, help="gnss,heading,speedlog,magnetometer or none (default: all provided)")
    rp.add_argument("--config", help="TOML configuration file")
    rp.add_argument("--solution", required=True, help="output solution CSV")
    rp.add_argument("--no-progress", action="store_true", help="no progress bar")
    rp.add_argument("--one-process", action="store_true",
                    help="heave, motion and the CSV in this process (default: a second one for long inputs "
                         "on two or more cores; the same bytes)")

    c = sub.add_parser("check-config", help="validate a configuration file and print the effective values")
    c.add_argument("file")

    cal = sub.add_parser("calibrate", help="factory calibration (seed paper section 5): plan, fit, simulate")
    cs = cal.add_subparsers(dest="calibrate_command", required=True)
    cp = cs.add_parser("plan", help="print the rate/temperature schedule and why each step is needed")
    cp.add_argument("--out", help="also write the schedule file")
    cf = cs.add_parser("fit", help="fit a session directory; write the calibration file if it passes")
    cf.add_argument("--input", required=True, help="session directory (session.toml, imu.txt, schedule.txt)")
    cf.add_argument("--out", help="calibration file (default config/calibration-<serial>.toml)")
    cf.add_argument("--report", help="also write the JSON report (parameters, sigmas, residues per segment)")
    cf.add_argument("--base", help="swing sessions: calibration file to update (gyro, accel kept)")
    cf.add_argument("--force", action="store_true", help="write the calibration even if quality control fails")
    cm = cs.add_parser("simulate", help="write a simulated calibration session (raw MEMS sensor)")
    cm.add_argument("--out", required=True, help="session directory")
    cm.add_argument("--seed", type=int, default=1)
    cm.add_argument("--fault", help="break the session on purpose: scale-x, missing-temperature, swapped-axis, "
                                    "wrong-rate, faulty-gyro-y")
    cm.add_argument("--swing", action="store_true", help="a ship's swing (magnetometer) instead of a rate table")

    co = sub.add_parser("console", help="terminal client: live attitude, position, health of the units on zenoh")
    co.add_argument("--connect", action="append", help="zenoh endpoint, repeatable (default tcp/127.0.0.1:7448)")
    co.add_argument("--prefix", default="seapath", help="key prefix ([zenoh] key_prefix)")
    co.add_argument("--once", action="store_true", help="print one sample of each key per unit and exit")
    co.add_argument("--json", action="store_true", help="with --once: JSON")
    co.add_argument("--timeout", type=_positive, default=10.0, help="with --once: seconds to wait")
    co.add_argument("--threshold-deg", type=_positive, default=0.5, help="flag units of one vessel that disagree "
                    "by more (heave: 0.5 m)")

    rep = sub.add_parser("report", help="PNG plots and an HTML summary of a solution file (needs seapath[report])")
    rep.add_argument("solution", metavar="SOLUTION", help="solution CSV (its -delayed.csv beside it is used too)")
    rep.add_argument("--truth", help="truth.csv of a simulated dataset: errors against it")
    rep.add_argument("--out", required=True, help="output directory (PNG files and index.html)")
    return p


def _cmd_run(args: argparse.Namespace) -> int:
    cfg = config.load(args.config)
    daemon = Daemon(cfg, duration_s=args.duration)
    daemon.log_files = logsetup.install_from_config(cfg.log, level="DEBUG" if args.verbose else None)
    try:
        return daemon.run()
    finally:
        daemon.log_files.close()


def _cmd_simulate(args: argparse.Namespace) -> int:
    if args.scenario not in scenarios.SCENARIOS:
        raise SeapathError(f"unknown scenario {args.scenario!r}; expected one of {', '.join(scenarios.SCENARIOS)}")
    info = dataset.write_dataset(args.out, args.scenario, args.duration, seed=args.seed)
    for p in info.files.values():
        print(p)
    scn = scenarios.override(args.scenario, seed=args.seed)
    lever = ",".join(f"{x:g}" for x in scn.lever_imu_to_antenna_b)
    out = info.out_dir
    print(f"wrote {info.n_imu} IMU samples, {info.n_gnss} GNSS fixes, {info.n_nmea} NMEA sentences; replay with:\n"
          f"  seapath replay --imu {out / 'imu.txt'} --nmea {out / 'nmea.txt'} --lever-arm-antenna {lever} "
          f"--solution {out / 'solution.csv'}", file=sys.stderr)
    return 0


def _output_file(path: str, what: str = "--solution") -> None:
    """Refuse, before any work, an output path that cannot be written as a file."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise SeapathError(f"{what} {path}: is a directory; expected the name of a file to write")
    if not parent.is_dir():
        raise SeapathError(f"{what} {path}: the directory {parent} does not exist")
    existed = p.exists()
    try:
        with open(p, "ab"):             # what the writer will do (permissions, a read-only file system)
            pass
    except OSError as e:
        raise SeapathError(f"{what} {path}: cannot be written ({e.strerror})") from None
    if not existed:
        os.unlink(p)


def _cmd_replay_recording(args: argparse.Namespace) -> int:
    if args.imu or args.nmea or args.gnss or args.gnss_vel or args.lever_arm_antenna or args.aiding is not None:
        raise SeapathError("--recording replays the recorded inputs with the recorded configuration; "
                           "expected no --imu/--nmea/--gnss/--gnss-vel/--lever-arm-antenna/--aiding with it")
    rep = replay_recording(args.recording, args.solution, config.load(args.config) if args.config else None)
    err = sys.stderr
    err.write(f"replayed {rep.ticks} loop steps, {rep.samples} IMU samples in {rep.wall_s:.2f} s\n")
    for name, h in rep.health.items():
        err.write(f"{name}: {h}\n")
    for w in rep.warnings:
        err.write(f"warning: {w}\n")
    err.write(f"solution: {args.solution}\n")
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    _output_file(args.solution)
    if args.recording:
        return _cmd_replay_recording(args)
    if not args.imu:
        raise SeapathError("replay: expected --imu FILE (or --recording DIR)")
    cfg = config.load(args.config)
    rep = run_replay(ReplayInputs(args.imu, args.nmea, args.gnss, args.gnss_vel), args.solution, cfg,
                     aiding=args.aiding, lever_arm_antenna=args.lever_arm_antenna, progress=not args.no_progress,
                     pipeline=False if args.one_process else None)
    err = sys.stderr
    err.write(f"replayed {rep.samples} IMU samples, {rep.duration_s:.1f} s of data in {rep.wall_s:.2f} s "
              f"({rep.realtime_factor:.0f}x real time)\n")
    err.write(f"aiding used: {', '.join(rep.aiding_used) or 'none (inertial and gravity only)'}\n")
    for note in rep.aiding_notes:
        err.write(f"  note: {note}\n")
    if rep.nmea_counts:
        err.write("nmea: " + ", ".join(f"{k} {v}" for k, v in sorted(rep.nmea_counts.items())) + "\n")
    for w in rep.warnings:
        err.write(f"warning: {w}\n")
    aligned = f"{rep.alignment_time_s:.0f} s" if rep.alignment_time_s is not None else "not reached"
    err.write(f"alignment (NOMINAL): {aligned}; solution: {args.solution}\n")
    if rep.lever_arm_m is not None:
        given = rep.lever_arm_configured_m
        err.write("antenna lever arm (IMU to antenna, FRD): estimated " + ", ".join(f"{x:.2f}" for x in rep.lever_arm_m)
                  + f" m (1-sigma {rep.lever_arm_sigma_m:.2f} m); configured "
                  + (", ".join(f"{x:.2f}" for x in given) + " m" if any(given) else "none") + "\n")
    if rep.integrity[0]:
        err.write(f"integrity at the end: {rep.integrity[0]}" + (f" ({rep.integrity[1]})" if rep.integrity[1] else "")
                  + "\n")
    return 0


def _cmd_check_config(args: argparse.Namespace) -> int:
    cfg = config.load(args.file)
    check_runtime(cfg)
    cal = config.calibration_path(cfg)
    if cal is not None:
        calfile.load_calibration(cal)
    print(json.dumps(config.effective(cfg), indent=2, default=str))
    print(f"{args.file}: OK", file=sys.stderr)
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    return calibrate.run_command(args, sys.stdout, sys.stderr)


def _cmd_console(args: argparse.Namespace) -> int:
    con = Console(args.connect or DEFAULT_CONNECT, args.prefix, args.threshold_deg)
    return con.run(sys.stdout, once=args.once, as_json=args.json, timeout_s=args.timeout)


def _cmd_report(args: argparse.Namespace) -> int:
    rep = write_report(args.solution, args.out, truth=args.truth)
    for p in rep.images:
        print(p)
    print(rep.html)
    ttn = rep.summary["time_to_nominal_s"]
    print(f"{rep.summary['duration_s']:.1f} s of solution, NOMINAL after "
          f"{'never' if ttn is None else f'{ttn:.1f} s'}; open {rep.html}", file=sys.stderr)
    return 0


COMMANDS = {"run": _cmd_run, "simulate": _cmd_simulate, "replay": _cmd_replay, "check-config": _cmd_check_config,
            "calibrate": _cmd_calibrate, "console": _cmd_console, "report": _cmd_report}


def _join_negative_vectors(argv: list[str]) -> list[str]:
    """``--lever-arm-antenna -10,2,-15`` would read as an option to argparse: join it with '='."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        if argv[i] == "--lever-arm-antenna" and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(_join_negative_vectors(list(sys.argv[1:] if argv is None else argv)))
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        rc = COMMANDS[args.command](args)
    except (SeapathError, InputFormatError) as e:
        print(f"seapath {args.command}: error: {e}", file=sys.stderr)
        rc = EXIT_USAGE
    except KeyboardInterrupt:
        rc = 130
    if argv is None and args.command in ("run", "console"):
        _exit_without_finalisation(rc)
    return rc


def _exit_without_finalisation(rc: int) -> None:
    """End ``seapath run``/``console`` once everything is flushed and closed.

    eclipse-zenoh's runtime threads can abort the interpreter's finalisation ("FATAL:
    exception not rethrown", exit 134) after a run of more than about 20 s, although the
    session and the link thread were closed cleanly. The daemon has by then closed its
    recordings, solution file, outputs and the smoother process, so the process ends here.
    """
    util._exit_function()           # multiprocessing's own atexit: finalisers, children (releases semaphores)
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


if __name__ == "__main__":
    sys.exit(main())
