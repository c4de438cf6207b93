"""MAVLink over byte streams (rdv.mavlink.streams through rdv.mavlink.io.MavEndpoint):
``tcp:``, ``tcpin:`` and serial ports, on real loopback sockets and a real pseudo-terminal
inside the test process.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import socket
import time
import tty
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from rdv.comms.session import free_tcp_port
from rdv.mavlink import streams
from rdv.mavlink.framing import StreamFramer
from rdv.mavlink.io import MavEndpoint, mavlink, message_info
from rdv.mavlink.transports import LinkCounters

pytestmark = [pytest.mark.unit, pytest.mark.timeout(60)]


def heartbeat(ep: MavEndpoint) -> Any:
    return ep.mav.heartbeat_encode(6, 8, 0, 0, 4, 3)


def raw_heartbeat(sysid: int = 9) -> bytes:
    mav = mavlink.MAVLink(None, sysid, 1)
    return mav.heartbeat_encode(1, 3, 81, 6, 4, 3).pack(mav)


def until(pred: Callable[[], Any], step: Callable[[], Any], timeout_s: float = 5.0) -> Any:
    """Call ``step`` until ``pred()`` is true (returned) or the deadline (None)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        step()
        got = pred()
        if got:
            return got
    return None


def collect(ep: MavEndpoint, want: int, timeout_s: float = 5.0) -> list[Any]:
    out: list[Any] = []
    until(lambda: len(out) >= want, lambda: out.extend(ep.recv(0.05)), timeout_s)
    return out


@pytest.fixture
def tcp_pair() -> Iterator[tuple[MavEndpoint, MavEndpoint]]:
    server = MavEndpoint("tcpin:127.0.0.1:0", source_system=1, source_component=1)
    port = server.local_address[1]
    client = MavEndpoint(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
    yield server, client
    client.close()
    server.close()


def accept(listener: socket.socket, ep: MavEndpoint) -> socket.socket:
    """The next connection to ``listener``, polling ``ep`` meanwhile (it connects, and
    reconnects, only as it is polled)."""
    listener.setblocking(False)
    got: list[socket.socket] = []

    def step() -> None:
        ep.recv(0.02)
        with contextlib.suppress(BlockingIOError):
            got.append(listener.accept()[0])
    assert until(lambda: got, step), "no connection"
    got[0].setblocking(True)
    got[0].settimeout(5)
    return got[0]


def connect(server: MavEndpoint, client: MavEndpoint) -> None:
    assert until(lambda: server.peer is not None and client.peer is not None,
                 lambda: (server.recv(0.02), client.recv(0.02))), "no connection"


def test_tcp_client_and_tcpin_server_talk_both_ways(tcp_pair) -> None:
    server, client = tcp_pair
    connect(server, client)
    assert server.describe() == f"tcpin:127.0.0.1:{server.local_address[1]}"
    for _ in range(3):
        assert client.send(heartbeat(client))
    got = collect(server, 3)
    assert [m.get_srcSystem() for m in got] == [255] * 3
    assert server.send(heartbeat(server), server.reply_address(got[0]))
    back = collect(client, 1)
    assert back and back[0].get_srcSystem() == 1
    assert server.counters.connections == client.counters.connections == 1
    assert server.counters.dropped == client.counters.dropped == 0


def test_bytes_split_across_writes_and_noise_on_tcp() -> None:
    """A raw client writes packets cut in pieces, with noise between them: the endpoint
    gets every packet, and a partial packet waits across polls (recv(0) in between)."""
    server = MavEndpoint("tcpin:127.0.0.1:0", source_system=1, source_component=1)
    raw = socket.create_connection(server.local_address, timeout=5)
    try:
        pkt = raw_heartbeat()
        stream = pkt + b"\xfd\x00garbage\xfe" + pkt + pkt
        got: list[Any] = []
        for k in range(0, len(stream), 7):
            raw.sendall(stream[k:k + 7])                   # read on its own before the next
            assert until(lambda k=k: server.counters.bytes_received >= min(k + 7, len(stream)),
                         lambda: got.extend(server.recv(0.01)))
        got += collect(server, 3 - len(got))
        assert [m.get_type() for m in got] == ["HEARTBEAT"] * 3
        assert server.counters.bad_data == 1
    finally:
        raw.close()
        server.close()


def test_tcp_client_started_before_its_server_connects_once_it_listens() -> None:
    """An autopilot still booting refuses the connection: the client keeps trying (with
    back-off) and connects when the port opens, as a companion must."""
    port = free_tcp_port()
    client = MavEndpoint(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
    server = None
    try:
        assert client.recv(0.3) == [] and client.peer is None
        assert not client.send(heartbeat(client))           # nowhere to send yet
        server = MavEndpoint(f"tcpin:127.0.0.1:{port}", source_system=1, source_component=1)
        connect(server, client)
        assert client.send(heartbeat(client)) and collect(server, 1)
        assert client.counters.connections == 1 and client.counters.send_errors == 0
    finally:
        client.close()
        if server is not None:
            server.close()


def test_a_dropped_tcp_connection_is_reconnected() -> None:
    """The server's end goes (an autopilot reboot) with half a packet in flight: the
    client counts the loss and the truncated packet, reconnects, and talks again."""
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    client = MavEndpoint(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
    try:
        first = accept(listener, client)
        first.sendall(raw_heartbeat() + raw_heartbeat()[:8])
        assert len(collect(client, 1)) == 1
        first.close()                                        # gone, mid-packet
        assert until(lambda: client.counters.connection_losses == 1,
                     lambda: client.recv(0.05))
        assert client.counters.truncated == 1
        second = accept(listener, client)                    # the client came back
        assert until(lambda: client.counters.connections == 2, lambda: client.recv(0.05))
        second.sendall(raw_heartbeat(7))
        got = collect(client, 1)
        assert got and got[0].get_srcSystem() == 7
        assert client.send(heartbeat(client))
        assert second.recv(100)[:1] == b"\xfd"
        second.close()
    finally:
        client.close()
        listener.close()


def test_tcpin_serves_one_client_and_a_newcomer_replaces_a_gone_one() -> None:
    server = MavEndpoint("tcpin:127.0.0.1:0", source_system=1, source_component=1)
    a = MavEndpoint(f"tcp:127.0.0.1:{server.local_address[1]}", source_system=200,
                    source_component=190)
    b = None
    try:
        connect(server, a)
        a.send(heartbeat(a))
        assert collect(server, 1)
        b = MavEndpoint(f"tcp:127.0.0.1:{server.local_address[1]}", source_system=201,
                        source_component=190)
        assert until(lambda: server.counters.clients_refused >= 1,
                     lambda: (server.recv(0.02), b.recv(0.02)))
        assert server.counters.connections == 1                # a still holds the link
        a.close()                                              # a is gone
        assert until(lambda: server.counters.connections == 2,
                     lambda: (server.recv(0.02), b.recv(0.02)), timeout_s=10)
        b.send(heartbeat(b))
        got = collect(server, 1)
        assert got and got[0].get_srcSystem() == 201
    finally:
        for ep in (a, b, server):
            if ep is not None:
                ep.close()


def test_a_client_that_sends_nothing_accepted_loses_the_slot(monkeypatch) -> None:
    """A squatter that connects and sends only garbage (or packets that fail the signature
    check) cannot hold a tcpin link: once it has sent nothing accepted for STALE_CLIENT_S,
    the next newcomer replaces it."""
    monkeypatch.setattr(streams, "STALE_CLIENT_S", 0.5)
    server = MavEndpoint("tcpin:127.0.0.1:0", source_system=1, source_component=1)
    squatter = socket.create_connection(server.local_address, timeout=5)
    genuine = None
    try:
        squatter.sendall(b"\xfd" + bytes(40))
        assert until(lambda: server.counters.connections == 1, lambda: server.recv(0.02))
        t0 = time.monotonic()
        genuine = MavEndpoint(f"tcp:127.0.0.1:{server.local_address[1]}",
                              source_system=201, source_component=190)
        assert until(lambda: server.counters.connections == 2,
                     lambda: (server.recv(0.02), genuine.recv(0.02)))
        assert time.monotonic() - t0 >= 0.4            # not before the squatter was stale
        genuine.send(heartbeat(genuine))
        got = collect(server, 1)
        assert got and got[0].get_srcSystem() == 201
        assert server.counters.connection_losses == 1
    finally:
        squatter.close()
        if genuine is not None:
            genuine.close()
        server.close()


def test_a_full_send_buffer_sheds_whole_packets() -> None:
    """A peer that stops reading: the kernel's buffers and then the endpoint's fill, and
    further packets are refused whole (send_errors), so what the peer reads when it
    resumes is whole packets only."""
    listener = socket.socket()
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)   # small kernel buffers
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    client = MavEndpoint(f"tcp:127.0.0.1:{listener.getsockname()[1]}", source_system=255,
                         source_component=190)
    try:
        peer = accept(listener, client)
        assert until(lambda: client.peer is not None, lambda: client.recv(0.02))
        client.transport.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
        msg = client.mav.statustext_encode(6, b"x" * 50)
        sent = 0
        for _ in range(200_000):
            if not client.send(msg):
                break
            sent += 1
        assert client.counters.send_errors == 1 and sent > 0
        peer.setblocking(False)
        counters = LinkCounters()
        framer = StreamFramer(message_info, counters)
        packets = 0
        deadline = time.monotonic() + 20
        while packets < sent and time.monotonic() < deadline:
            client.recv(0.0)                                    # flushes what waits
            with contextlib.suppress(BlockingIOError):
                packets += len(framer.feed(peer.recv(65536)))
        assert packets == sent and counters.bad_data == 0
        peer.close()
    finally:
        client.close()
        listener.close()


# ---------------------------------------------------------------------------- serial


@pytest.fixture
def pty() -> Iterator[tuple[int, str]]:
    """A pseudo-terminal: (the master fd the test drives, the slave's path). The test
    keeps a raw slave fd open, so the pair lives while the endpoint reopens."""
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    yield master, os.ttyname(slave)
    os.close(master)
    os.close(slave)


def read_master(master: int, timeout_s: float = 5.0) -> bytes:
    """What the endpoint wrote to its end of the pseudo-terminal (b"" by the deadline)."""
    readable, _, _ = select.select([master], [], [], timeout_s)
    return os.read(master, 4096) if readable else b""


def test_serial_port_over_a_pseudo_terminal(pty) -> None:
    master, path = pty
    ep = MavEndpoint(f"{path},921600", source_system=255, source_component=190)
    try:
        assert ep.describe() == f"serial:{path}:921600" and ep.peer == path
        pkt = raw_heartbeat(3)
        for k in range(0, 2 * len(pkt), 5):                # two packets, 5 bytes a write
            os.write(master, (pkt + pkt)[k:k + 5])
        got = collect(ep, 2)
        assert [m.get_srcSystem() for m in got] == [3, 3]
        assert ep.send(heartbeat(ep))
        out = read_master(master)
        assert mavlink.MAVLink(None).parse_buffer(out)[0].get_srcSystem() == 255
        with pytest.raises(OSError) as busy:                 # exclusive: one opener
            MavEndpoint(path, source_system=255, source_component=190)
        assert busy.value.errno == errno.EBUSY
    finally:
        ep.close()
    MavEndpoint(path, source_system=255, source_component=190).close()   # free again


def test_serial_errors_at_start_are_oserrors_naming_the_cause(tmp_path) -> None:
    with pytest.raises(OSError) as missing:
        MavEndpoint(str(tmp_path / "ttyNONE"), source_system=255, source_component=190)
    assert missing.value.errno == errno.ENOENT
    with pytest.raises(OSError) as not_tty:
        MavEndpoint("/dev/null", source_system=255, source_component=190)
    assert "not a serial port" in str(not_tty.value)


def new_pty() -> tuple[int, int]:
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    return master, slave


def test_a_serial_port_that_fails_is_reopened(tmp_path) -> None:
    """The device is a symlink, as udev's /dev/serial/by-id/... is to a USB adapter: the
    adapter goes (its pseudo-terminal closes: reads fail), the link counts the loss and
    keeps trying to reopen the path; the adapter comes back (the link points to a new
    pseudo-terminal) and the endpoint reopens it and talks again."""
    link = tmp_path / "usb-ArduPilot-if00"
    master, slave = new_pty()
    os.symlink(os.ttyname(slave), link)
    ep = MavEndpoint(f"{link},115200", source_system=255, source_component=190)
    fds = [master, slave]
    try:
        os.write(master, raw_heartbeat(3))
        assert collect(ep, 1)
        os.close(master)                                     # unplugged
        os.close(slave)
        fds = []
        assert until(lambda: ep.counters.connection_losses == 1, lambda: ep.recv(0.05))
        assert ep.peer is None and not ep.send(heartbeat(ep))
        assert ep.recv(0.5) == [] and ep.counters.connections == 1   # retrying, failing
        master, slave = new_pty()                            # plugged in again
        fds = [master, slave]
        tmp = tmp_path / "new-link"
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, link)
        assert until(lambda: ep.counters.connections == 2, lambda: ep.recv(0.05))
        os.write(master, raw_heartbeat(4))
        got = collect(ep, 1)
        assert got and got[0].get_srcSystem() == 4
        assert ep.send(heartbeat(ep)) and read_master(master)[:1] == b"\xfd"
    finally:
        ep.close()
        for fd in fds:
            os.close(fd)
