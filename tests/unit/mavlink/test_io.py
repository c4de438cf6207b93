"""The pymavlink adapter (rdv.mavlink.io): URLs, keys, robust decoding, signing.

Two endpoints talk over loopback UDP inside the test process.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest

from rdv.mavlink.io import MavEndpoint, mavlink, parse_signing_key, parse_url

pytestmark = [pytest.mark.unit, pytest.mark.timeout(20)]

KEY = bytes(range(32))


def test_parse_url_forms() -> None:
    u = parse_url("udpout:127.0.0.1:14550")
    assert (u.mode, u.host, u.port) == ("udpout", "127.0.0.1", 14550)
    assert parse_url("udp:0.0.0.0:14540").mode == "udpin"      # pymavlink's alias
    assert str(parse_url("udpin:localhost:5")) == "udpin:localhost:5"
    assert str(parse_url("tcp:127.0.0.1:5760")) == "tcp:127.0.0.1:5760"
    assert str(parse_url("tcpin:0.0.0.0:5760")) == "tcpin:0.0.0.0:5760"
    assert parse_url("tcpin:127.0.0.1:0").port == 0               # the kernel picks one
    # Serial: pymavlink's device (default baud), MAVProxy's DEVICE,BAUD and DEVICE:BAUD,
    # and serial:DEVICE:BAUD, which is how it prints.
    for text, baud in (("/dev/ttyAMA0", 57600), ("/dev/ttyAMA0,921600", 921600),
                       ("/dev/ttyAMA0:921600", 921600), ("serial:/dev/ttyAMA0:921600", 921600),
                       ("serial:/dev/ttyAMA0", 57600), ("/dev/serial/by-id/usb-X_Y-if00", 57600)):
        u = parse_url(text)
        assert (u.mode, u.baud, u.stream) == ("serial", baud, True), text
        assert parse_url(str(u)) == u
    assert parse_url("/dev/ttyUSB0,115200").device == "/dev/ttyUSB0"
    assert not parse_url("udpin:0.0.0.0:1").stream


@pytest.mark.parametrize("bad, says", [
    ("udpout:127.0.0.1", "udpout:HOST:PORT"), ("udpin::5", "missing host"),
    ("udpout:h:x", "integer"), ("udpout:h:70000", "1..65535"), ("udpout:h:0", "1..65535"),
    ("tcp:h:0", "1..65535"), ("udpbcast:1.2.3.4:5", "tcp:HOST:PORT"),
    ("COM3", "serial device"), ("ttyUSB0,57600", "serial device"),
    ("/dev/ttyUSB0,12345", "baud rate 12345 is not one of"),
    ("serial:dev/ttyUSB0", "absolute path"), ("/", "absolute path"),
    ("tcp:::1:5760", "tcp:HOST:PORT"), ("", "udpin:HOST:PORT")])
def test_bad_urls_are_one_line_naming_the_form(bad: str, says: str) -> None:
    with pytest.raises(ValueError) as err:
        parse_url(bad)
    assert says in str(err.value) and "\n" not in str(err.value)


def test_parse_signing_key() -> None:
    assert parse_signing_key("00" * 32) == bytes(32)
    assert parse_signing_key("0x" + "ab" * 32) == b"\xab" * 32
    for bad in ("abc", "zz" * 32, "00" * 31):
        with pytest.raises(ValueError):
            parse_signing_key(bad)


def drain(ep: MavEndpoint, want: int, timeout_s: float = 2.0) -> list[Any]:
    out: list[Any] = []
    deadline = time.monotonic() + timeout_s
    while len(out) < want and time.monotonic() < deadline:
        out += ep.recv(0.05)
    return out


@pytest.fixture
def pair() -> Iterator[tuple[MavEndpoint, MavEndpoint]]:
    server = MavEndpoint("udpin:127.0.0.1:0", source_system=1, source_component=1)
    port = server.local_address[1]
    client = MavEndpoint(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    yield server, client
    server.close()
    client.close()


def heartbeat(ep: MavEndpoint) -> Any:
    return ep.mav.heartbeat_encode(6, 8, 0, 0, 4, 3)


def test_udpin_answers_whoever_spoke(pair: tuple[MavEndpoint, MavEndpoint]) -> None:
    server, client = pair
    assert not server.send(heartbeat(server))            # nobody has spoken yet
    assert client.send(heartbeat(client))
    got = drain(server, 1)
    assert [m.get_type() for m in got] == ["HEARTBEAT"]
    assert got[0].get_srcSystem() == 255
    assert server.send(heartbeat(server))
    back = drain(client, 1)
    assert back and back[0].get_srcSystem() == 1


def test_a_message_its_fields_cannot_hold_is_counted_and_never_raises(
        pair: tuple[MavEndpoint, MavEndpoint]) -> None:
    """GLOBAL_POSITION_INT's vx is an int16 in cm/s: 400 m/s does not fit, and neither does
    a NaN in an int32. Packing raised struct.error in the sender; now it is dropped and
    counted, and the next message goes."""
    server, client = pair
    too_fast = client.mav.global_position_int_encode(0, 0, 0, 0, 0, 40_000, 0, 0, 0)
    assert not client.send(too_fast)
    assert not client.send(client.mav.global_position_int_encode(0, float("nan"), 0, 0, 0,
                                                                0, 0, 0, 0))
    assert client.counters.unencodable == 2
    assert client.send(heartbeat(client))
    assert [m.get_type() for m in drain(server, 1)] == ["HEARTBEAT"]


def test_garbage_is_counted_and_never_raises(pair: tuple[MavEndpoint, MavEndpoint]) -> None:
    server, client = pair
    good = heartbeat(client).pack(client.mav)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    unknown = bytearray(good)
    unknown[7:10] = (0x34, 0x12, 0x00)                     # an id the dialect lacks
    v1 = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(client.mav,
                                                                  force_mavlink1=True)
    for data in (b"\x00\x01garbage", bytes(bad_crc), good[:7], b"\xfd", b"\xfe\xff" * 300,
                 bytes(unknown), b"", bytes(range(256)) * 4):
        client.send_raw(data)
    client.send_raw(good + good)                          # two packets in one datagram
    client.send_raw(v1)                                   # MAVLink 1 is still decoded
    got = drain(server, 3)
    assert [m.get_type() for m in got] == ["HEARTBEAT"] * 3
    c = server.counters
    assert c.bad_data >= 3 and c.truncated >= 2
    assert c.messages == 3
    # A datagram's leftovers never swallow the next datagram.
    client.send_raw(b"\xfd\xff\x00\x00")
    client.send_raw(good)
    assert [m.get_type() for m in drain(server, 1)] == ["HEARTBEAT"]


def test_garbage_does_not_redirect_udpin_replies(pair: tuple[MavEndpoint, MavEndpoint]
                                                 ) -> None:
    server, client = pair
    client.send(heartbeat(client))
    drain(server, 1)
    peer = server.peer
    intruder = MavEndpoint(f"udpout:127.0.0.1:{server.local_address[1]}", source_system=9,
                           source_component=9)
    try:
        intruder.send_raw(b"\x00" * 40)
        deadline = time.monotonic() + 1.0
        while server.counters.bad_data == 0 and time.monotonic() < deadline:
            server.recv(0.05)
        assert server.counters.bad_data >= 1
        assert server.peer == peer
    finally:
        intruder.close()


def test_signing_rejects_unsigned_and_wrong_keys() -> None:
    server = MavEndpoint("udpin:127.0.0.1:0", source_system=1, source_component=1,
                         signing_key=KEY)
    port = server.local_address[1]
    signed = MavEndpoint(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190,
                         signing_key=KEY)
    unsigned = MavEndpoint(f"udpout:127.0.0.1:{port}", source_system=254,
                           source_component=190)
    wrong = MavEndpoint(f"udpout:127.0.0.1:{port}", source_system=253, source_component=190,
                        signing_key=bytes(32))
    try:
        unsigned.send(heartbeat(unsigned))
        wrong.send(heartbeat(wrong))
        signed.send(heartbeat(signed))
        got = drain(server, 1)
        got += server.recv(0.2)
        assert [m.get_srcSystem() for m in got] == [255]
        assert server.counters.unsigned_rejected == 1
        assert server.counters.bad_signature == 1
        # Only the signed sender became the peer; replies are signed and verify.
        assert server.send(heartbeat(server))
        back = drain(signed, 1)
        assert back and back[0].get_srcSystem() == 1 and back[0]._signed
    finally:
        for ep in (server, signed, unsigned, wrong):
            ep.close()


def _forged(genuine: MavEndpoint, msg_of: Any, timestamp: int, *, corrupt: bool) -> bytes:
    """A frame with the genuine sender's ids and link id, a chosen signing time stamp and
    (``corrupt``) a signature that does not verify: what an attacker who copied the ids
    off the wire can send without the key."""
    saved = genuine.mav.signing.timestamp
    genuine.mav.signing.timestamp = timestamp
    buf = bytearray(msg_of(genuine).pack(genuine.mav))
    genuine.mav.signing.timestamp = saved
    if corrupt:
        buf[-1] ^= 0xFF
    return bytes(buf)


@pytest.mark.parametrize("side", ["listener", "sender"])
def test_a_badly_signed_packet_cannot_lock_out_the_genuine_peer(side: str) -> None:
    """Both ends of a link (the bridge listens, the agent's link sends): a packet with the
    genuine peer's ids, a time stamp of 2^48 − 1 and a bad signature is refused and
    changes nothing, so the genuine peer's next packets are still accepted."""
    server = MavEndpoint("udpin:127.0.0.1:0", source_system=1, source_component=1,
                         signing_key=KEY)
    client = MavEndpoint(f"udpout:127.0.0.1:{server.local_address[1]}", source_system=255,
                         source_component=190, signing_key=KEY)
    attacker = MavEndpoint("udpin:127.0.0.1:0", source_system=99, source_component=99)
    try:
        client.send(heartbeat(client))
        assert drain(server, 1)
        server.send(heartbeat(server))
        assert drain(client, 1)
        victim, genuine = (server, client) if side == "listener" else (client, server)
        victim_addr = victim.local_address
        forged = _forged(genuine, heartbeat, 2**48 - 1, corrupt=True)
        attacker.transport.sock.sendto(forged, victim_addr)
        deadline = time.monotonic() + 1.0
        while victim.counters.bad_signature == 0 and time.monotonic() < deadline:
            victim.recv(0.05)
        assert victim.counters.bad_signature == 1
        assert max(victim.mav.signing.stream_timestamps.values()) < 2**48 - 1
        for _ in range(3):                        # the genuine peer is not locked out
            genuine.send(heartbeat(genuine))
            got = drain(victim, 1)
            assert got and got[0].get_srcSystem() == genuine.mav.srcSystem
        assert victim.counters.bad_signature == 1
    finally:
        for ep in (server, client, attacker):
            ep.close()


def test_replays_and_stale_new_streams_are_refused() -> None:
    """A captured genuine packet sent again is a replay (its time stamp is not greater than
    the stream's last); a new stream more than 60 s behind the receiver's time stamp is
    refused; a new stream within the window is accepted."""
    server = MavEndpoint("udpin:127.0.0.1:0", source_system=1, source_component=1,
                         signing_key=KEY)
    port = server.local_address[1]
    client = MavEndpoint(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190,
                         signing_key=KEY)
    other = MavEndpoint(f"udpout:127.0.0.1:{port}", source_system=254, source_component=190,
                        signing_key=KEY)
    try:
        frame = heartbeat(client).pack(client.mav)
        client.send_raw(frame)
        assert drain(server, 1)
        client.send_raw(frame)                              # the same frame again
        deadline = time.monotonic() + 1.0
        while server.counters.bad_signature == 0 and time.monotonic() < deadline:
            server.recv(0.05)
        assert server.counters.bad_signature == 1
        now = server.mav.signing.timestamp
        other.mav.signing.timestamp = now - 6_000_000 - 100    # > 60 s behind
        other.send(heartbeat(other))
        deadline = time.monotonic() + 1.0
        while server.counters.bad_signature == 1 and time.monotonic() < deadline:
            server.recv(0.05)
        assert server.counters.bad_signature == 2
        other.mav.signing.timestamp = now - 6_000_000 + 100_000  # within the window
        other.send(heartbeat(other))
        got = drain(server, 1)
        assert got and got[0].get_srcSystem() == 254
    finally:
        for ep in (server, client, other):
            ep.close()
