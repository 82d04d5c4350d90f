"""zenoh link and console: payloads and decimation by hand, then real zenoh sessions.

The end-to-end tests start ``seapath run`` (simulator, real time) as a separate
process listening on a free ``tcp/127.0.0.1`` port with multicast scouting off,
and connect to it from this process with an explicit endpoint: attitude rate
over a measured window, latency from sample time to subscriber, queries,
``seapath console --once --json``, and liveliness loss after ``kill -9``.
"""
from __future__ import annotations

import io
import json
import math
import os
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")

from seapath import config as config_mod  # noqa: E402
from seapath.errors import ConfigError  # noqa: E402
from seapath.outputs.zenoh_link import ZenohLink, base_key, decimate  # noqa: E402
from seapath.service.daemon import Daemon  # noqa: E402
from seapath.service.processor import SolutionBlock, Snapshot  # noqa: E402
from seapath.tools.console import UnitView, angle_diff_deg, disagreements, render, session_config  # noqa: E402

BASE = "seapath/test-vessel/mru1"
WINDOW_S = 4.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def block(t: np.ndarray) -> SolutionBlock:
    n = t.size
    z = np.zeros(n)
    return SolutionBlock(t=t, lat=z + 1.0, lon=z + 0.2, h=z + 5.0, vel_n=np.zeros((n, 3)), roll=z + math.radians(2.0),
                         pitch=z - math.radians(1.0), heading=z + math.radians(359.5), heave=z + 0.25,
                         heave_rate=z, rate_b=np.zeros((n, 3)), sigma_att=np.full((n, 3), math.radians(0.1)),
                         sigma_h=z + 0.7, quality=np.full(n, 2), status=["NOMINAL"] * n)


# ---- by hand ------------------------------------------------------------------------------------------

def test_decimate_every_sample_at_200hz_and_every_20th_at_10hz() -> None:
    t = np.arange(1, 201) / 200.0
    jitter = np.random.default_rng(1).uniform(-0.001, 0.001, t.size)    # +-0.2 sample
    idx, last = decimate(t[:100] + jitter[:100], 200.0, None, 0.005)
    assert idx.tolist() == list(range(100))
    idx2, _ = decimate(t[100:] + jitter[100:], 200.0, last, 0.005)
    assert idx2.size == 100
    idx, last = decimate(t[:100], 10.0, None, 0.005)
    idx2, _ = decimate(t[100:], 10.0, last, 0.005)
    assert np.allclose(t[:100][idx], [0.005, *np.arange(1, 6) / 10.0])     # first sample, then the grid
    assert np.allclose(t[100:][idx2], np.arange(6, 11) / 10.0)


def test_payload_version_1_fields_units_and_nulls() -> None:
    cfg = config_mod.from_dict({"vessel": {"name": "test-vessel"}})
    link = ZenohLink(cfg, clock=lambda: 1000.0)
    snap = Snapshot(t=0.05, utc=1e9 + 0.05)
    link.push(block(np.arange(1, 11) / 200.0), snap)
    item = link._queue.get_nowait()
    att = link._attitude(item)
    assert len(att) == 10 and att[0]["v"] == 1 and att[0]["unit"] == "mru1"
    assert att[0]["roll_deg"] == pytest.approx(2.0) and att[0]["heading_deg"] == pytest.approx(359.5)
    assert att[-1]["t_unix"] == 1000.0 and att[0]["t_unix"] == pytest.approx(1000.0 - 0.045)
    assert att[0]["utc"] == pytest.approx(1e9 + 0.005)
    assert item.status is not None and item.status["health"] == {} and item.status["utc"] == pytest.approx(1e9 + 0.05)
    nav = link._nav(item)
    assert nav[0]["lat_deg"] == pytest.approx(math.degrees(1.0)) and nav[0]["sigma_roll_deg"] == pytest.approx(0.1)
    json.dumps(item.heave, allow_nan=False)            # NaN is null: strict JSON
    json.dumps(item.status, allow_nan=False)
    health = {"inputs": {"gnss": {"pps_sentence_latency_s": math.nan, "lag": np.float64(np.inf),
                                  "n": np.int64(3), "ok": np.bool_(True), "where": ("a", 1.5)}}}
    link._next_status_t = -math.inf
    link.push(None, snap, lambda: health)
    status = link._queue.get_nowait().status
    assert status["health"]["inputs"]["gnss"] == {"pps_sentence_latency_s": None, "lag": None, "n": 3,
                                                  "ok": True, "where": ["a", 1.5]}
    json.dumps(status, allow_nan=False)


def test_full_queue_drops_and_counts_without_blocking() -> None:
    cfg = config_mod.from_dict({"zenoh": {"queue_blocks": 2}})
    link = ZenohLink(cfg)                              # not started: nobody drains the queue
    t0 = time.perf_counter()
    for k in range(10):
        link.push(None, Snapshot(t=0.05 * k))
    assert time.perf_counter() - t0 < 0.05 and link.stats.dropped_blocks == 8


def test_publisher_waits_while_a_sample_is_on_its_way_to_the_telegrams(monkeypatch: pytest.MonkeyPatch) -> None:
    """The daemon's ``hold``: the publisher thread pauses (releasing the GIL), but not for ever."""
    link = ZenohLink(config_mod.Config())
    assert link._yield() == 0.0                        # no daemon: never waits
    monkeypatch.setattr(ZenohLink, "HOLD_MAX_S", 1.0)
    release = time.monotonic() + 0.02
    link.hold = lambda: time.monotonic() < release
    waited = link._yield()
    assert 0.015 <= waited < 0.5 and not link.hold()
    monkeypatch.setattr(ZenohLink, "HOLD_MAX_S", 0.03)
    link.hold = lambda: True                           # a stalled loop: the publisher goes on
    assert 0.03 <= link._yield() < 0.5
    ticks = []
    other = threading.Thread(target=lambda: ticks.extend(time.monotonic() for _ in range(1000)))
    link.hold = lambda: not ticks                      # the sleeps let another thread run meanwhile
    other.start()
    link._yield()
    other.join()
    assert len(ticks) == 1000


def test_key_names_are_checked() -> None:
    assert base_key(config_mod.Config()) == "seapath/simulated-vessel/mru1"
    with pytest.raises(ConfigError, match=r"\[vessel\] unit"):
        base_key(config_mod.from_dict({"vessel": {"unit": "a/b"}}))
    with pytest.raises(ConfigError, match=r"\[zenoh\] key_prefix"):
        base_key(config_mod.from_dict({"zenoh": {"key_prefix": "sea*"}}))
    with pytest.raises(ConfigError, match=r"\[zenoh\] listen_port"):
        config_mod.from_dict({"zenoh": {"listen_port": 70000}})


def test_console_flags_disagreeing_units_of_one_vessel() -> None:
    def unit(roll: float, heading: float) -> UnitView:
        return UnitView(alive=True, samples={"attitude": {"roll_deg": roll, "pitch_deg": 0.0, "heading_deg": heading,
                                                          "heave_m": 0.0, "t": 1.0, "status": "NOMINAL"}},
                        received={"attitude": 100.0})
    assert angle_diff_deg(359.9, 0.1) == pytest.approx(0.2)
    units = {"v/mru1": unit(1.0, 359.9), "v/mru2": unit(1.1, 0.1)}
    assert disagreements(units, 0.5) == []
    units["v/mru2"] = unit(2.0, 0.1)
    msgs = disagreements(units, 0.5)
    assert len(msgs) == 1 and "roll_deg" in msgs[0]
    screen = render(units, 0.5, now=100.5)
    assert "v/mru1" in screen and "v/mru2" in screen and "DISAGREE" in screen and "   1.00" in screen


def test_zenoh_failure_is_not_fatal(tmp_path: Path) -> None:
    """Listen port taken: the daemon navigates without zenoh, logs it and keeps retrying."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        cfg = config_mod.from_dict({"source": {"realtime": False}, "log": {"solution_file": False,
                                    "directory": str(tmp_path)},
                                    "zenoh": {"listen_port": port, "retry_interval_s": 0.1}})
        d = Daemon(cfg, duration_s=3.0, stdout=io.StringIO(), stderr=io.StringIO())
        assert d.run() == 0
    z = d.health["zenoh"]
    assert z["opens"] == 0 and z["errors"] >= 1 and "Address already in use" in z["last_error"]
    assert d.snapshot is not None and d.snapshot.t >= 2.9


# ---- real sessions, separate processes -----------------------------------------------------------------

def start_daemon(tmp: Path, port: int, unit: str = "mru1", duration_s: float = 60.0) -> subprocess.Popen:
    cfg = tmp / f"{unit}.toml"
    cfg.write_text(f'[vessel]\nname = "test-vessel"\nunit = "{unit}"\n'
                   f'[source]\nrealtime = true\n[log]\nsolution_file = false\ndirectory = "{tmp}"\n'
                   f'[zenoh]\nlisten_port = {port}\n', encoding="utf-8")
    return subprocess.Popen([sys.executable, "-m", "seapath", "run", "--config", str(cfg), "--duration",
                             str(duration_s)], stdout=subprocess.DEVNULL, stderr=open(tmp / f"{unit}.err", "w"),
                            start_new_session=True)


def port_open(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


class Probe:
    """A subscriber session in this process: attitude arrivals and liveliness events."""

    def __init__(self, port: int) -> None:
        self.session = zenoh.open(session_config([f"tcp/127.0.0.1:{port}"]))
        self.arrivals: list[tuple[float, dict]] = []
        self.alive = threading.Event()
        self.gone_at: float | None = None
        self.session.liveliness().declare_subscriber(BASE, self._live, history=True)
        self.session.declare_subscriber(f"{BASE}/attitude", self._att)

    def _att(self, s: "zenoh.Sample") -> None:
        self.arrivals.append((time.time(), json.loads(s.payload.to_string())))

    def _live(self, s: "zenoh.Sample") -> None:
        if s.kind == zenoh.SampleKind.PUT:
            self.alive.set()
        elif self.gone_at is None:
            self.gone_at = time.monotonic()

    def query(self, key: str) -> dict:
        replies = [r for r in self.session.get(f"{BASE}/{key}", timeout=3.0) if r.ok is not None]
        assert len(replies) == 1, f"no reply to {key}"
        return json.loads(replies[0].ok.payload.to_string())


@pytest.fixture(scope="module")
def unit(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[subprocess.Popen, Probe, int]]:
    tmp = tmp_path_factory.mktemp("zenoh")
    port = free_port()
    proc = start_daemon(tmp, port)
    probe = None
    try:
        deadline = time.monotonic() + 30.0
        while not port_open(port):                   # the daemon listens after its imports
            assert proc.poll() is None, (tmp / "mru1.err").read_text()
            assert time.monotonic() < deadline, "unit never listened"
            time.sleep(0.1)
        probe = Probe(port)
        assert probe.alive.wait(10.0), "no liveliness token"
        yield proc, probe, port
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
        if probe is not None:
            probe.session.close()


def test_attitude_rate_and_latency(unit: tuple[subprocess.Popen, Probe, int]) -> None:
    _, probe, _ = unit
    time.sleep(0.5)
    n0, w0 = len(probe.arrivals), time.time()
    time.sleep(WINDOW_S)
    got = probe.arrivals[n0:]
    window = time.time() - w0
    rate = len(got) / window
    lat_ms = sorted((recv - d["t_unix"]) * 1e3 for recv, d in got)
    med, p99 = statistics.median(lat_ms), lat_ms[int(0.99 * (len(lat_ms) - 1))]
    print(f"attitude {rate:.1f} Hz over {window:.1f} s; latency sample->subscriber median {med:.1f} ms, p99 {p99:.1f} ms")
    assert rate >= 195.0
    seqs = [d["seq"] for _, d in got]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "attitude samples lost or reordered"
    assert np.allclose(np.diff([d["t"] for _, d in got]), 0.005, atol=1e-6)
    assert 0.0 <= med < 60.0 and p99 < 150.0


def test_queries_answered(unit: tuple[subprocess.Popen, Probe, int]) -> None:
    _, probe, port = unit
    v = probe.query("version")
    assert v["v"] == 1 and v["payload_version"] == 1 and v["seapath"]
    c = probe.query("config")
    assert c["config"]["zenoh"]["listen_port"] == port and c["config"]["vessel"]["name"] == "test-vessel"
    s = probe.query("status")
    assert s["v"] == 1 and s["state"] in ("LEVELLING", "ALIGNING", "NOMINAL") and "counters" in s
    assert s["link"]["state"] == "up"


def _no_nan(name: str) -> None:
    raise AssertionError(f"status is not strict JSON: {name}")


def test_status_is_strict_json_with_the_health_of_the_moment(unit: tuple[subprocess.Popen, Probe, int]) -> None:
    """NaN in status (a latency not yet known) broke strict JSON clients, and its health part
    was refreshed only with the health log, once a minute."""
    _, probe, _ = unit
    first = None
    for _ in range(2):
        replies = [r for r in probe.session.get(f"{BASE}/status", timeout=3.0) if r.ok is not None]
        s = json.loads(replies[0].ok.payload.to_string(), parse_constant=_no_nan)
        assert {"states", "outputs", "t"} <= set(s["health"]), s["health"].keys()
        assert abs(s["health"]["t"] - s["t"]) < 0.05, (s["health"]["t"], s["t"])   # made with this status
        if first is None:
            first = s
            time.sleep(2.5)           # status_rate_hz 1: a later status (sensor time), not a wall-clock bound
    assert s["t"] > first["t"] and s["health"]["t"] > first["health"]["t"]


def test_console_once_json(unit: tuple[subprocess.Popen, Probe, int]) -> None:
    _, _, port = unit
    out = subprocess.run([sys.executable, "-m", "seapath", "console", "--connect", f"tcp/127.0.0.1:{port}",
                          "--once", "--json", "--timeout", "10"], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    u = data["test-vessel/mru1"]
    assert u["alive"] and {"attitude", "nav", "status"} <= set(u) and u["attitude"]["v"] == 1


def test_liveliness_lost_within_3_s_of_kill_9(unit: tuple[subprocess.Popen, Probe, int]) -> None:
    proc, probe, _ = unit
    t_kill = time.monotonic()
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(5)
    deadline = t_kill + 5.0
    while probe.gone_at is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert probe.gone_at is not None, "liveliness loss not seen"
    print(f"liveliness loss seen {probe.gone_at - t_kill:.2f} s after kill -9")
    assert probe.gone_at - t_kill < 3.0
