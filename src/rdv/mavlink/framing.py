"""Cutting MAVLink packets out of a byte stream (TCP, a serial port). No pymavlink.

A datagram carries whole packets; a byte stream does not: a read may end inside a packet,
a serial line may carry noise, and a start byte (0xFD for MAVLink 2, 0xFE for MAVLink 1)
may occur inside garbage or inside another packet's payload. :class:`StreamFramer` takes
the bytes as they come and returns each packet whole, once it has all of it:

* a packet split across reads is held until its last byte arrives, however many reads
  (or polls) that takes: a partial packet is never dropped while its stream lasts;
* a candidate packet is accepted only if its message id is one the dialect knows, its
  length fits that message (MAVLink 2 trims trailing zeros, so ≤ the full payload), its
  incompatibility flags are known (only signing, 0x01) and its CRC (CRC-16/MCRF4XX with the
  message's CRC extra, as ``mavlink_helpers.h: mavlink_frame_char_buffer`` computes it)
  is right. Anything else was not a packet start: **one** byte is dropped and the search
  goes on from the next byte, so a genuine packet that follows a false start (a 0xFD in
  noise, a cut-off packet) is still found. (The MAVLink C library returns to idle after a
  bad CRC without looking again at the bytes it consumed, so a false start can swallow the
  packet after it; here it cannot.)
* A message id the dialect lacks cannot be checked (no CRC extra), so on a stream it is
  garbage (``bad_data``), as it is for the C library (CRC extra 0, a bad CRC).
* A false start whose header claims up to a full packet holds the bytes after it until
  that many have come (at most 280), then they are searched again: nothing is lost, but a
  packet behind noise on a quiet link can come that much later.

The signature of a signed packet is not the framer's business: it returns the packet with
its 13 signature bytes, and the endpoint checks them (:func:`rdv.mavlink.io.check_signature`)
before any signing state changes.

Counters (the endpoint's :class:`rdv.mavlink.transports.LinkCounters`): ``bad_data`` counts
runs of dropped bytes (a run ends at the next good packet), ``truncated`` a partial packet
left when the stream ends (:meth:`StreamFramer.reset`, on a dropped connection).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["MAGIC_V1", "MAGIC_V2", "MAX_PACKET_LEN", "StreamFramer", "x25_crc"]

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
_HEADER_V1 = 6                  # magic, len, seq, sysid, compid, msgid
_HEADER_V2 = 10                 # magic, len, incompat, compat, seq, sysid, compid, msgid×3
_CRC_LEN = 2
_SIGNATURE_LEN = 13             # link id, 48-bit time stamp, 48-bit signature
_IFLAG_SIGNED = 0x01            # the only incompatibility flag MAVLink 2 defines
MAX_PACKET_LEN = _HEADER_V2 + 255 + _CRC_LEN + _SIGNATURE_LEN


def _crc_table() -> tuple[int, ...]:
    """crc_accumulate's step for each value of (byte ^ crc) & 0xFF."""
    table = []
    for t in range(256):
        t = (t ^ (t << 4)) & 0xFF
        table.append(((t << 8) ^ (t << 3) ^ (t >> 4)) & 0xFFFF)
    return tuple(table)


_TABLE = _crc_table()


def x25_crc(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX ("X.25" in MAVLink's sources): ``crc_accumulate`` over ``data``."""
    table = _TABLE
    for b in data:
        crc = (crc >> 8) ^ table[(b ^ crc) & 0xFF]
    return crc


# What the framer needs of a message id: (CRC extra, the full payload length), or None
# for an id the dialect lacks.
MessageInfo = Callable[[int], "tuple[int, int] | None"]


class StreamFramer:
    """Whole MAVLink packets out of a byte stream (see the module docstring)."""

    def __init__(self, message_info: MessageInfo, counters: Any) -> None:
        self._info = message_info
        self.counters = counters
        self._buf = bytearray()
        self._in_garbage = False

    @property
    def pending(self) -> int:
        """Bytes held: the start of a packet still arriving."""
        return len(self._buf)

    def reset(self) -> None:
        """The stream ended (a dropped connection, a reopened port): a partial packet
        left is counted ``truncated`` and forgotten; the next bytes start afresh."""
        if self._buf:
            self.counters.truncated += 1
        self._buf.clear()
        self._in_garbage = False

    def feed(self, data: bytes) -> list[bytes]:
        """The packets completed by ``data`` (in order), each whole."""
        buf = self._buf
        buf += data
        out: list[bytes] = []
        i = 0
        n = len(buf)
        while i < n:
            start = self._next_start(buf, i)
            if start > i:
                self._drop()
            if start < 0:
                i = n
                break
            i = start
            size = self._packet_size(buf, i, n)
            if size == 0:                   # not all of it yet: keep it for the next read
                break
            if size < 0:                    # not a packet start: drop the byte, look again
                self._drop()
                i += 1
                continue
            out.append(bytes(buf[i:i + size]))
            self._in_garbage = False
            i += size
        del buf[:i]
        return out

    def _drop(self) -> None:
        if not self._in_garbage:
            self._in_garbage = True
            self.counters.bad_data += 1

    @staticmethod
    def _next_start(buf: bytearray, i: int) -> int:
        v2 = buf.find(MAGIC_V2, i)
        v1 = buf.find(MAGIC_V1, i)
        if v1 < 0 or 0 <= v2 < v1:
            return v2
        return v1

    def _packet_size(self, buf: bytearray, i: int, n: int) -> int:
        """The length of the packet starting at ``buf[i]`` if it is whole and good, 0 if
        it may be but has not all arrived, −1 if it is not a packet."""
        if buf[i] == MAGIC_V2:
            header = _HEADER_V2
            if n - i < header:
                return 0
            length, iflags = buf[i + 1], buf[i + 2]
            if iflags & ~_IFLAG_SIGNED:
                return -1
            msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
            size = header + length + _CRC_LEN + (_SIGNATURE_LEN if iflags & _IFLAG_SIGNED
                                                 else 0)
        else:
            header = _HEADER_V1
            if n - i < header:
                return 0
            length, msgid = buf[i + 1], buf[i + 5]
            size = header + length + _CRC_LEN
        info = self._info(msgid)
        if info is None or length > info[1]:
            return -1
        if n - i < size:
            return 0
        end = i + header + length
        with memoryview(buf) as view:
            crc = x25_crc(view[i + 1:end])
        crc = x25_crc((info[0],), crc)
        if crc != buf[end] | (buf[end + 1] << 8):
            return -1
        return size
