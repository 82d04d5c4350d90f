"""Fault benchmark: each fault of the adversarial test, injected, with its outcome (issue: faults and abuse).

Every case runs the real command or the real daemon (``seapath run`` as a subprocess,
inputs and outputs on 127.0.0.1 only) and records what an integrator would look at:
the exit status, how long it took, the telegram rate and the worst gap while the
fault lasted, what was lost, and whether it passed.

* ``imu_gap``: a transit with 1.5 s of IMU samples deleted, replayed (the smoother
  looped forever on it): it must finish, exit 0, with the smoother restarted once.
* ``flood_imu_sync`` / ``flood_imu_frames`` / ``flood_gnss_nmea``: 5,000 junk datagrams
  a second for 8 s on the IMU port (each with twenty sync pairs; or frames of the right
  length with bad CRCs) or on the GNSS port (NMEA with bad checksums), from another
  process: >= 99 % of the configured 50 Hz of ``$PSXN,20`` and no gap over 50 ms of the
  daemon's own while it lasts (the worst gap as received and the sensors' stand-in's own
  worst gap beside it: all of them share two cores here, see :func:`own_gap`), every
  good IMU frame accepted. ``flood_imu_sync_vessel``: the same with
  the ``[scheduling]`` of ``config/examples/vessel.toml`` (the 200 Hz loop and the IMU
  reader SCHED_FIFO 20 on CPU 1), as the unit is installed on a ship.
* ``absurd_*``: replay files with one finite but impossible value (an increment of
  1e300, t = 1e300, height, velocity, sigma, latitude 90), an output path that is a
  directory, a calibration file that is a directory: exit 2 naming the file (and line),
  no traceback.
* ``bad_file_*``: an empty IMU file, one of comments only (exit 2); CR-only line ends
  and a UTF-8 BOM (exit 0, the same solution as the plain file).
* ``kill_9``: the daemon killed with SIGKILL: nothing it started still runs 10 s later.
* ``check_config_*``: what ``run`` refuses, ``check-config`` refuses too (exit 2 both).
* ``all_absent``: a daemon whose inputs never send: the invalid forms at >= 99 % of 50 Hz.
* ``replay_identical``: 20 s live with the default settings, then ``replay --recording``:
  the same solution file byte for byte.

    python -m benchmarks.faults [--only flood_imu_sync,kill_9]

Prints a table and writes ``benchmarks/results/faults.json``. About 3 minutes on 2 cores.
"""
from __future__ import annotations

import argparse
import bisect
import json
import os
import platform
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
LEVER = "-10,2,-15"
OUT_HZ = 50.0


def seapath(*args: Any, timeout: float = 600.0) -> tuple[int, str, float]:
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "seapath", *map(str, args)], capture_output=True, text=True,
                       timeout=timeout, stdin=subprocess.DEVNULL)
    return r.returncode, r.stderr, time.monotonic() - t0


class Sink:
    """UDP telegrams with their arrival times."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.port = self.sock.getsockname()[1]
        self.got: list[tuple[float, bytes]] = []
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65535)
            except socket.timeout:
                continue
            t = time.monotonic()
            self.got += [(t, ln) for ln in data.split(b"\r\n") if ln]

    def psxn20(self, t0: float, t1: float) -> list[float]:
        return [t for t, ln in self.got if ln.startswith(b"$PSXN,20,") and t0 <= t <= t1]

    def close(self) -> None:
        self._stop.set()
        self._th.join(2)
        self.sock.close()


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveDaemon:
    """``seapath run`` with a UDP IMU and a UDP GNSS input, ``$PSXN,20/23`` at 50 Hz to a sink."""

    def __init__(self, tmp: Path, zenoh: bool = False, realtime: bool = False) -> None:
        self.tmp, self.sink = tmp, Sink()
        # realtime: the [scheduling] of config/examples/vessel.toml (SCHED_FIFO 20, CPU 1)
        sched = "[scheduling]\nrealtime_priority = 20\nrealtime_cpu = 1\n" if realtime else ""
        self.imu_port, self.gnss_port = free_port(), free_port()
        cfg = tmp / "seapath.toml"
        cfg.write_text(f"""
[[input]]
name = "imu"
kind = "udp"
role = "imu"
address = "127.0.0.1"
port = {self.imu_port}

[[input]]
name = "gnss"
kind = "udp"
role = "gnss"
address = "127.0.0.1"
port = {self.gnss_port}

[[output]]
kind = "udp"
address = "127.0.0.1"
port = {self.sink.port}
telegrams = ["PSXN20", "PSXN23"]
rate_hz = {OUT_HZ}

[vessel]
lever_arm_imu_to_antenna_m = [-10.0, 2.0, -15.0]
initial_latitude_deg = 63.4

[mru]
level_time_s = 1.0

[log]
directory = "{tmp / 'logs'}"
status_interval_s = 3600

[zenoh]
enabled = {'true' if zenoh else 'false'}

{sched}""")
        self.err_path = tmp / "stderr.txt"
        self._err = open(self.err_path, "w")
        self.proc = subprocess.Popen([sys.executable, "-m", "seapath", "run", "--config", str(cfg)],
                                     stdout=subprocess.DEVNULL, stderr=self._err, stdin=subprocess.DEVNULL,
                                     start_new_session=True)
        t0 = time.monotonic()
        while "effective configuration" not in self.err_path.read_text(errors="replace"):
            if self.proc.poll() is not None or time.monotonic() - t0 > 60:
                raise RuntimeError("seapath run did not start:\n" + self.err_path.read_text())
            time.sleep(0.05)
        time.sleep(0.3)
        self.emitter = None

    def emit(self) -> None:
        from seapath.service.sources import SimulatorEmitter
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sent: list[float] = []          # when each IMU frame left: the stand-in's own gaps

        def imu(b: bytes) -> None:
            self.sent.append(time.monotonic())
            tx.sendto(b, ("127.0.0.1", self.imu_port))
        self.emitter = SimulatorEmitter(imu, lambda b: tx.sendto(b, ("127.0.0.1", self.gnss_port)))
        self.emitter.start()

    def stop(self) -> str:
        if self.emitter is not None:
            self.emitter.stop()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        self._err.close()
        self.sink.close()
        return self.err_path.read_text(errors="replace")

    def group(self) -> list[int]:
        pids = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                f = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(f[2]) == self.proc.pid and f[0] != "Z":
                pids.append(int(stat.parent.name))
        return pids


FLOOD = r"""
import random, socket, sys, time
port, rate, seconds, kind = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
rnd, s = random.Random(7), socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
t0, n = time.monotonic(), 0
while time.monotonic() - t0 < seconds:
    while n < (time.monotonic() - t0) * rate and time.monotonic() - t0 < seconds:
        if kind == "sync":
            d = (b"\xa5\x5a" + rnd.randbytes(60)) * 20
        elif kind == "frames":
            d = b"\xa5\x5a\x28" + rnd.randbytes(42)
        else:
            d = b"$GPGGA," + bytes(rnd.randrange(32, 127) for _ in range(60)) + b"*00\r\n"
        s.sendto(d, ("127.0.0.1", port))
        n += 1
    time.sleep(0.002)
print(n)
"""


def rate_and_gap(times: list[float], t0: float, t1: float) -> tuple[float, float]:
    gaps = [b - a for a, b in zip(times, times[1:])]
    return len(times) / (t1 - t0), (max(gaps) if gaps else t1 - t0)


def own_gap(times: list[float], sent: list[float]) -> float:
    """The worst output gap the daemon made itself [s]: each gap less the excess over its
    usual spacing of the longest time within it (from the last IMU frame sent before it
    began) in which the sensors' stand-in sent nothing. Sender, receiver and junk share this
    machine's two cores with the daemon; on a ship the sensors are other machines, and a
    frame not sent cannot be answered."""
    worst, sent = 0.0, sorted(sent)
    spacing = float(np.median(np.diff(sent))) if len(sent) > 1 else 0.0     # 5 ms at 200 Hz
    for a, b in zip(times, times[1:]):
        lo = max(bisect.bisect_right(sent, a) - 1, 0)
        seg = sent[lo:bisect.bisect_left(sent, b)] + [b]
        idle = max((y - x for x, y in zip(seg, seg[1:])), default=0.0)
        worst = max(worst, (b - a) - max(idle - spacing, 0.0))
    return worst


def flood(kind: str, target: str, tmp: Path, seconds: float = 8.0, rate: float = 5000.0,
          realtime: bool = False) -> dict:
    d = LiveDaemon(tmp, realtime=realtime)
    d.emit()
    time.sleep(6.0)
    port = d.imu_port if target == "imu" else d.gnss_port
    f0, t0 = d.emitter.frames, time.monotonic()
    # the hostile sender stands for another machine on the ship's network; here it shares the
    # daemon's two cores, at nice 10 (not SCHED_IDLE as benchmarks.latency's stand-ins: beside
    # other load it would send nothing); the junk rate it reached is in the row
    r = subprocess.run([sys.executable, "-c", FLOOD, str(port), str(rate), str(seconds), kind],
                       capture_output=True, text=True, timeout=120, preexec_fn=lambda: os.nice(10))
    t1, f1 = time.monotonic(), d.emitter.frames
    time.sleep(1.0)
    err = d.stop()
    out = d.sink.psxn20(t0 + 0.3, t1)
    hz, gap = rate_and_gap(out, t0 + 0.3, t1)
    own = own_gap(out, d.sent)
    sent_gaps = np.diff([t for t in d.sent if t0 + 0.3 <= t <= t1])
    health = [ln for ln in err.splitlines() if " health: " in ln][-1]
    inputs = eval(health.split(" health: ", 1)[1], {"nan": float("nan"), "inf": float("inf")})["inputs"]
    imu = inputs["imu"]
    accepted, sent = imu["frames"]["accepted"], d.emitter.frames
    junk = int(r.stdout or 0)
    ok = hz >= 0.99 * OUT_HZ and own <= 0.050 and accepted >= sent - 5 and d.proc.returncode == 0
    sched = ", vessel scheduling" if realtime else ""
    return {"fault": f"{junk / seconds:.0f} junk datagrams/s ({kind}) on the {target} port for {seconds:.0f} s{sched}",
            "exit": d.proc.returncode, "rate_hz": round(hz, 2), "worst_gap_ms": round(gap * 1e3, 1),
            "sender_worst_gap_ms": round(float(sent_gaps.max()) * 1e3, 1) if sent_gaps.size else None,
            "daemon_own_worst_gap_ms": round(own * 1e3, 1),
            "good_frames_lost": sent - accepted, "frames_during": f1 - f0,
            "rejected_by_reader": inputs[target].get("rejected_datagrams", 0), "passed": ok}


def kill_9(tmp: Path) -> dict:
    d = LiveDaemon(tmp)
    d.emit()
    time.sleep(5.0)
    before = len(d.group())
    os.kill(d.proc.pid, signal.SIGKILL)
    d.proc.wait(10)
    t0 = time.monotonic()
    while d.group() and time.monotonic() - t0 < 10.0:
        time.sleep(0.05)
    left = d.group()
    gone = time.monotonic() - t0
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    d.stop()
    return {"fault": "kill -9 of seapath run (smoother process, resource tracker running)", "exit": -9,
            "processes_before": before, "left_after_10s": len(left),
            "recover_s": round(gone, 2) if not left else None, "passed": not left}


def replay_identical(tmp: Path) -> dict:
    """The default settings (the loop never waits for the smoother process): the recording
    replays to the live solution file byte for byte (3,002 of 8,021 rows matched before)."""
    d = LiveDaemon(tmp)
    d.emit()
    time.sleep(20.0)
    d.stop()
    logs = tmp / "logs"
    live = next(logs.glob("solution-*Z.csv"))
    rec = next(logs.glob("recording-*"))
    code, err, wall = seapath("replay", "--recording", rec, "--solution", tmp / "replayed.csv")
    a = live.read_text().splitlines()
    b = (tmp / "replayed.csv").read_text().splitlines() if code == 0 else []
    same = sum(x == y for x, y in zip(a, b))
    late = [ln for ln in d.err_path.read_text().splitlines() if "late_results" in ln]
    n_late = late[-1].split("'late_results': ")[1].split(",")[0] if late else "?"
    return {"fault": "default settings: the smoother's answers land where the machine puts them",
            "exit": code, "rows_live": len(a) - 1, "rows_identical": same - 1 if same else 0,
            "late_answers_live": n_late, "wall_s": round(wall, 1),
            "passed": code == 0 and live.read_bytes() == (tmp / "replayed.csv").read_bytes()}


def all_absent(tmp: Path) -> dict:
    d = LiveDaemon(tmp)
    t0 = time.monotonic()
    time.sleep(5.0)
    t1 = time.monotonic()
    d.stop()
    times = d.sink.psxn20(t0 + 0.5, t1)
    hz, gap = rate_and_gap(times, t0 + 0.5, t1)
    invalid = all(ln.startswith(b"$PSXN,20,2,2,2,2") for _, ln in d.sink.got if ln.startswith(b"$PSXN,20"))
    return {"fault": "no input ever sends", "exit": d.proc.returncode, "rate_hz": round(hz, 2),
            "worst_gap_ms": round(gap * 1e3, 1), "all_invalid": invalid,
            "passed": hz >= 0.99 * OUT_HZ and invalid and gap <= 0.050}


def _dataset(tmp: Path, seconds: float = 40.0) -> Path:
    out = tmp / "transit"
    if not (out / "imu.txt").exists():
        code, err, _ = seapath("simulate", "--scenario", "transit", "--duration", seconds, "--out", out)
        assert code == 0, err
    return out


def _mutate(src: Path, dst: Path, fn: Callable[[list[str]], list[str]]) -> Path:
    lines = src.read_text().splitlines()
    dst.write_text("\n".join(fn(lines)) + "\n")
    return dst


def _set(col: int, value: str, rows: slice = slice(1, None)) -> Callable[[list[str]], list[str]]:
    def fn(lines: list[str]) -> list[str]:
        out = list(lines)
        for i in range(len(out))[rows]:
            f = out[i].split()
            f[col] = value
            out[i] = " ".join(f)
        return out
    return fn


def replay_case(name: str, tmp: Path, fault: str, files: dict[str, Path], expect: int, words: str = "",
                extra: tuple = ()) -> dict:
    args = ["replay", "--imu", files["imu"], "--solution", files.get("solution", tmp / f"{name}.csv"),
            "--lever-arm-antenna", LEVER, "--no-progress", *extra]
    for flag in ("gnss", "gnss_vel", "nmea"):
        if flag in files:
            args += [f"--{flag.replace('_', '-')}", files[flag]]
    code, err, wall = seapath(*args)
    ok = code == expect and "Traceback" not in err and words in err
    last = [ln for ln in err.splitlines() if ln.strip()][-1:] or [""]
    return {"fault": fault, "exit": code, "wall_s": round(wall, 1), "message": last[0][-160:], "passed": ok}


def replay_cases(tmp: Path) -> dict[str, Callable[[], dict]]:
    ds = _dataset(tmp)
    imu, gnss, vel, nmea = ds / "imu.txt", ds / "gnss.txt", ds / "gnss_vel.txt", ds / "nmea.txt"
    m = tmp / "mutated"
    m.mkdir(exist_ok=True)

    def gap() -> dict:
        cut = _mutate(imu, m / "imu_gap.txt", lambda ls: [ln for ln in ls if ln.startswith("#")
                                                         or not 25.0 < float(ln.split()[0]) <= 26.5])
        r = replay_case("imu_gap", tmp, "1.5 s of IMU samples missing (25.0-26.5 s), replay with NMEA",
                        {"imu": cut, "nmea": nmea}, 0)
        return r

    def absurd(name: str, what: str, src: Path, key: str, fn: Callable, words: str) -> Callable[[], dict]:
        def run() -> dict:
            files = {"imu": imu, "gnss": gnss, "gnss_vel": vel}
            files[key] = _mutate(src, m / f"{name}.txt", fn)
            return replay_case(name, tmp, what, files, 2, words)
        return run

    def bad_file(name: str, what: str, raw: bytes, expect: int, words: str) -> Callable[[], dict]:
        def run() -> dict:
            p = m / f"{name}.txt"
            p.write_bytes(raw)
            r = replay_case(name, tmp, what, {"imu": p, "nmea": nmea}, expect, words)
            if expect == 0:
                code, err, _ = seapath("replay", "--imu", imu, "--nmea", nmea, "--solution", tmp / "plain.csv",
                                       "--lever-arm-antenna", LEVER, "--no-progress")
                same = (tmp / f"{name}.csv").read_bytes() == (tmp / "plain.csv").read_bytes()
                r.update(same_solution_as_lf=same, passed=r["passed"] and same)
            return r
        return run

    text = imu.read_bytes()
    cases = {
        "imu_gap": gap,
        "absurd_dtheta": absurd("absurd_dtheta", "one IMU increment of 1e300 rad", imu, "imu",
                                _set(1, "1e300", slice(3000, 3001)), "absurd_dtheta.txt:3001:"),
        "absurd_imu_t": absurd("absurd_imu_t", "IMU t = 1e300 on the last line", imu, "imu",
                               _set(0, "1e300", slice(-1, None)), "expected a time within"),
        "absurd_height": absurd("absurd_height", "GNSS height 1e300 on every line", gnss, "gnss",
                                _set(3, "1e300"), "absurd_height.txt:2:"),
        "absurd_velocity": absurd("absurd_velocity", "GNSS velocity 1e300 on every line", vel, "gnss_vel",
                                  _set(1, "1e300"), "absurd_velocity.txt:2:"),
        "absurd_sigma": absurd("absurd_sigma", "GNSS sigma 1e-300 on every line", gnss, "gnss",
                               _set(4, "1e-300"), "expected a sigma in"),
        "absurd_pole": absurd("absurd_pole", "GNSS latitude exactly 90 deg", gnss, "gnss",
                              _set(1, "90.0"), "expected a value in [-89.9"),
        "absurd_solution_dir": lambda: replay_case("absurd_solution_dir", tmp, "--solution names a directory",
                                                   {"imu": imu, "nmea": nmea, "solution": m}, 2, "is a directory"),
        "absurd_calibration_dir": lambda: _calibration_dir(tmp, imu),
        "bad_file_empty": bad_file("bad_file_empty", "an empty IMU file", b"", 2, "no data lines (an empty file)"),
        "bad_file_comments": bad_file("bad_file_comments", "an IMU file of comments only", b"# t ...\n# x\n", 2,
                                      "no data lines (only comments)"),
        "bad_file_cr": bad_file("bad_file_cr", "an IMU file with CR-only line ends", text.replace(b"\n", b"\r"),
                                0, ""),
        "bad_file_bom": bad_file("bad_file_bom", "an IMU file with a UTF-8 BOM", b"\xef\xbb\xbf" + text, 0, ""),
    }
    return cases


def _calibration_dir(tmp: Path, imu: Path) -> dict:
    cfg = tmp / "caldir.toml"
    cfg.write_text(f'[imu]\ncalibration_file = "{tmp}"\n')
    code, err, wall = seapath("replay", "--config", cfg, "--imu", imu, "--solution", tmp / "cal.csv", "--no-progress")
    ok = code == 2 and "Traceback" not in err and "cannot read the calibration file" in err
    return {"fault": "[imu] calibration_file names a directory", "exit": code, "wall_s": round(wall, 1),
            "message": err.strip().splitlines()[-1][-160:], "passed": ok}


def check_config_cases(tmp: Path) -> dict[str, Callable[[], dict]]:
    def case(name: str, toml: str, words: str) -> Callable[[], dict]:
        def run() -> dict:
            p = tmp / f"{name}.toml"
            p.write_text(toml + f'[log]\ndirectory = "{tmp / "logs"}"\n')
            c1, e1, _ = seapath("check-config", p)
            c2, e2, _ = seapath("run", "--config", p, "--duration", "1")
            ok = c1 == c2 == 2 and words in e1 and words in e2 and "Traceback" not in e1 + e2
            return {"fault": f"config: {toml.strip()!r}", "exit": [c1, c2], "message": e1.strip()[-160:],
                    "passed": ok}
        return run
    return {"check_config_vessel": case("vessel", '[vessel]\nname = "MV/Aurora"\n', "[vessel] name"),
            "check_config_prefix": case("prefix", '[zenoh]\nkey_prefix = "a/**"\n', "[zenoh] key_prefix"),
            "check_config_json5": case("json5", "[zenoh]\nconfig_json5 = '{mode: '\n", "[zenoh] config_json5")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="comma-separated case names")
    ap.add_argument("--json", type=Path, default=RESULTS / "faults.json")
    args = ap.parse_args(argv)
    rows: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)

        def live(name: str, fn: Callable[[Path], dict]) -> Callable[[], dict]:
            def run() -> dict:
                d = tmp / name
                d.mkdir()
                return fn(d)
            return run
        cases: dict[str, Callable[[], dict]] = {
            "flood_imu_sync": live("flood_imu_sync", lambda d: flood("sync", "imu", d)),
            "flood_imu_frames": live("flood_imu_frames", lambda d: flood("frames", "imu", d)),
            "flood_gnss_nmea": live("flood_gnss_nmea", lambda d: flood("nmea", "gnss", d)),
            "flood_imu_sync_vessel": live("flood_imu_sync_vessel", lambda d: flood("sync", "imu", d, realtime=True)),
            "kill_9": live("kill_9", kill_9),
            "all_absent": live("all_absent", all_absent),
            "replay_identical": live("replay_identical", replay_identical),
        }
        wanted = set(filter(None, args.only.split(",")))
        if not wanted or wanted - set(cases):
            cases.update(replay_cases(tmp))
            cases.update(check_config_cases(tmp))
        for name, fn in cases.items():
            if wanted and name not in wanted:
                continue
            try:
                rows[name] = fn()
            except Exception as e:                   # noqa: BLE001  (a case that breaks is a failed case)
                rows[name] = {"fault": name, "error": f"{type(e).__name__}: {e}", "passed": False}
            r = rows[name]
            detail = ", ".join(f"{k} {v}" for k, v in r.items() if k not in ("fault", "passed", "message"))
            print(f"{'PASS' if r['passed'] else 'FAIL'}  {name:24} {r['fault'][:70]:70}  {detail}", flush=True)
    n_ok = sum(r["passed"] for r in rows.values())
    print(f"{n_ok} of {len(rows)} passed")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"machine": platform.platform(), "cpus": os.cpu_count(), "cases": rows},
                                    indent=1, default=str) + "\n")
    return 0 if n_ok == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
