"""A second voice for agent 3 (run as a script, not collected by pytest): a thief holding
agent 3's certificate opens a session of its own beside the real agent 3 and speaks for
it, as the issue's attacker did.

    python second_voice.py --swarm S --id 3 [--lead 0.9] [--eps 1.0] [--speed 1.0] [zenoh options]

It declares agent 3's liveliness token, listens to every beacon, and 20 times a second
puts a beacon on agent 3's key that wins over the genuine one at every receiver: stamped
``--lead`` seconds after the genuine agent's latest (inside the receivers' future bound),
numbered one past it, placed ε + 1 m from the others' centroid and moved on at
``--speed`` m/s (so that the others, following it, are dragged along). It prints
``OPENED <time.monotonic()>`` once its session is up and ``SENT <n>`` when stopped
(SIGTERM).
"""

from __future__ import annotations

import argparse
import signal
import threading
import time

from rdv.comms import codec, keys
from rdv.comms.messages import Beacon
from rdv.comms.session import Bus, add_session_arguments, identity_of, options_from_args


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--swarm", required=True)
    ap.add_argument("--id", type=int, default=3)
    ap.add_argument("--lead", type=float, default=0.9, help="sim s ahead of the genuine stamp")
    ap.add_argument("--eps", type=float, default=1.0, help="the agents' ε, m")
    ap.add_argument("--speed", type=float, default=1.0, help="how fast the lure moves, m/s")
    add_session_arguments(ap)
    args = ap.parse_args()
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    lock = threading.Lock()
    latest: dict[int, Beacon] = {}

    def on_beacon(key: str, payload: bytes) -> None:
        try:
            b = codec.decode(payload, Beacon)
        except codec.DecodeError:
            return
        with lock:
            held = latest.get(b.src)
            if b.src == args.id and b.wall_ns == 0:
                return                                   # our own
            if held is None or (b.t, b.seq) > (held.t, held.seq):
                latest[b.src] = b

    me = args.id
    with Bus(options_from_args(args, identity_of("agent", args.swarm, [me]))) as bus:
        bus.subscribe(keys.beacons_all(args.swarm), on_beacon)
        bus.declare_token(keys.alive(args.swarm, me))
        pub = bus.publisher(keys.beacon(args.swarm, me))
        print(f"OPENED {time.monotonic():.6f}", flush=True)
        sent, t0 = 0, time.monotonic()
        while not stop.wait(0.05):                       # the thief's own rate, 20 Hz
            with lock:
                genuine = latest.get(me)
                others = [b.position for i, b in latest.items() if i != me]
            if genuine is None or not others:
                continue
            dim = len(genuine.position)
            centre = [sum(p[k] for p in others) / len(others) for k in range(dim)]
            off = args.eps + 1.0 + args.speed * (time.monotonic() - t0)
            lure = (centre[0] + off, *centre[1:])
            pub.put(codec.encode(Beacon(
                src=me, seq=genuine.seq + 1, t=genuine.t + args.lead, kind=genuine.kind,
                position=lure, velocity=(0.0,) * dim, heading=genuine.heading, wall_ns=0)))
            sent += 1
        print(f"SENT {sent}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
