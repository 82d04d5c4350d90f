"""Input transports on this machine only: UDP unicast and loopback multicast, TCP client and server, files."""
from __future__ import annotations

import socket
import time
from pathlib import Path

from seapath.io.transports import FileReader, TcpClientReader, TcpServerReader, UdpReader

LINE = b"$INHDT,123.45,T*14\r\n"


def collect(reader, n_bytes: int, timeout: float = 3.0) -> bytes:
    got = b""
    t0 = time.monotonic()
    while len(got) < n_bytes and time.monotonic() - t0 < timeout:
        got += b"".join(c.data for c in reader.drain())
        time.sleep(0.01)
    return got


def test_udp_unicast_datagrams_with_receive_times() -> None:
    r = UdpReader("u", "127.0.0.1", 0)
    r.start()
    assert r.bound.wait(2.0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        t0 = time.monotonic()
        for _ in range(5):
            tx.sendto(LINE, ("127.0.0.1", r.port))
        time.sleep(0.2)
    chunks = r.drain()
    r.stop()
    assert [c.data for c in chunks] == [LINE] * 5
    assert all(t0 <= c.t_rx <= t0 + 1.0 for c in chunks) and r.counters["chunks"] == 5


def test_udp_multicast_on_the_loopback_interface() -> None:
    group, port = "239.192.0.4", 0
    r = UdpReader("m", "", 0, group=group, interface="127.0.0.1")
    r.start()
    assert r.bound.wait(2.0)
    port = r.port
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
        tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)       # never leaves this host
        tx.sendto(b"UdPbC\x00\\s:IN0001,n:42*31\\" + LINE, (group, port))
        got = collect(r, 10)
    r.stop()
    assert got.endswith(LINE) and got.startswith(b"UdPbC\x00")


def test_tcp_client_reads_and_reconnects() -> None:
    srv = socket.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]
    r = TcpClientReader("c", "127.0.0.1", port, reconnect_s=0.1)
    r.start()
    for k in range(2):                                   # serve, hang up, serve again
        conn, _ = srv.accept()
        conn.sendall(LINE * 3)
        assert collect(r, 3 * len(LINE)) == LINE * 3
        conn.close()
    r.stop()
    srv.close()
    assert r.counters["connects"] == 2 and r.counters["disconnects"] >= 1


def test_tcp_server_takes_several_senders() -> None:
    r = TcpServerReader("s", "127.0.0.1", 0)
    r.start()
    assert r.bound.wait(2.0)
    senders = [socket.create_connection(("127.0.0.1", r.port)) for _ in range(3)]
    for s in senders:
        s.sendall(LINE)
    got = collect(r, 3 * len(LINE))
    for s in senders:
        s.close()
    r.stop()
    assert got == LINE * 3 and r.counters["clients"] == 3


def test_file_input_reads_to_the_end_and_blocks_instead_of_dropping(tmp_path: Path) -> None:
    path = tmp_path / "capture.bin"
    blob = bytes(range(256)) * 400
    path.write_bytes(blob)
    r = FileReader("f", str(path), chunk_bytes=1000, queue_chunks=16)
    r.start()
    got = b""
    while not (r.finished.is_set() and r.queue.empty()):
        got += b"".join(c.data for c in r.drain())
        time.sleep(0.005)
    r.stop()
    assert got == blob and r.counters["dropped_chunks"] == 0


def test_full_queue_drops_new_chunks_and_counts_them() -> None:
    r = UdpReader("q", "127.0.0.1", 0, queue_chunks=16)
    for _ in range(20):
        r.put(b"x")
    assert r.queue.qsize() == 16 and r.counters["dropped_chunks"] == 4 and r.counters["dropped_bytes"] == 4


def test_a_udp_reader_drops_datagrams_its_protocol_cannot_have_and_counts_them() -> None:
    """Junk on a port dies in the reader thread (a flood of it starved the 200 Hz loop)."""
    from seapath.io.imu_frame import SYNC, ImuFrameEncoder, datagram_is_frames
    from seapath.io.nmea_frame import datagram_is_sentences
    frame = ImuFrameEncoder().encode(1.0, (0.0, 0.0, 0.0), (0.0, 0.0, -0.049))
    assert datagram_is_frames(frame) and datagram_is_frames(frame * 3)
    assert not datagram_is_frames(frame[:-1]) and not datagram_is_frames(frame + b"x")
    assert not datagram_is_frames((SYNC + bytes(60)) * 20) and not datagram_is_frames(b"")
    assert datagram_is_sentences(LINE) and datagram_is_sentences(b"UdPbC\0\\s:GP0001*5B\\" + LINE)
    assert not datagram_is_sentences(frame) and not datagram_is_sentences(b"\x00\xff junk")
    r = UdpReader("u", "127.0.0.1", 0, accept=datagram_is_sentences)
    r.start()
    assert r.bound.wait(2.0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        for data in (LINE, frame, b"\x17" * 100, LINE):
            tx.sendto(data, ("127.0.0.1", r.port))
    got = collect(r, 2 * len(LINE))
    r.stop()
    assert got == LINE * 2
    assert r.counters["rejected_datagrams"] == 2 and r.counters["rejected_bytes"] == len(frame) + 100


def test_drain_takes_a_byte_budget_and_leaves_the_rest_queued() -> None:
    r = UdpReader("q", "127.0.0.1", 0)
    for k in range(10):
        r.put(bytes([k]) * 1000)
    first = r.drain(max_bytes=4096)
    assert [c.data[0] for c in first] == [0, 1, 2, 3]
    assert [c.data[0] for c in r.drain(max_bytes=10)] == [4]             # at least one chunk
    assert [c.data[0] for c in r.drain()] == [5, 6, 7, 8, 9]
