"""Benchmark of MAVLink decoding over a byte stream against datagrams, side by side.

    .venv/bin/python bench/bench_mavlink_stream.py            # the figures in the README
    .venv/bin/python bench/bench_mavlink_stream.py --quick    # a smoke run

The same packets (a telemetry mix as an ArduPlane sends it: HEARTBEAT, ATTITUDE,
GLOBAL_POSITION_INT, VFR_HUD, SYS_STATUS, a STATUSTEXT; signed or not) are decoded by one
``rdv.mavlink.io.MavEndpoint``:

* **datagram**: each packet as one UDP datagram (``_decode_datagram``), what UDP costs;
* **stream**: the packets as one byte stream read in 4 KB pieces, cut by the framer
  (``rdv.mavlink.framing.StreamFramer``) and then decoded the same way: what TCP and
  serial cost;
* **stream + noise**: the same with 10 % of the bytes random noise (start bytes included)
  between packets, which the framer drops and resynchronises after.

In-process, no sockets: the cost of the code, not of the kernel. Figures are the median
over ``--repeats`` batches of µs per packet, the batches of each kind interleaved, and the
ratio stream / datagram; the machine's load average is printed beside them.
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import time

from rdv.mavlink.framing import StreamFramer
from rdv.mavlink.io import MavEndpoint, mavlink, message_info
from rdv.mavlink.transports import LinkCounters

KEY = bytes(range(32))


def telemetry(n: int, signed: bool) -> list[bytes]:
    mav = mavlink.MAVLink(None, 1, 1)
    if signed:
        mav.signing.secret_key = KEY
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
    makers = [
        lambda k: mav.heartbeat_encode(1, 3, 89, 15, 4, 3),
        lambda k: mav.attitude_encode(k, 0.1, 0.02, 1.5, 0.01, 0.0, 0.1),
        lambda k: mav.global_position_int_encode(k, 474000000 + k, 85000000, 400000, 100000,
                                                 1200, 300, -5, 9000),
        lambda k: mav.vfr_hud_encode(25.0, 24.0, 90, 55, 400.0, 0.1),
        lambda k: mav.sys_status_encode(0, 0, 0, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0),
        lambda k: mav.statustext_encode(6, b"GUIDED, repositioning"),
    ]
    return [makers[k % len(makers)](k).pack(mav) for k in range(n)]


def endpoint(signed: bool) -> MavEndpoint:
    return MavEndpoint("udpin:127.0.0.1:0", source_system=2, source_component=1,
                       signing_key=KEY if signed else None)


def run_datagrams(ep: MavEndpoint, packets: list[bytes]) -> int:
    out: list = []
    for p in packets:
        ep._decode_datagram(p, out)
    return len(out)


def run_stream(ep: MavEndpoint, stream: bytes) -> int:
    framer = StreamFramer(message_info, LinkCounters())
    out: list = []
    for k in range(0, len(stream), 4096):
        for p in framer.feed(stream[k:k + 4096]):
            ep._decode_datagram(p, out)
    return len(out)


def noisy(packets: list[bytes], fraction: float, rng: random.Random) -> bytes:
    parts = []
    for p in packets:
        n = int(len(p) * fraction / (1 - fraction))
        parts.append(bytes(rng.getrandbits(8) for _ in range(n)))
        parts.append(p)
    return b"".join(parts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--packets", type=int, default=6000)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--quick", action="store_true", help="a smoke run")
    args = ap.parse_args()
    if args.quick:
        args.packets, args.repeats = 600, 3
    rng = random.Random(1)
    print(f"bench_mavlink_stream: {args.packets} packets, median of {args.repeats}; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'packets':<9} {'datagram µs':>12} {'stream µs':>10} {'ratio':>6} "
          f"{'+10% noise µs':>14} {'ratio':>6}")
    for signed in (False, True):
        packets = telemetry(args.packets, signed)
        stream = b"".join(packets)
        dirty = noisy(packets, 0.10, rng)
        times: dict[str, list[float]] = {"datagram": [], "stream": [], "noise": []}
        for _ in range(args.repeats):
            for kind, fn, data in (("datagram", run_datagrams, packets),
                                   ("stream", run_stream, stream),
                                   ("noise", run_stream, dirty)):
                ep = endpoint(signed)               # fresh signing state per batch
                t0 = time.perf_counter()
                got = fn(ep, data)
                times[kind].append((time.perf_counter() - t0) / args.packets * 1e6)
                ep.close()
                if got != args.packets:                 # noise costs no packet
                    raise SystemExit(f"{kind}: decoded {got} of {args.packets}")
        med = {k: statistics.median(v) for k, v in times.items()}
        print(f"{'signed' if signed else 'unsigned':<9} {med['datagram']:>12.1f} "
              f"{med['stream']:>10.1f} {med['stream'] / med['datagram']:>6.2f} "
              f"{med['noise']:>14.1f} {med['noise'] / med['datagram']:>6.2f}")
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
