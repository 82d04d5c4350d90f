"""Input transports: serial, UDP (unicast and multicast), TCP client and server, files.

Problem: sensors reach the navigation computer over serial lines (USB
adapters that get unplugged), Ethernet (UDP, multicast, TCP) and, for tests
and captures, files. The 200 Hz navigation loop must never wait for any of
them. Each transport is one reader thread that stamps every chunk of bytes
with the host clock at the moment the read returned and puts it on a
**bounded** queue; the loop drains the queues without blocking.

Assumptions and policy:

* A chunk is whatever one read returned (a serial read, one TCP segment, one
  UDP datagram): :class:`Chunk` ``(kind, t_rx, data)``, ``t_rx`` from the
  injected monotonic clock [s]. PPS edges travel on the same queue as
  ``kind = "pps"`` chunks with empty data.
* A full queue drops the **new** chunk and counts it (``dropped_chunks``,
  ``dropped_bytes``): a stalled consumer loses the newest data, never blocks
  the reader. File inputs block instead (a file can wait).
* Serial: pyserial with baud, data bits, parity, stop bits and flow control
  from the configuration, opened exclusively. On any error (unplugged USB
  adapter, EIO on a closed pseudo-terminal) the port is closed and reopened
  every ``reconnect_s`` (0.25 s by default) until it works, as gpsd does;
  each reconnect is counted and logged once.
* TCP client: reconnect with the same period; TCP server: any number of
  senders, each connection's bytes are chunks of this input.
* Network inputs bind where the configuration says; tests use 127.0.0.1 and
  multicast on the loopback interface only.
"""
from __future__ import annotations

import logging
import os
import queue
import selectors
import socket
import struct
import threading
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any, Callable

import serial

from seapath.io.pps import PpsCapture

log = logging.getLogger(__name__)
PARITY = {"none": "N", "even": "E", "odd": "O", "mark": "M", "space": "S"}   # config word -> pyserial letter
Clock = Callable[[], float]
DATA, PPS = "data", "pps"


@dataclass(frozen=True)
class Chunk:
    """Bytes as received, with the host receive time [s, monotonic clock]."""

    kind: str
    t_rx: float
    data: bytes


class InputReader:
    """Base: a thread that reads chunks into a bounded queue; subclasses implement ``_session``."""

    block_when_full = False

    def __init__(self, name: str, queue_chunks: int = 4096, reconnect_s: float = 0.25,
                 clock: Clock = time.monotonic) -> None:
        self.name = name
        self.queue: queue.Queue[Chunk] = queue.Queue(maxsize=queue_chunks)
        self.reconnect_s = reconnect_s
        self.clock = clock
        self.counters: Counter[str] = Counter()
        self.connected = False
        self.last_error = ""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"input-{name}", daemon=True)
        self.wakeup: Any = None     # anything with set(), called after each queued chunk (the daemon waits on it)

    # ---------------------------------------------------------------- consumer side
    def start(self) -> None:
        self._thread.start()

    @property
    def native_id(self) -> int:
        """The reader thread's kernel id once started (for its scheduling policy), else 0."""
        return self._thread.native_id or 0

    def stop(self) -> None:
        self._stop.set()
        self._interrupt()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def drain(self, max_chunks: int = 100_000, max_bytes: int = 1 << 62) -> list[Chunk]:
        """The chunks queued so far (never blocks), up to ``max_bytes`` (at least one chunk):
        the rest waits for the next call, so a flooded input cannot make one step's work unbounded.

        All at once under the queue's lock, as ``get_nowait`` would take them one by one (on
        the 200 Hz path: one lock and no ``queue.Empty`` per input and step); a reader
        blocked on a full queue is woken as by ``get``.
        """
        q = self.queue
        with q.mutex:
            items = q.queue
            n = min(len(items), max_chunks)
            if not n:
                return []
            out, size = [], 0
            while items and len(out) < n and (not out or size + len(items[0].data) <= max_bytes):
                size += len(items[0].data)
                out.append(items.popleft())
            q.not_full.notify(len(out))
        return out

    def health(self) -> dict[str, Any]:
        return {"connected": self.connected, **self.counters, "last_error": self.last_error}

    # ---------------------------------------------------------------- reader side
    def put(self, data: bytes, kind: str = DATA, t_rx: float | None = None) -> None:
        chunk = Chunk(kind, self.clock() if t_rx is None else t_rx, bytes(data))
        try:
            if self.block_when_full:
                while not self._stop.is_set():
                    try:
                        self.queue.put(chunk, timeout=0.1)
                        break
                    except queue.Full:
                        continue
            else:
                self.queue.put_nowait(chunk)
            self.counters["chunks"] += 1
            self.counters["bytes"] += len(chunk.data)
            if self.wakeup is not None:
                self.wakeup.set()
        except queue.Full:
            self.counters["dropped_chunks"] += 1
            self.counters["dropped_bytes"] += len(chunk.data)

    def _run(self) -> None:
        failed = False
        while not self._stop.is_set():
            try:
                self._session()
                failed = False
            except (OSError, ValueError, EOFError) as e:     # SerialException is an OSError
                if self.connected:
                    self.counters["disconnects"] += 1
                self.last_error = f"{type(e).__name__}: {e}"
                if not failed:
                    log.warning("input %s: %s; retrying every %.2f s", self.name, self.last_error,
                                self.reconnect_s)
                failed = True
                self.counters["errors"] += 1
            finally:
                self.connected = False
                self._close()
            self._stop.wait(self.reconnect_s)

    def _connected(self) -> None:
        self.connected = True
        self.counters["connects"] += 1
        if self.counters["connects"] > 1:
            log.info("input %s: reconnected (%d)", self.name, self.counters["connects"] - 1)

    def _session(self) -> None:
        raise NotImplementedError

    def _close(self) -> None:
        pass

    def _interrupt(self) -> None:
        pass


class SerialReader(InputReader):
    """A serial port through pyserial (see module doc); optional 1PPS capture on a modem line."""

    def __init__(self, name: str, path: str, baud: int = 115200, bytesize: int = 8, parity: str = "N",
                 stopbits: float = 1, rtscts: bool = False, xonxoff: bool = False,
                 pps_line: str = "", pps_edge: str = "rising", **kw: Any) -> None:
        super().__init__(name, **kw)
        self.path = path
        self.settings = dict(baudrate=baud, bytesize=bytesize, parity=parity, stopbits=stopbits,
                             rtscts=rtscts, xonxoff=xonxoff)
        self.port: Any = None
        self.pps = None
        if pps_line:
            self.pps = PpsCapture(lambda: self.port, pps_line, lambda t: self.put(b"", PPS, t),
                                  pps_edge, clock=self.clock)

    def start(self) -> None:
        super().start()
        if self.pps is not None:
            self.pps.start()

    def stop(self) -> None:
        if self.pps is not None:
            self.pps.stop()
        super().stop()

    def _session(self) -> None:
        port = serial.Serial(None, timeout=0.05, exclusive=True, **self.settings)
        port.port = self.path
        port.open()
        self.port = port
        self._connected()
        while not self._stop.is_set():
            data = port.read(max(1, port.in_waiting))
            if data:
                self.put(data)

    def _close(self) -> None:
        port, self.port = self.port, None
        if port is not None:
            try:
                port.close()
            except OSError:
                pass


class UdpReader(InputReader):
    """UDP datagrams on ``bind``:``port``; with ``group`` a multicast group joined on ``interface``."""

    RECEIVE_BUFFER_BYTES = 4 << 20

    def __init__(self, name: str, bind: str, port: int, group: str = "", interface: str = "127.0.0.1",
                 accept: Callable[[bytes], bool] | None = None, **kw: Any) -> None:
        super().__init__(name, **kw)
        self.bind, self.port, self.group, self.interface = bind, port, group, interface
        self.accept = accept         # a cheap test of a whole datagram; those failing it are counted, not queued
        self.sock: socket.socket | None = None
        self.bound = threading.Event()

    def _session(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            # room for bursts while this thread waits for a CPU (the default 208 KiB is 34 ms of a
            # 6 MB/s junk flood, and the good datagrams behind it are lost); the kernel caps it at
            # net.core.rmem_max
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.RECEIVE_BUFFER_BYTES)
        except OSError as e:
            log.debug("%s: receive buffer stays at the default (%s)", self.name, e)
        sock.bind((self.group or self.bind, self.port))
        if self.group:
            mreq = struct.pack("4s4s", socket.inet_aton(self.group), socket.inet_aton(self.interface))
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
        sock.settimeout(0.2)
        self.sock = sock
        self.port = sock.getsockname()[1]
        self._connected()
        self.bound.set()
        while not self._stop.is_set():
            try:
                data = sock.recv(65535)
            except socket.timeout:
                continue
            if self.accept is not None and not self.accept(data):
                # junk on the port (noise, a hostile sender) dies here: it would cost the 200 Hz
                # loop its decoding (a flood of it starved the outputs); counted, not recorded
                self.counters["rejected_datagrams"] += 1
                self.counters["rejected_bytes"] += len(data)
                continue
            self.put(data)

    def _close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class TcpClientReader(InputReader):
    """Connects to a sensor's TCP server and reads; reconnects every ``reconnect_s``."""

    def __init__(self, name: str, host: str, port: int, **kw: Any) -> None:
        super().__init__(name, **kw)
        self.host, self.port = host, port
        self.sock: socket.socket | None = None

    def _session(self) -> None:
        self.sock = socket.create_connection((self.host, self.port), timeout=2.0)
        self.sock.settimeout(0.2)
        self._connected()
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                continue
            if not data:
                raise EOFError(f"{self.host}:{self.port} closed the connection")
            self.put(data)

    def _close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class TcpServerReader(InputReader):
    """Listens on ``bind``:``port``; every connected sender's bytes are chunks of this input."""

    def __init__(self, name: str, bind: str, port: int, max_clients: int = 8, **kw: Any) -> None:
        super().__init__(name, **kw)
        self.bind, self.port, self.max_clients = bind, port, max_clients
        self.sel: selectors.DefaultSelector | None = None
        self.bound = threading.Event()

    def _session(self) -> None:
        srv = socket.create_server((self.bind, self.port), reuse_port=False)
        srv.setblocking(False)
        self.port = srv.getsockname()[1]
        self.sel = selectors.DefaultSelector()
        self.sel.register(srv, selectors.EVENT_READ, None)
        self.connected = True
        self.bound.set()
        while not self._stop.is_set():
            for key, _ in self.sel.select(timeout=0.2):
                if key.data is None:
                    self._accept(srv)
                else:
                    self._read(key.fileobj)  # type: ignore[arg-type]

    def _accept(self, srv: socket.socket) -> None:
        conn, _ = srv.accept()
        if len(self.sel.get_map()) > self.max_clients:  # type: ignore[union-attr]
            conn.close()
            self.counters["refused_clients"] += 1
            return
        conn.setblocking(False)
        self.sel.register(conn, selectors.EVENT_READ, "client")  # type: ignore[union-attr]
        self.counters["clients"] += 1

    def _read(self, conn: socket.socket) -> None:
        try:
            data = conn.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if data:
            self.put(data)
        else:
            self.sel.unregister(conn)  # type: ignore[union-attr]
            conn.close()

    def _close(self) -> None:
        if self.sel is not None:
            for key in list(self.sel.get_map().values()):
                key.fileobj.close()  # type: ignore[union-attr]
            self.sel.close()
            self.sel = None


class FileReader(InputReader):
    """A file (capture, named pipe or character device) read in chunks; blocks on a full queue.

    ``follow``: at the end, wait for more data (``tail -f``); else the input ends there.
    ``rate_bytes_per_s`` > 0 paces the reading (a capture played back in real time).
    """

    block_when_full = True

    def __init__(self, name: str, path: str, follow: bool = False, chunk_bytes: int = 4096,
                 rate_bytes_per_s: float = 0.0, **kw: Any) -> None:
        super().__init__(name, **kw)
        self.path, self.follow, self.chunk = path, follow, chunk_bytes
        self.rate = rate_bytes_per_s
        self.finished = threading.Event()

    def _session(self) -> None:
        with open(self.path, "rb", buffering=0) as f:
            self._connected()
            t0, sent = self.clock(), 0
            while not self._stop.is_set():
                data = f.read(self.chunk)
                if not data:
                    if not self.follow:
                        self.finished.set()
                        self._stop.wait()
                        return
                    self._stop.wait(0.05)
                    continue
                self.put(data)
                sent += len(data)
                if self.rate > 0:
                    self._stop.wait(max(0.0, t0 + sent / self.rate - self.clock()))


def serial_pair() -> tuple[int, int, str]:
    """A pseudo-terminal pair standing in for a serial line: (master fd, slave fd, slave path).

    The slave is put in raw mode at once (no echo, no line buffering), so the
    master can write binary frames before a reader opens the slave; keep the
    slave fd open until the reader has opened the path, then close it.
    """
    import tty
    master, slave = os.openpty()
    tty.setraw(slave)
    return master, slave, os.ttyname(slave)
