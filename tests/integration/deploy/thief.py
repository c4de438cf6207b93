"""A thief of one agent's certificate for the integration tests (not a test module): it
commands that agent's body with valid commands on the agent's own ``cmd`` key (all its
certificate allows with access control), as fast as the world's clock goes, until it is
stopped; with ``--token`` it also holds the agent's liveliness token, so the world keeps
the body after the real agent's process is gone.

    python tests/integration/deploy/thief.py --swarm S --id 3 --u 1e6 1e6 [--token] [zenoh options]

Each command is stamped with the newest world clock it heard (never ahead of the world,
which would be refused) and says its next command is far off (so the world never waits
for it in lockstep). It prints ``thief: commanding <key>`` once its session is up, and
``thief: sent N commands`` when stopped.
"""

from __future__ import annotations

import argparse
import signal
import threading
import time

from rdv.comms import codec, keys
from rdv.comms.messages import Clock, Command
from rdv.comms.session import CONTROL, Bus, add_session_arguments, identity_of, options_from_args


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--swarm", required=True)
    ap.add_argument("--id", type=int, required=True, help="the agent whose keys it uses")
    ap.add_argument("--kind", default="single_integrator")
    ap.add_argument("--u", type=float, nargs="+", required=True, help="the command it sends")
    ap.add_argument("--rate", type=float, default=200.0, help="commands per wall second")
    ap.add_argument("--token", action="store_true", help="hold the agent's liveliness token")
    add_session_arguments(ap)
    args = ap.parse_args()
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    clock: dict[str, float] = {"t": 0.0}

    def on_clock(key: str, payload: bytes) -> None:
        try:
            c = codec.decode(payload, Clock)
        except codec.DecodeError:
            return
        clock["t"] = max(clock["t"], c.t)

    sent = 0
    key = keys.cmd(args.swarm, args.id)
    with Bus(options_from_args(args, identity_of("agent", args.swarm, [args.id]))) as bus:
        bus.subscribe(keys.clock(args.swarm), on_clock)
        if args.token:
            bus.declare_token(keys.alive(args.swarm, args.id))
        pub = bus.publisher(key, CONTROL)
        print(f"thief: commanding {key}", flush=True)
        while not stop.is_set():
            t = clock["t"]
            pub.put(codec.encode(Command(src=args.id, seq=sent, t=t, kind=args.kind,
                                         u=tuple(args.u), next_t=t + 1e6)))
            sent += 1
            time.sleep(1.0 / args.rate)    # pacing the publisher, not a synchronisation
    print(f"thief: sent {sent} commands", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
