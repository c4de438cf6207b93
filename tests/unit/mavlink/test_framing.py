"""The stream framer (rdv.mavlink.framing): whole MAVLink packets out of a byte stream.

The packets are real pymavlink encodings (the dialect the endpoint decodes with); the
framer is checked against them and against the endpoint that decodes what it cuts.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rdv.mavlink.framing import MAX_PACKET_LEN, StreamFramer, x25_crc
from rdv.mavlink.io import MavEndpoint, mavlink, message_info
from rdv.mavlink.transports import LinkCounters

pytestmark = [pytest.mark.unit, pytest.mark.timeout(60)]

KEY = bytes(range(32))


def encoder(sysid: int = 1, key: bytes | None = None) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, sysid, 1)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = 1_000_000
    return mav


def packets(mav: mavlink.MAVLink) -> list[bytes]:
    """A heartbeat, a position (a long payload), a status text whose payload holds both
    start bytes, and a MAVLink 1 heartbeat."""
    out = [mav.heartbeat_encode(1, 3, 81, 6, 4, 3).pack(mav),
           mav.global_position_int_encode(1234, 474000000, 85000000, 400000, 1000, 10,
                                          -20, 3, 9000).pack(mav),
           mav.statustext_encode(6, b"\xfd\xfe start bytes \xfd inside").pack(mav)]
    v1 = encoder(mav.srcSystem)
    out.append(v1.heartbeat_encode(1, 3, 81, 6, 4, 3).pack(v1, force_mavlink1=True))
    assert out[-1][0] == 0xFE
    return out


def framer() -> tuple[StreamFramer, LinkCounters]:
    c = LinkCounters()
    return StreamFramer(message_info, c), c


def test_crc_is_mavlinks() -> None:
    from pymavlink.generator.mavcrc import x25crc

    data = bytes(range(256)) * 3
    assert x25_crc(data) == x25crc(data).crc
    assert x25_crc(b"") == 0xFFFF


def test_whole_packets_come_out_whole() -> None:
    pkts = packets(encoder())
    f, c = framer()
    assert f.feed(b"".join(pkts)) == pkts
    assert (c.bad_data, c.truncated, f.pending) == (0, 0, 0)


def test_a_packet_split_at_any_byte_carries_over() -> None:
    """Every cut of the stream in two, and one byte per read: nothing lost, nothing
    early, and what waits between reads is exactly the cut packet's first part."""
    pkts = packets(encoder())
    stream = b"".join(pkts)
    for k in range(len(stream) + 1):
        f, c = framer()
        first = f.feed(stream[:k])
        assert first == [p for p, end in zip(pkts, _ends(pkts), strict=True) if end <= k]
        assert f.pending == k - sum(len(p) for p in first)
        assert first + f.feed(stream[k:]) == pkts, k
        assert c.bad_data == 0
    f, c = framer()
    got = [p for b in stream for p in f.feed(bytes([b]))]
    assert got == pkts and c.bad_data == 0


def _ends(pkts: list[bytes]) -> list[int]:
    ends, total = [], 0
    for p in pkts:
        total += len(p)
        ends.append(total)
    return ends


def test_garbage_between_packets_resynchronises_at_the_next_valid_start() -> None:
    """Noise with start bytes in it, a packet cut short (its tail lost on the line) and a
    packet with a bad CRC sit between good packets: every good packet is found, and each
    run of dropped bytes counts once."""
    pkts = packets(encoder())
    cut = pkts[1][:15]                               # a start, a header, part of a payload
    bad_crc = bytearray(pkts[0])
    bad_crc[-1] ^= 0x55
    noise = b"\x00\xfd\x09\x00\xfe\x01\x02\xfd"
    stream = (noise + pkts[0] + cut + pkts[1] + bytes(bad_crc) + pkts[2] + noise + pkts[3]
              + noise)
    f, c = framer()
    got = f.feed(stream)
    # The trailing noise ends in a start byte that may yet begin a packet: it is held.
    assert got == pkts and f.pending <= len(noise)
    assert c.bad_data == 5                          # noise, cut, bad CRC, noise, noise
    assert f.feed(bytes(MAX_PACKET_LEN)) == [] and f.pending == 0


def test_a_false_start_does_not_swallow_the_packet_behind_it() -> None:
    """A 0xFD whose made-up header claims a heartbeat (a length it may have) directly
    before a genuine packet: the framer waits for the claimed length, finds the CRC wrong,
    and looks again from the next byte, where the genuine packet starts."""
    pkt = packets(encoder())[1]
    false_start = bytes([0xFD, 9, 0, 0, 7, 1, 1, 0, 0, 0])   # HEARTBEAT, 9 bytes
    f, c = framer()
    assert f.feed(false_start + pkt) == [pkt]
    assert c.bad_data == 1


def test_unknown_ids_bad_lengths_and_flags_are_not_packet_starts() -> None:
    """An id the dialect lacks cannot be CRC-checked (garbage, as the C library treats
    it); a length beyond the message's payload or an unknown incompatibility flag is not a
    MAVLink 2 header: each is dropped at once, without waiting for the bytes it claims."""
    hb = packets(encoder())[0]
    unknown = bytearray(hb)
    unknown[7:10] = (0x34, 0x12, 0x00)
    too_long = bytearray(hb)
    too_long[1] = 200
    flagged = bytearray(hb)
    flagged[2] = 0x02
    for bad in (unknown, too_long, flagged):
        f, c = framer()
        assert f.feed(bytes(bad[:10])) == [] and f.pending == 0, bad
        assert f.feed(bytes(bad[10:]) + hb) == [hb] and c.bad_data == 1


def test_a_stream_that_ends_mid_packet_counts_it_truncated() -> None:
    pkt = packets(encoder())[1]
    f, c = framer()
    assert f.feed(pkt[:20]) == [] and f.pending == 20
    f.reset()
    assert (c.truncated, f.pending) == (1, 0)
    assert f.feed(pkt[20:] + pkt) == [pkt]           # the new stream starts afresh
    f.reset()
    assert c.truncated == 1                          # nothing was pending


def test_signed_packets_on_a_stream_are_checked_whole_by_the_endpoint() -> None:
    """Signed packets (13 signature bytes beyond the CRC) cut at every byte come out whole
    and verify; one with a bad signature, split the same way, is refused and changes no
    signing state, so the genuine sender's next packet is accepted; an unsigned one is
    refused on a signed link."""
    ep = MavEndpoint("udpin:127.0.0.1:0", source_system=2, source_component=1,
                     signing_key=KEY)
    try:
        sender = encoder(1, KEY)
        sender.signing.timestamp = ep.mav.signing.timestamp     # a sender of the same time
        good = [sender.heartbeat_encode(1, 3, 81, 6, 4, 3).pack(sender) for _ in range(3)]
        forged = bytearray(sender.heartbeat_encode(1, 3, 81, 6, 4, 3).pack(sender))
        forged[-1] ^= 0xFF
        forged[-7] = 0xFF                              # its time stamp far ahead
        unsigned = packets(encoder(1))[0]
        stream = good[0] + bytes(forged) + unsigned + good[1] + good[2]
        f, fc = framer()
        cut = [p for k in range(0, len(stream), 5) for p in f.feed(stream[k:k + 5])]
        assert cut == [good[0], bytes(forged), unsigned, good[1], good[2]]
        assert fc.bad_data == 0
        out: list = []
        for p in cut:
            ep._decode_datagram(p, out)
        assert [m.get_type() for m in out] == ["HEARTBEAT"] * 3
        assert all(m._signed for m in out)
        assert (ep.counters.bad_signature, ep.counters.unsigned_rejected) == (1, 1)
    finally:
        ep.close()


STREAM = settings(derandomize=True, max_examples=200, deadline=None, database=None)


@STREAM
@given(garbage=st.lists(st.binary(max_size=40), min_size=5, max_size=5),
       cuts=st.lists(st.integers(0, 400), max_size=12))
def test_any_garbage_and_any_cuts_lose_no_good_packet(garbage: list[bytes],
                                                      cuts: list[int]) -> None:
    """Random bytes (start bytes included) between the packets and the stream cut
    anywhere: every packet comes out once, in order, once enough bytes follow to settle
    the last false start; the framer never holds more than one packet's worth."""
    pkts = packets(encoder())
    stream = b"".join(g + p for g, p in zip(garbage, pkts, strict=False)) + garbage[-1]
    stream += bytes(MAX_PACKET_LEN)                  # settles any false start at the end
    f, _ = framer()
    got: list[bytes] = []
    last = 0
    for k in [*sorted({min(c, len(stream)) for c in cuts}), len(stream)]:
        got += f.feed(stream[last:k])
        assert f.pending < MAX_PACKET_LEN
        last = k
    assert got == pkts
