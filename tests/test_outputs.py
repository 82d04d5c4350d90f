"""Output ports on this machine only: UDP, TCP server with a slow client, IEC 61162-450 loopback multicast,
serial through a pty, schedules and per-port counters."""
from __future__ import annotations

import calendar
import os
import socket
import struct
import time

from seapath.config import OutputSection
from seapath.io import iec450
from seapath.io.transports import serial_pair
from seapath.io.ports import SerialPort, TcpServerPort, UdpPort
from seapath.outputs.publisher import Publisher, open_output
from seapath.service.processor import Snapshot

UTC = float(calendar.timegm((2024, 5, 14, 12, 34, 56)))
HDT = b"$INHDT,123.45,T*14\r\n"


def test_udp_port_sends_one_datagram_per_telegram() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(1.0)
        port = UdpPort(OutputSection(kind="udp", address="127.0.0.1", port=rx.getsockname()[1]))
        port.write([HDT, b"$PSXN,20,0,0,0,0*3B\r\n"])
        assert rx.recv(100) == HDT and rx.recv(100).startswith(b"$PSXN,20")
        assert (port.sent, port.dropped) == (2, 0)
        port.close()
    b = UdpPort(OutputSection(kind="udp", broadcast=True, port=9))
    assert b.sock.getsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST) == 1      # set, nothing sent
    b.close()


def test_tcp_server_many_clients_slow_one_dropped_others_never_stall() -> None:
    port = TcpServerPort(OutputSection(kind="tcp_server", address="127.0.0.1", port=0,
                                       client_buffer_bytes=16384))
    readers = [socket.create_connection(("127.0.0.1", port.port)) for _ in range(3)]
    slow = socket.create_connection(("127.0.0.1", port.port))
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)                   # never reads
    for r in readers:
        r.setblocking(False)
    batch = [b"$PSXN,23,2.50,-1.25,123.45,0.32*14\r\n"] * 10   # 360 bytes per write
    per_write = sum(len(t) for t in batch)
    received = [0] * 3
    worst, dropped_at = 0.0, None
    for k in range(2000):                                                       # 720 kB per client
        t = time.perf_counter()
        port.write(batch)
        worst = max(worst, time.perf_counter() - t)
        for i, r in enumerate(readers):
            try:
                while True:
                    data = r.recv(65536)
                    if not data:
                        break
                    received[i] += len(data)
            except BlockingIOError:
                pass
        if dropped_at is None and port.clients_dropped:
            dropped_at = (k + 1) * per_write
    time.sleep(0.05)
    port.write([])
    for i, r in enumerate(readers):
        try:
            while True:
                data = r.recv(65536)
                if not data:
                    break
                received[i] += len(data)
        except BlockingIOError:
            pass
    print(f"slow client dropped after {dropped_at} bytes; slowest write {worst * 1e3:.2f} ms; "
          f"fast clients received {received}")
    assert port.clients_dropped == 1 and len(port.clients) == 3 and port.clients_accepted == 4
    assert received == [2000 * per_write] * 3                    # the fast clients got every byte
    assert worst < 0.05 and port.health()["clients_dropped"] == 1
    for s in (*readers, slow):
        s.close()
    port.close()


def _join(group: iec450.Group) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind((group.address, group.port))
    s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                 struct.pack("4s4s", socket.inet_aton(group.address), socket.inet_aton("127.0.0.1")))
    s.settimeout(1.0)
    return s


def test_iec450_multicast_on_loopback_with_tag_blocks_and_groups() -> None:
    navd, prop = _join(iec450.GROUPS["NAVD"]), _join(iec450.GROUPS["PROP"])
    sec = OutputSection(kind="iec450", telegrams=("HDT", "PSXN23"), rate_hz=1.0, multicast_interface="127.0.0.1",
                        multicast_ttl=0, sfi="IN0007")
    pub = Publisher((sec,))
    s = Snapshot(t=10.0, heading=1.0, heading_known=True, roll=0.01, pitch=0.02, heave=0.1, status="NOMINAL",
                 utc=UTC)
    pub.publish(s)
    s.t = 11.0
    pub.publish(s)
    got_navd = [navd.recv(200) for _ in range(2)]
    got_prop = prop.recv(200)
    tags, text = iec450.parse(got_navd[1])
    assert tags == {"s": "IN0007", "n": "2", "c": str(int(UTC))} and text.startswith("$INHDT,57.30,T")
    assert got_navd[0].startswith(b"UdPbC\x00\\s:IN0007,n:1,c:1715690096*")
    assert iec450.parse(got_prop)[0]["n"] == "1" and b"$PSXN,23" in got_prop
    assert pub.ports[0].sock.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL) == 0
    assert pub.health()["iec450 via 127.0.0.1"]["sent"] == 4
    pub.close()
    navd.close()
    prop.close()


def test_serial_output_through_a_pty() -> None:
    master, slave, path = serial_pair()
    port = SerialPort(OutputSection(kind="serial", path=path, baud=4800))
    port.write([HDT] * 3)
    got = b""
    t0 = time.monotonic()
    while len(got) < 3 * len(HDT) and time.monotonic() - t0 < 3.0:
        try:
            got += os.read(master, 1000)
        except BlockingIOError:
            pass
    port.close()
    os.close(master)
    os.close(slave)
    assert got == HDT * 3 and (port.sent, port.dropped) == (3, 0)


def test_publisher_rates_low_rate_list_and_restart_event(tmp_path) -> None:
    sec = OutputSection(kind="file", path=str(tmp_path / "o.txt"), telegrams=("PSXN21", "PSXN23", "GGA", "ZDA"),
                        rate_hz=10.0, low_rate_telegrams=("GGA", "ZDA"), low_rate_hz=1.0)
    pub = Publisher((sec,))
    s = Snapshot(utc=UTC)
    for k in range(2001):                                   # 10 s of snapshots at 200 Hz
        s.t = 100.0 + k * 0.005
        pub.publish(s)
    pub.close()
    text = (tmp_path / "o.txt").read_bytes().decode("ascii")
    assert text.count("$PSXN,23") == 101 and text.count("$INGGA") == 11 and text.count("$INZDA") == 11
    assert text.count("$PSXN,21,1") == 1 and text.startswith("$PSXN,21,1*27\r\n")


def test_open_output_rejects_binary_on_iec450_and_unknown_names() -> None:
    import pytest
    from seapath.config import ConfigError
    with pytest.raises(ConfigError, match="NMEA sentences only"):
        open_output(OutputSection(kind="iec450", telegrams=("EM3000",)))
    with pytest.raises(ConfigError, match="unknown NOPE"):
        open_output(OutputSection(telegrams=("NOPE",)))
