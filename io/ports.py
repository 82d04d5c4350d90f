"""Output transports: stdout, file, UDP, serial, TCP server, IEC 61162-450 multicast.

Problem: the navigation loop publishes at up to 200 Hz to echo sounders, DP
systems, loggers and ECDIS over very different links, and none of them may
slow it down. Every port therefore writes without blocking, counts what it
``sent`` and ``dropped`` (per message: one telegram), and survives its peer going away.

Port behaviour:

* ``stdout``, ``file``: written and flushed at once (bytes as latin-1 on a text stream).
* ``udp``: one datagram per message, unicast or (``broadcast = true``) broadcast.
* ``serial``: a writer thread with a bounded queue (``queue_telegrams``); a full
  queue drops the new message; the port is reopened after an error (unplug).
* ``tcp_server``: non-blocking; any number of clients up to ``max_clients``;
  each client has its own backlog; a client whose backlog exceeds
  ``client_buffer_bytes`` is disconnected (as gpsd drops clients that stop
  reading), its messages counted as dropped; the others never wait.
* ``iec450``: IEC 61162-450 sentence datagrams (``UdPbC\\0`` + TAG ``s:``,
  ``n:``, ``c:``) to the transmission group of each sentence's talker
  (:mod:`seapath.io.iec450`), through ``multicast_interface`` with
  ``multicast_ttl``. Only NMEA sentences can go there.

A port is opened from its settings (:class:`PortSettings`: the service's
``[[output]]`` section has these attributes); what goes out and when is the
service's business (:mod:`seapath.outputs.publisher`).
"""
from __future__ import annotations

import logging
import math
import queue
import socket
import threading
from pathlib import Path
from typing import Any, Protocol, TextIO

import serial

from seapath.io import iec450
from seapath.io.transports import PARITY

log = logging.getLogger(__name__)


class PortSettings(Protocol):
    """What a port is opened with (the attributes of an ``[[output]]`` section)."""

    kind: str                     # stdout, file, udp, serial, tcp_server, iec450
    path: str                     # file, serial
    address: str                  # udp: destination; tcp_server: bind address
    port: int
    broadcast: bool
    baud: int
    data_bits: int
    parity: str
    stop_bits: int
    flow_control: str
    queue_telegrams: int
    max_clients: int
    client_buffer_bytes: int
    multicast_interface: str
    multicast_ttl: int
    iec450_group: str
    sfi: str


class OutputPort:
    """Base: ``write(messages)`` never raises and never blocks; counts sent and dropped, per message."""

    def __init__(self, section: PortSettings) -> None:
        self.section = section
        self.sent = 0
        self.dropped = 0
        self.errors = 0

    def write(self, telegrams: list[bytes]) -> None:
        if not telegrams:
            return
        try:
            self._write(b"".join(telegrams))
            self.sent += len(telegrams)
        except OSError as e:
            self._failed(e, len(telegrams))

    def _failed(self, e: Exception, n: int) -> None:
        self.dropped += n
        self.errors += 1
        if self.errors in (1, 10, 100) or self.errors % 1000 == 0:
            log.warning("output %s: %s (%d write errors so far)", self.describe(), e, self.errors)

    def _write(self, data: bytes) -> None:
        raise NotImplementedError

    def describe(self) -> str:
        return self.section.kind

    def health(self) -> dict[str, Any]:
        return {"sent": self.sent, "dropped": self.dropped, "errors": self.errors}

    def close(self) -> None:
        pass


class StreamPort(OutputPort):
    def __init__(self, section: PortSettings, stream: TextIO) -> None:
        super().__init__(section)
        self.stream = stream

    def _write(self, data: bytes) -> None:
        self.stream.write(data.decode("latin-1"))
        self.stream.flush()


class FilePort(OutputPort):
    def __init__(self, section: PortSettings) -> None:
        super().__init__(section)
        Path(section.path).parent.mkdir(parents=True, exist_ok=True)
        self.f = open(section.path, "ab")

    def _write(self, data: bytes) -> None:
        self.f.write(data)
        self.f.flush()

    def describe(self) -> str:
        return f"file {self.section.path}"

    def close(self) -> None:
        self.f.close()


class UdpPort(OutputPort):
    """One datagram per telegram (receivers such as OpenCPN expect that)."""

    def __init__(self, section: PortSettings) -> None:
        super().__init__(section)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if section.broadcast:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
        self.sock.setblocking(False)
        self.addr = (section.address, section.port)

    def write(self, telegrams: list[bytes]) -> None:
        for t in telegrams:
            super().write([t])

    def _write(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)

    def describe(self) -> str:
        return f"udp {self.addr[0]}:{self.addr[1]}"

    def close(self) -> None:
        self.sock.close()


class Iec450Port(OutputPort):
    """IEC 61162-450 multicast: one ``UdPbC`` datagram per sentence, to its transmission group."""

    def __init__(self, section: PortSettings) -> None:
        super().__init__(section)
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(section.multicast_interface))
        s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, section.multicast_ttl)
        s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        s.setblocking(False)
        self.sock = s
        self.counter = iec450.LineCounter()
        self.utc = math.nan
        self.forced = iec450.GROUPS[section.iec450_group] if section.iec450_group else None

    def write(self, telegrams: list[bytes]) -> None:
        for t in telegrams:
            text = t.decode("ascii").rstrip("\r\n")
            group = self.forced or iec450.group_of(text)
            try:
                data = iec450.datagram(text, self.section.sfi, self.counter.next(group.name), self.utc)
                self.sock.sendto(data, (group.address, group.port))
                self.sent += 1
            except OSError as e:
                self._failed(e, 1)

    def describe(self) -> str:
        return f"iec450 via {self.section.multicast_interface}"

    def close(self) -> None:
        self.sock.close()


class SerialPort(OutputPort):
    """A serial line written by its own thread from a bounded queue; reopened after errors."""

    def __init__(self, section: PortSettings) -> None:
        super().__init__(section)
        self.queue: queue.Queue[bytes] = queue.Queue(maxsize=section.queue_telegrams)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"output-serial-{section.path}", daemon=True)
        self._thread.start()

    def write(self, telegrams: list[bytes]) -> None:
        for t in telegrams:
            try:
                self.queue.put_nowait(t)
                self.sent += 1
            except queue.Full:
                self.dropped += 1

    def _open(self) -> Any:
        s = self.section
        flow = s.flow_control
        port = serial.Serial(None, baudrate=s.baud, bytesize=s.data_bits, parity=PARITY[s.parity],
                             stopbits=s.stop_bits, rtscts=flow == "rtscts", xonxoff=flow == "xonxoff",
                             write_timeout=1.0)
        port.port = s.path
        port.open()
        return port

    def _run(self) -> None:
        port = None
        while not self._stop.is_set():
            try:
                port = port or self._open()
                data = self.queue.get(timeout=0.2)
                port.write(data)
            except queue.Empty:
                continue
            except (OSError, ValueError) as e:          # SerialException, SerialTimeoutException
                self._failed(e, 1)
                if port is not None:
                    port.close()
                port = None
                self._stop.wait(0.25)
        if port is not None:
            port.close()

    def describe(self) -> str:
        return f"serial {self.section.path}"

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


class _Client:
    def __init__(self, sock: socket.socket, peer: Any) -> None:
        self.sock, self.peer = sock, peer
        self.backlog = bytearray()


class TcpServerPort(OutputPort):
    """Non-blocking TCP server; slow clients are dropped (module doc)."""

    def __init__(self, section: PortSettings) -> None:
        super().__init__(section)
        self.srv = socket.create_server((section.address, section.port))
        self.srv.setblocking(False)
        self.port = self.srv.getsockname()[1]
        self.clients: list[_Client] = []
        self.clients_dropped = 0
        self.clients_accepted = 0

    def write(self, telegrams: list[bytes]) -> None:
        self._accept()
        data = b"".join(telegrams)
        for c in list(self.clients):
            c.backlog += data
            self._send(c, len(telegrams))
        self.sent += len(telegrams)

    def _accept(self) -> None:
        while True:
            try:
                sock, peer = self.srv.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as e:
                self._failed(e, 0)
                return
            if len(self.clients) >= self.section.max_clients:
                sock.close()
                continue
            sock.setblocking(False)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.section.client_buffer_bytes)
            self.clients.append(_Client(sock, peer))
            self.clients_accepted += 1
            log.info("output tcp %d: client %s connected", self.port, peer)

    def _send(self, c: _Client, n: int) -> None:
        try:
            sent = c.sock.send(c.backlog)
            del c.backlog[:sent]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self._drop(c, n, "disconnected")
            return
        if len(c.backlog) > self.section.client_buffer_bytes:
            self._drop(c, n, f"more than {self.section.client_buffer_bytes} bytes behind")

    def _drop(self, c: _Client, n: int, why: str) -> None:
        self.clients.remove(c)
        c.sock.close()
        self.clients_dropped += 1
        self.dropped += n
        log.warning("output tcp %d: client %s dropped: %s", self.port, c.peer, why)

    def describe(self) -> str:
        return f"tcp server {self.section.address}:{self.port}"

    def health(self) -> dict[str, Any]:
        return {**super().health(), "clients": len(self.clients), "clients_dropped": self.clients_dropped}

    def close(self) -> None:
        for c in self.clients:
            c.sock.close()
        self.srv.close()


KINDS = {"file": FilePort, "udp": UdpPort, "serial": SerialPort, "tcp_server": TcpServerPort, "iec450": Iec450Port}


def open_port(settings: PortSettings, stdout: TextIO) -> OutputPort:
    """The port of ``settings.kind`` (``stdout`` writes to the stream given)."""
    if settings.kind == "stdout":
        return StreamPort(settings, stdout)
    return KINDS[settings.kind](settings)
