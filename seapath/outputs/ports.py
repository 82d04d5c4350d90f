"""Telegram output ports: stdout, file, UDP, serial, TCP server, IEC 61162-450 multicast.

Problem: the navigation loop publishes at up to 200 Hz to echo sounders, DP
systems, loggers and ECDIS over very different links, and none of them may
slow it down. Every port therefore writes without blocking, counts what it
``sent`` and ``dropped`` (per telegram), and survives its peer going away.

Port behaviour:

* ``stdout``, ``file``: written and flushed at once (bytes as latin-1 on a text stream).
* ``udp``: one datagram per telegram, unicast or (``broadcast = true``) broadcast.
* ``serial``: a writer thread with a bounded queue (``queue_telegrams``); a full
  queue drops the new telegram; the port is reopened after an error (unplug).
* ``tcp_server``: non-blocking; any number of clients up to ``max_clients``;
  each client has its own backlog; a client whose backlog exceeds
  ``client_buffer_bytes`` is disconnected (as gpsd drops clients that stop
  reading), its telegrams counted as dropped; the others never wait.
* ``iec450``: IEC 61162-450 sentence datagrams (``UdPbC\\0`` + TAG ``s:``,
  ``n:``, ``c:``) to the transmission group of each sentence's talker
  (:mod:`seapath.io.iec450`), through ``multicast_interface`` with
  ``multicast_ttl``. Only NMEA sentences can go there.

:class:`Publisher` schedules each port's telegrams on the sensor time base
(``rate_hz``, and ``low_rate_hz`` for ``low_rate_telegrams``).
"""
from __future__ import annotations

import logging
import math
import queue
import socket
import sys
import threading
from pathlib import Path
from typing import Any, TextIO

import serial

from seapath.config import ConfigError, OutputSection
from seapath.io import iec450
from seapath.outputs.telegrams import NOT_NMEA, TELEGRAMS, PortOptions, Telegram, TelegramContext, compose_telegrams

log = logging.getLogger(__name__)
_PARITY = {"none": "N", "even": "E", "odd": "O", "mark": "M", "space": "S"}


class OutputPort:
    """Base: ``write(telegrams)`` never raises and never blocks; counts sent and dropped."""

    def __init__(self, section: OutputSection) -> None:
        self.section = section
        self.sent = 0
        self.dropped = 0
        self.errors = 0

    def write(self, telegrams: list[Telegram]) -> None:
        if not telegrams:
            return
        try:
            self._write(b"".join(t.data for t in telegrams))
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
    def __init__(self, section: OutputSection, stream: TextIO) -> None:
        super().__init__(section)
        self.stream = stream

    def _write(self, data: bytes) -> None:
        self.stream.write(data.decode("latin-1"))
        self.stream.flush()


class FilePort(OutputPort):
    def __init__(self, section: OutputSection) -> None:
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

    def __init__(self, section: OutputSection) -> None:
        super().__init__(section)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if section.broadcast:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
        self.sock.setblocking(False)
        self.addr = (section.address, section.port)

    def write(self, telegrams: list[Telegram]) -> None:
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

    def __init__(self, section: OutputSection) -> None:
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

    def write(self, telegrams: list[Telegram]) -> None:
        for t in telegrams:
            text = t.data.decode("ascii").rstrip("\r\n")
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

    def __init__(self, section: OutputSection) -> None:
        super().__init__(section)
        self.queue: queue.Queue[bytes] = queue.Queue(maxsize=section.queue_telegrams)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"output-serial-{section.path}", daemon=True)
        self._thread.start()

    def write(self, telegrams: list[Telegram]) -> None:
        for t in telegrams:
            try:
                self.queue.put_nowait(t.data)
                self.sent += 1
            except queue.Full:
                self.dropped += 1

    def _open(self) -> Any:
        s = self.section
        flow = s.flow_control
        port = serial.Serial(None, baudrate=s.baud, bytesize=s.data_bits, parity=_PARITY[s.parity],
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

    def __init__(self, section: OutputSection) -> None:
        super().__init__(section)
        self.srv = socket.create_server((section.address, section.port))
        self.srv.setblocking(False)
        self.port = self.srv.getsockname()[1]
        self.clients: list[_Client] = []
        self.clients_dropped = 0
        self.clients_accepted = 0

    def write(self, telegrams: list[Telegram]) -> None:
        self._accept()
        data = b"".join(t.data for t in telegrams)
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


def check_section(section: OutputSection) -> None:
    """Configuration checks that need the telegram list (raises ConfigError)."""
    names = (*section.telegrams, *section.low_rate_telegrams)
    bad = [n for n in names if n not in TELEGRAMS]
    if bad:
        raise ConfigError(f"[[output]] telegrams: unknown {', '.join(bad)}; expected some of {', '.join(TELEGRAMS)}")
    if section.kind == "iec450" and set(names) & NOT_NMEA:
        raise ConfigError(f"[[output]] kind iec450 carries NMEA sentences only, found "
                          f"{', '.join(sorted(set(names) & NOT_NMEA))}")
    if section.iec450_group and section.iec450_group not in iec450.GROUPS:
        raise ConfigError(f"[[output]] iec450_group: expected one of {', '.join(iec450.GROUPS)}, "
                          f"found {section.iec450_group!r}")
    if section.kind in ("file", "serial") and not section.path:
        raise ConfigError(f"[[output]] kind {section.kind} needs path")


def open_port(section: OutputSection, stdout: TextIO | None = None) -> OutputPort:
    check_section(section)
    kinds = {"file": FilePort, "udp": UdpPort, "serial": SerialPort, "tcp_server": TcpServerPort,
             "iec450": Iec450Port}
    if section.kind == "stdout":
        return StreamPort(section, stdout or sys.stdout)
    return kinds[section.kind](section)


class Publisher:
    """All output ports with their schedules on the sensor time base."""

    def __init__(self, sections: tuple, stdout: TextIO | None = None) -> None:
        self.ports = [open_port(o, stdout) for o in sections]
        self.options = [PortOptions(o.talker, o.invalid_data, o.roll_definition, o.pashr_heave_positive)
                        for o in sections]
        self._next = [[math.nan, math.nan] for _ in sections]
        self._first = [[True, True] for _ in sections]
        self.emitted = 0          # telegram sets sent, all ports
        # per port: (telegrams, rate) at the port rate and at the low rate
        self._schedules = [tuple((names, rate) for names, rate in (
            (tuple(n for n in o.telegrams if n not in set(o.low_rate_telegrams)), o.rate_hz),
            (tuple(o.low_rate_telegrams), o.low_rate_hz))) for o in sections]

    MAX_CATCH_UP_S = 0.5      # behind by more (a stall), or time went back: restart the schedule

    def publish(self, s: Any, gyro_bias_b: tuple = (math.nan,) * 3) -> int:
        """Send every telegram that fell due up to the snapshot's time ``s.t``; returns how many sets.

        A block of samples makes up the sets that fell due within it (one block of the
        simulator); after a stall or a backward jump of the time base the schedule starts
        again at ``s.t`` rather than bursting. A quarter period of tolerance keeps a port
        at the sample rate from skipping a sample on rounding.
        """
        if not math.isfinite(s.t):
            return 0
        sent = 0
        for i, (port, opt) in enumerate(zip(self.ports, self.options)):
            for k, (names, rate) in enumerate(self._schedules[i]):
                if not names:
                    continue
                period, nxt = 1.0 / rate, self._next[i][k]
                if math.isnan(nxt) or not (s.t - self.MAX_CATCH_UP_S <= nxt <= s.t + self.MAX_CATCH_UP_S + period):
                    nxt = s.t
                while nxt <= s.t + 0.25 * period:
                    self._emit(i, k, port, names, s, opt, gyro_bias_b)
                    nxt += period
                    sent += 1
                self._next[i][k] = nxt
        self.emitted += sent
        return sent

    def _emit(self, i: int, k: int, port: OutputPort, names: tuple, s: Any, opt: PortOptions,
              bias: tuple) -> None:
        ctx = TelegramContext(bias, self._first[i][k])
        self._first[i][k] = False
        if isinstance(port, Iec450Port):
            port.utc = s.utc
        port.write(compose_telegrams(names, s, opt, ctx))

    def health(self) -> dict[str, Any]:
        return {p.describe(): p.health() for p in self.ports}

    def close(self) -> None:
        for p in self.ports:
            p.close()
