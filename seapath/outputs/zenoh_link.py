"""Publishing the navigation solution on eclipse-zenoh for control consoles.

Problem: consoles (and other ships' systems) want the 200 Hz attitude, the
position and the unit's health without a serial line each, and must see a unit
go away within seconds; zenoh carries that (peer to peer on one machine,
through routers across a ship's network). The daemon's 200 Hz loop must never
wait for the network, and a zenoh failure must never stop navigation.

Design: :meth:`ZenohLink.push` is called once per daemon block; it only takes
references to the block's arrays (plus a small status dict when one is due) and
puts them on a bounded queue (``[zenoh] queue_blocks``; when full the block is
dropped and counted). A publisher thread owns the zenoh session (a context
manager), declares one publisher per key once and reuses it, encodes every
sample as its own message and publishes it with congestion control BLOCK:
after a stall of the loop the burst of queued samples waits for the link
instead of being dropped by zenoh (measured: 6 % loss with DROP), and only
this thread waits; when it falls ``queue_blocks`` behind, the daemon drops
whole blocks and counts them. If the session cannot be opened or
fails, the error is logged, queued blocks are discarded and the session is
reopened every ``retry_interval_s``. The thread holds the GIL while it encodes:
when the daemon gives it :attr:`ZenohLink.hold` (true from an IMU sample's
arrival until its telegrams are written) it waits between messages while that
holds, so that it never takes the interpreter from a sample on its way to the
telegrams (at most ``HOLD_MAX_S`` in a row). By default the unit listens only on
``tcp/127.0.0.1:<listen_port>`` with multicast scouting off, and it declares no
subscriber: nothing a console sends can change the unit.

Keys under ``<key_prefix>/<vessel>/<unit>`` (the *base*):

=============  =========  ==================================================
key            kind       contents
=============  =========  ==================================================
``attitude``   put        every IMU sample (or ``attitude_rate_hz``)
``nav``        put        position, velocity, sigmas at ``nav_rate_hz``
``heave``      put        heave at the IMU, CG and monitoring points, delayed
                          heave, at ``nav_rate_hz`` (block ends)
``status``     put+query  health, counters, alignment at ``status_rate_hz``
``config``     query      the effective configuration (read-only)
``version``    query      software, payload and zenoh versions
base           liveliness one token per unit while the daemon runs
=============  =========  ==================================================

Payload encoding, version 1 (:data:`PAYLOAD_VERSION`): one UTF-8 JSON object
per message (zenoh encoding ``application/json``), always with ``"v": 1``, the
``vessel`` and ``unit``, ``t`` (s, the sensor time base of the sample),
``utc`` (UNIX seconds of the sample from the GNSS time, null until known) and
``t_unix`` (the host's estimate of when the sample was taken: the block's
arrival time minus the sample's age inside the block; latency = receive time
minus ``t_unix``). Units are in the field names; angles in degrees, heading
[0, 360), roll + starboard down, pitch + bow up, heave + down, rates in the
body frame FRD. Unknown values are null. New fields may be added within
version 1; a change of meaning increments ``v``.
"""
from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import logging
import math
import queue
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import zenoh

from seapath import __version__, config as config_mod
from seapath.errors import ConfigError
from seapath.io.codec import DEG_PER_RAD
from seapath.service.processor import SolutionBlock, Snapshot

log = logging.getLogger(__name__)
PAYLOAD_VERSION = 1
DATA_KEYS = ("attitude", "nav", "heave", "status")
_BAD_CHUNK = set("*$?#/ ")


def base_key(cfg: config_mod.Config) -> str:
    """``<key_prefix>/<vessel>/<unit>``; raises ConfigError when a name cannot be a key chunk."""
    z, v = cfg.zenoh, cfg.vessel
    for where, name in (("[vessel] name", v.name), ("[vessel] unit", v.unit)):
        if not name or _BAD_CHUNK & set(name):
            raise ConfigError(f"{where}: expected a zenoh key chunk (no '/', '*', '$', '?', '#' or spaces), "
                              f"found {name!r}")
    prefix = z.key_prefix.strip("/")
    if not prefix or set("*$?# ") & set(prefix) or "//" in prefix:
        raise ConfigError(f"[zenoh] key_prefix: expected a key expression without wildcards, found {z.key_prefix!r}")
    return f"{prefix}/{v.name}/{v.unit}"


def check_zenoh(cfg: config_mod.Config) -> None:
    """What ``[zenoh]`` needs beyond the schema, for ``check-config`` and ``run`` alike: the
    key names, and a ``config_json5`` zenoh can read (raises ConfigError naming the key)."""
    base_key(cfg)
    try:
        zenoh_config(cfg.zenoh)
    except ImportError as e:
        raise ConfigError(f"[zenoh] enabled: the zenoh package is not importable ({e})") from None
    except Exception as e:                      # zenoh.ZError: the json5 text and where it failed
        raise ConfigError(f"[zenoh] config_json5: zenoh cannot read it: {e}") from None


def zenoh_config(section: config_mod.ZenohSection) -> Any:
    """The session configuration: ``config_json5`` if given, else peer mode on loopback, no multicast."""
    if section.config_json5.strip():
        return zenoh.Config.from_json5(section.config_json5)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    listen = [f"tcp/{section.listen_address}:{section.listen_port}"] if section.listen_port else []
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(list(section.connect_endpoints)))
    conf.insert_json5("scouting/multicast/enabled", "true" if section.multicast_scouting else "false")
    return conf


def num(x: float, digits: int = 6) -> float | None:
    """A finite float rounded for the payload, or None (JSON has no NaN)."""
    x = float(x)
    return round(x, digits) if math.isfinite(x) else None


def strict(obj: Any) -> Any:
    """A copy of ``obj`` that is strict JSON: non-finite numbers become None (``null``), tuples
    lists, numpy scalars Python numbers. Copied in the daemon's thread, so the publisher never
    serialises a dict that the loop is changing."""
    if isinstance(obj, dict):
        return {str(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def decimate(t: np.ndarray, rate_hz: float, last_slot: int | None,
             dt_s: float = 0.0) -> tuple[np.ndarray, int | None]:
    """Indices of the samples that open a new ``1/rate_hz`` slot of sensor time, and the last slot.

    ``dt_s`` is the sample interval: samples up to half of it early count for the next slot, so
    at the IMU rate every sample is taken despite time-stamp jitter, and below it the samples
    nearest the grid ``k / rate_hz`` are.
    """
    if t.size == 0:
        return np.zeros(0, dtype=int), last_slot
    slots = np.floor((t + 0.5 * dt_s) * rate_hz).astype(np.int64)
    prev = np.concatenate(([slots[0] - 1 if last_slot is None else last_slot], slots[:-1]))
    return np.nonzero(slots != prev)[0], int(slots[-1])


@dataclass
class LinkStats:
    """Counters of the link, published in ``status`` and kept in the daemon's health."""

    state: str = "starting"            # starting, up, down (retrying), stopped
    published: dict = field(default_factory=lambda: {k: 0 for k in DATA_KEYS})
    dropped_blocks: int = 0            # queue full: the publisher thread fell behind
    discarded_blocks: int = 0          # queued while zenoh was down
    errors: int = 0
    opens: int = 0
    queries: int = 0
    last_error: str = ""


@dataclass
class _Item:
    """One daemon block as the publisher thread needs it (references, no encoding yet)."""

    push_unix: float
    sol: SolutionBlock | None
    utc_offset: float
    status: dict | None
    heave: dict | None


class ZenohLink:
    """The unit's zenoh presence: publishers, queryables and liveliness token (see module doc)."""

    def __init__(self, cfg: config_mod.Config, clock: Callable[[], float] = time.time,
                 hold: Callable[[], bool] | None = None) -> None:
        """``hold``: true while a sample is on its way to the telegrams (the daemon's); the
        thread then sleeps between messages (:meth:`_yield`)."""
        self.cfg = cfg
        self.section: config_mod.ZenohSection = cfg.zenoh
        self.base = base_key(cfg)
        self.clock = clock
        self.stats = LinkStats()
        self._ids = {"vessel": cfg.vessel.name, "unit": cfg.vessel.unit}
        self._queue: queue.Queue[_Item] = queue.Queue(maxsize=self.section.queue_blocks)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="zenoh-link", daemon=True)
        self._slots: dict[str, int | None] = {"attitude": None, "nav": None}
        self._dt_s = 0.0
        self._next_status_t = -math.inf
        self._next_heave_t = -math.inf
        self._seq = {k: 0 for k in DATA_KEYS}
        self.hold = hold
        self._status_json = json.dumps({"v": PAYLOAD_VERSION, **self._ids, "state": "STARTING"})
        self._config_json = json.dumps({"v": PAYLOAD_VERSION, **self._ids,
                                        "config": config_mod.effective(cfg)}, default=str)
        self._version_json = json.dumps({"v": PAYLOAD_VERSION, **self._ids, "seapath": __version__,
                                         "payload_version": PAYLOAD_VERSION, "zenoh": _zenoh_version()})

    # -- the daemon's side: never blocks ------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def push(self, sol: SolutionBlock | None, s: Snapshot,
             health: dict | Callable[[], dict] | None = None) -> None:
        """Queue one block (called once per daemon loop step; O(1), never blocks).

        ``health`` (the daemon's health: inputs, outputs, states, smoother), or a function
        that makes it anew: called only when a ``status`` is due, so that status carries
        the health of that moment, at ``status_rate_hz``.
        """
        status = heave = None
        if math.isfinite(s.t) and s.t >= self._next_status_t:
            self._next_status_t = s.t + 1.0 / self.section.status_rate_hz - 1e-6   # block ends: float-safe
            status = self._status(s, (health() if callable(health) else health) or {})
        if math.isfinite(s.t) and s.t >= self._next_heave_t:
            self._next_heave_t = s.t + 1.0 / self.section.nav_rate_hz - 1e-6
            heave = self._heave(s)
        item = _Item(self.clock(), sol, s.utc - s.t, status, heave)
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.stats.dropped_blocks += 1

    def health(self) -> dict:
        return {"base": self.base, **dataclasses.asdict(self.stats)}

    def close(self, timeout_s: float = 3.0) -> None:
        """Stop the publisher thread; the session closes and the liveliness token goes away."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        self.stats.state = "stopped"

    def __enter__(self) -> "ZenohLink":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _status(self, s: Snapshot, health: dict) -> dict:
        return strict({"v": PAYLOAD_VERSION, **self._ids, "t": num(s.t), "utc": num(s.utc, 3), "state": s.status,
                "heading_known": s.heading_known, "heading_aided": s.heading_aided,
                "heave_settled": s.heave_settled, "surge_sway_settled": s.surge_sway_settled,
                "gga_quality": s.quality, "nsat": s.nsat, "hdop": num(s.hdop, 2),
                "sigma_roll_deg": num(s.sigma_att[0] * DEG_PER_RAD),
                "sigma_pitch_deg": num(s.sigma_att[1] * DEG_PER_RAD),
                "sigma_heading_deg": num(s.sigma_att[2] * DEG_PER_RAD), "sigma_horizontal_m": num(s.sigma_h, 3),
                "heave_divergence_m": num(s.heave_divergence_m, 3),
                "heave_divergence_alarm": s.heave_divergence_alarm,
                "integrity": s.integrity, "integrity_reason": s.integrity_reason,
                "lever_arm_antenna_m": [num(x, 3) for x in s.lever_arm_m],
                "lever_arm_antenna_sigma_m": num(s.lever_arm_sigma_m, 3),
                "counters": s.counters, "health": health})

    def _heave(self, s: Snapshot) -> dict:
        return {"v": PAYLOAD_VERSION, **self._ids, "t": num(s.t), "utc": num(s.utc, 3),
                "heave_m": num(s.heave, 4), "heave_rate_m_s": num(s.heave_rate, 4),
                "heave_period_s": num(s.heave_period_s, 2), "heave_settled": s.heave_settled,
                "surge_m": num(s.surge, 4), "sway_m": num(s.sway, 4), "delayed_t": num(s.delayed_t),
                "delayed_heave_m": num(s.delayed_heave, 4), "delayed_heave_rate_m_s": num(s.delayed_heave_rate, 4),
                "points": {k: {n: (num(x) if isinstance(x, float) else x) for n, x in dict(v).items()}
                           for k, v in s.points.items()}}

    # -- the publisher thread ------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._serve()
            except Exception as e:  # noqa: BLE001 - a zenoh failure is never fatal
                self._failed(e)

    def _failed(self, e: BaseException) -> None:
        self.stats.errors += 1
        self.stats.state = "down"
        self.stats.last_error = str(e)
        log.warning("zenoh: %s; navigating without zenoh, retrying in %.1f s", e, self.section.retry_interval_s)
        self._discard()
        self._stop.wait(self.section.retry_interval_s)

    def _discard(self) -> None:
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                return
            self.stats.discarded_blocks += 1

    def _serve(self) -> None:
        with zenoh.open(zenoh_config(self.section)) as session:
            pubs = {k: session.declare_publisher(f"{self.base}/{k}", encoding=zenoh.Encoding.APPLICATION_JSON,
                                                 congestion_control=zenoh.CongestionControl.BLOCK,
                                                 express=(k == "attitude"))
                    for k in DATA_KEYS}
            answers = {"status": lambda: self._status_json, "config": lambda: self._config_json,
                       "version": lambda: self._version_json}
            queryables = [session.declare_queryable(f"{self.base}/{k}", self._answerer(f, k))
                          for k, f in answers.items()]
            token = session.liveliness().declare_token(self.base)
            self.stats.opens += 1
            self.stats.state = "up"
            self._discard()
            log.info("zenoh: publishing under %s/{%s}; %s", self.base, ",".join(DATA_KEYS), self._describe())
            try:
                while not self._stop.is_set():
                    try:
                        item = self._queue.get(timeout=0.2)
                    except queue.Empty:
                        continue
                    self._publish(pubs, item)
            finally:
                token.undeclare()
                for q in queryables:
                    q.undeclare()

    def _describe(self) -> str:
        z = self.section
        if z.config_json5.strip():
            return "zenoh configuration from [zenoh] config_json5"
        listen = f"tcp/{z.listen_address}:{z.listen_port}" if z.listen_port else "not listening"
        return (f"listening on {listen}, connecting to {list(z.connect_endpoints) or 'nothing'}, "
                f"multicast scouting {'on' if z.multicast_scouting else 'off'}")

    def _answerer(self, payload: Callable[[], str], key: str) -> Callable[[Any], None]:
        def answer(query: Any) -> None:
            try:
                self.stats.queries += 1
                query.reply(f"{self.base}/{key}", payload())
            except Exception as e:  # noqa: BLE001 - a bad query must not stop the link
                log.warning("zenoh: cannot answer a query on %s: %s", key, e)
        return answer

    HOLD_POLL_S = 0.0002    # how often a held publisher looks again (the sleep releases the GIL)
    HOLD_MAX_S = 0.010      # held longer than this in a row, it goes on (a stalled loop must not stop it)

    def _yield(self) -> float:
        """Wait while :attr:`hold` says a sample is on its way to the telegrams; the time waited [s]."""
        if self.hold is None or not self.hold():
            return 0.0
        t0 = time.monotonic()
        while self.hold() and time.monotonic() - t0 < self.HOLD_MAX_S:
            time.sleep(self.HOLD_POLL_S)
        return time.monotonic() - t0

    def _publish(self, pubs: dict, item: _Item) -> None:
        self._yield()
        messages: list[tuple[str, dict]] = []
        if item.sol is not None and item.sol.t.size:
            messages += [("attitude", m) for m in self._attitude(item)]
            messages += [("nav", m) for m in self._nav(item)]
        if item.heave is not None:
            messages.append(("heave", item.heave))
        if item.status is not None:
            item.status["link"] = strict(self.health())
            self._status_json = json.dumps(item.status, allow_nan=False)
        for key, msg in messages:
            self._yield()
            self._put(pubs, key, json.dumps(msg))
        if item.status is not None:
            self._put(pubs, "status", self._status_json)

    def _put(self, pubs: dict, key: str, text: str) -> None:
        try:
            pubs[key].put(text)
        except Exception as e:  # noqa: BLE001 - counted and logged, the session is kept
            self.stats.errors += 1
            self.stats.last_error = str(e)
            if self.stats.errors < 10 or self.stats.errors % 1000 == 0:
                log.warning("zenoh: put on %s failed: %s (%d errors)", key, e, self.stats.errors)
            return
        self.stats.published[key] += 1

    def _dt(self, t: np.ndarray) -> float:
        """The sample interval (median over the block, else the last one seen)."""
        if t.size > 1:
            self._dt_s = float(np.median(np.diff(t)))
        return self._dt_s

    def _times(self, item: _Item, b: SolutionBlock, i: int) -> dict:
        t = float(b.t[i])
        return {"t": round(t, 6), "utc": num(t + item.utc_offset, 4),
                "t_unix": round(item.push_unix - (float(b.t[-1]) - t), 6)}

    def _attitude(self, item: _Item) -> list[dict]:
        b = item.sol
        assert b is not None
        idx, self._slots["attitude"] = decimate(b.t, self.section.attitude_rate_hz, self._slots["attitude"],
                                                self._dt(b.t))
        out = []
        for i in idx.tolist():
            self._seq["attitude"] += 1
            rate = b.rate_b[i] * DEG_PER_RAD
            out.append({"v": PAYLOAD_VERSION, **self._ids, "seq": self._seq["attitude"], **self._times(item, b, i),
                        "roll_deg": num(b.roll[i] * DEG_PER_RAD), "pitch_deg": num(b.pitch[i] * DEG_PER_RAD),
                        "heading_deg": num(b.heading[i] * DEG_PER_RAD),
                        "rate_b_deg_s": [num(rate[0]), num(rate[1]), num(rate[2])],
                        "heave_m": num(b.heave[i], 4), "heave_rate_m_s": num(b.heave_rate[i], 4),
                        "status": b.status[i]})
        return out

    def _nav(self, item: _Item) -> list[dict]:
        b = item.sol
        assert b is not None
        idx, self._slots["nav"] = decimate(b.t, self.section.nav_rate_hz, self._slots["nav"], self._dt(b.t))
        out = []
        for i in idx.tolist():
            self._seq["nav"] += 1
            v, sig = b.vel_n[i], b.sigma_att[i] * DEG_PER_RAD
            out.append({"v": PAYLOAD_VERSION, **self._ids, "seq": self._seq["nav"], **self._times(item, b, i),
                        "lat_deg": num(b.lat[i] * DEG_PER_RAD, 9), "lon_deg": num(b.lon[i] * DEG_PER_RAD, 9),
                        "h_m": num(b.h[i], 3),
                        "vel_ned_m_s": [num(v[0], 3), num(v[1], 3), num(v[2], 3)],
                        "sigma_horizontal_m": num(b.sigma_h[i], 3), "gga_quality": int(b.quality[i]),
                        "sigma_roll_deg": num(sig[0]), "sigma_pitch_deg": num(sig[1]),
                        "sigma_heading_deg": num(sig[2]), "status": b.status[i]})
        return out


def _zenoh_version() -> str:
    try:
        return importlib.metadata.version("eclipse-zenoh")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover
        return "unknown"
