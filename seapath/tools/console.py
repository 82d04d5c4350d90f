"""``seapath console``: a terminal client for the units on a zenoh network.

Problem: a bridge or DP console wants to see, at a glance, each navigation
unit's roll, pitch, heading, heave, position and health, see a unit go away
within seconds, and be told when redundant units disagree. The console only
subscribes and queries: it never publishes, so it cannot change a unit.

It opens a zenoh peer session that listens nowhere, connects to the given
endpoints (default the loopback unit, ``tcp/127.0.0.1:7448``) with multicast
scouting off, subscribes to ``<prefix>/**`` (the payloads of
:mod:`seapath.outputs.zenoh_link`, version 1) and to the units' liveliness tokens.
:func:`render` turns the state into one screen (pure, tested); :class:`Console`
refreshes it in place with ANSI escapes, or with ``--once --json`` prints one
sample of each key per unit and exits.
"""
from __future__ import annotations

import json
import math
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Sequence, TextIO

import zenoh

from seapath.outputs.zenoh_link import PAYLOAD_VERSION

DEFAULT_CONNECT = ("tcp/127.0.0.1:7448",)
KEYS = ("attitude", "nav", "heave", "status")
ONCE_KEYS = ("attitude", "nav", "status")    # what --once waits for per unit (heave is included if seen)
STALE_S = 2.0
RECONNECT_S = 3.0


@dataclass
class UnitView:
    """The latest sample of each key from one unit, and whether its liveliness token is present."""

    alive: bool = False
    samples: dict = field(default_factory=dict)     # key -> payload dict
    received: dict = field(default_factory=dict)    # key -> local receive time (time.time())


def session_config(connect: Sequence[str], multicast: bool = False) -> Any:
    """Peer mode, no listening, explicit endpoints (retried in the background); multicast scouting off."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("scouting/multicast/enabled", "true" if multicast else "false")
    conf.insert_json5("connect/timeout_ms", "0")          # do not wait for absent units: zenoh retries
    return conf


def angle_diff_deg(a: float, b: float) -> float:
    """|a - b| on the circle, degrees in [0, 180]."""
    d = (a - b) % 360.0
    return min(d, 360.0 - d)


def disagreements(units: dict[str, UnitView], threshold_deg: float, threshold_m: float = 0.5) -> list[str]:
    """Pairs of live units of one vessel whose roll, pitch, heading or heave differ beyond the thresholds."""
    out = []
    names = sorted(n for n, u in units.items() if u.alive and "attitude" in u.samples)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if a.rsplit("/", 1)[0] != b.rsplit("/", 1)[0]:
                continue
            sa, sb = units[a].samples["attitude"], units[b].samples["attitude"]
            for key, limit, diff in (("roll_deg", threshold_deg, None), ("pitch_deg", threshold_deg, None),
                                     ("heading_deg", threshold_deg, angle_diff_deg), ("heave_m", threshold_m, None)):
                x, y = sa.get(key), sb.get(key)
                if x is None or y is None:
                    continue
                d = diff(x, y) if diff else abs(x - y)
                if d > limit:
                    out.append(f"DISAGREE {a} vs {b}: {key} differs by {d:.2f} (limit {limit:g})")
    return out


def _f(x: Any, fmt: str) -> str:
    return fmt % x if isinstance(x, (int, float)) and math.isfinite(x) else "---"


def unit_lines(name: str, u: UnitView, now: float) -> list[str]:
    """Three lines for one unit: state, attitude and heave, position."""
    a, n, s = u.samples.get("attitude", {}), u.samples.get("nav", {}), u.samples.get("status", {})
    age = now - u.received.get("attitude", -math.inf)
    alive = "ALIVE" if u.alive else "GONE "
    stale = f"  STALE {age:.1f} s" if u.alive and age > STALE_S else ""
    health = s.get("link", {}).get("state", "?") if isinstance(s.get("link"), dict) else "?"
    lat, lon = n.get("lat_deg"), n.get("lon_deg")
    pos = (f"{abs(lat):9.5f}{'N' if lat >= 0 else 'S'} {abs(lon):10.5f}{'E' if lon >= 0 else 'W'}"
           if lat is not None and lon is not None else "position ---")
    return [f"{name:32s} {alive} {a.get('status', s.get('state', '?')):9s} t {_f(a.get('t'), '%.2f')}"
            f"  q{n.get('gga_quality', '?')}  zenoh {health}{stale}",
            f"   roll {_f(a.get('roll_deg'), '%7.2f')}  pitch {_f(a.get('pitch_deg'), '%7.2f')}  "
            f"heading {_f(a.get('heading_deg'), '%7.2f')}  heave {_f(a.get('heave_m'), '%6.2f')} m (+down)",
            f"   {pos}  h {_f(n.get('h_m'), '%.1f')} m  sigma_h {_f(n.get('sigma_horizontal_m'), '%.2f')} m  "
            f"sigma hdg {_f(s.get('sigma_heading_deg'), '%.2f')} deg"]


def render(units: dict[str, UnitView], threshold_deg: float, now: float | None = None) -> str:
    """One screen of text for all units (no escapes)."""
    now = time.time() if now is None else now
    lines = [f"seapath console  {time.strftime('%H:%M:%S', time.localtime(now))}  "
             f"{len(units)} unit(s)  (Ctrl-C quits)", ""]
    if not units:
        lines.append("waiting for units ...")
    for name in sorted(units):
        lines += unit_lines(name, units[name], now) + [""]
    lines += disagreements(units, threshold_deg)
    return "\n".join(lines)


class Console:
    """Subscribes to ``<prefix>/**`` and the liveliness tokens; keeps :attr:`units` (see module doc)."""

    def __init__(self, connect: Sequence[str] = DEFAULT_CONNECT, prefix: str = "seapath",
                 threshold_deg: float = 0.5) -> None:
        self.connect = tuple(connect)
        self.prefix = prefix.strip("/")
        self.threshold_deg = threshold_deg
        self.units: dict[str, UnitView] = {}
        self.lock = threading.Lock()
        self._opened = time.time()

    def _unit(self, name: str) -> UnitView:
        return self.units.setdefault(name, UnitView())

    def on_sample(self, sample: Any) -> None:
        key = str(sample.key_expr)
        unit, _, kind = key.rpartition("/")
        if kind not in KEYS:
            return
        try:
            data = json.loads(sample.payload.to_string())
        except (ValueError, UnicodeDecodeError):
            return
        if not isinstance(data, dict) or data.get("v") != PAYLOAD_VERSION:
            return
        with self.lock:
            u = self._unit(unit.removeprefix(self.prefix + "/"))
            u.samples[kind], u.received[kind] = data, time.time()
            u.alive = True

    def on_liveliness(self, sample: Any) -> None:
        name = str(sample.key_expr).removeprefix(self.prefix + "/")
        with self.lock:
            self._unit(name).alive = sample.kind == zenoh.SampleKind.PUT

    def run(self, out: TextIO, once: bool = False, as_json: bool = False, timeout_s: float = 10.0,
            refresh_s: float = 0.2, stop: threading.Event | None = None) -> int:
        """Live screen until ``stop`` (or Ctrl-C); with ``once``: one sample per key and unit, exit 1 if none.

        zenoh does not retry a peer's connect endpoints after the session opened, so when nothing
        has arrived for :data:`RECONNECT_S` the session is reopened (a unit started or restarted later).
        """
        stop = stop or threading.Event()
        deadline = time.monotonic() + timeout_s
        try:
            while not stop.is_set():
                with zenoh.open(session_config(self.connect)) as session:
                    session.liveliness().declare_subscriber(f"{self.prefix}/**", self.on_liveliness, history=True)
                    session.declare_subscriber(f"{self.prefix}/**", self.on_sample)
                    if once:
                        rc = self._once(out, as_json, deadline, stop)
                    else:
                        rc = self._screen(out, refresh_s, stop)
                    if rc is not None:
                        return rc
        except KeyboardInterrupt:
            pass
        return 0

    def _quiet(self) -> bool:
        """Nothing received for RECONNECT_S (or ever, after RECONNECT_S): time to reopen the session."""
        with self.lock:
            last = max((t for u in self.units.values() for t in u.received.values()), default=-math.inf)
        return time.time() - max(last, self._opened) > RECONNECT_S

    def _screen(self, out: TextIO, refresh_s: float, stop: threading.Event) -> int | None:
        self._opened = time.time()
        tty = out.isatty()
        while not stop.is_set():
            with self.lock:
                screen = render(self.units, self.threshold_deg)
            out.write(("\033[H\033[J" + screen) if tty else (screen + "\n\n"))
            out.flush()
            stop.wait(refresh_s if tty else max(refresh_s, 1.0))
            if self._quiet():
                return None
        return 0

    def _complete(self) -> bool:
        return any(all(k in u.samples for k in ONCE_KEYS) for u in self.units.values())

    def _once(self, out: TextIO, as_json: bool, deadline: float, stop: threading.Event) -> int | None:
        self._opened = time.time()
        while not stop.is_set() and time.monotonic() < deadline and not self._complete():
            stop.wait(0.05)
            if self._quiet() and time.monotonic() < deadline:
                return None
        stop.wait(0.3)                           # let the other units' samples arrive as well
        with self.lock:
            result = {name: {"alive": u.alive, **u.samples} for name, u in sorted(self.units.items())}
            text = (json.dumps(result, indent=2) if as_json else render(self.units, self.threshold_deg))
            ok = self._complete()
        out.write(text + "\n")
        if not ok:
            print(f"seapath console: no unit gave {', '.join(ONCE_KEYS)} in time "
                  f"(connect {', '.join(self.connect)}, prefix {self.prefix})", file=sys.stderr)
        return 0 if ok else 1
