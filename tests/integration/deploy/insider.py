"""An insider for the integration tests (not a test module): a process that publishes on
one agent's own keys (``agent/<id>/**``, all that agent's certificate would allow with
access control) nothing but malformed messages, until it is stopped. With TLS it holds
that agent's own certificate, as a thief of it would.

    python tests/integration/deploy/insider.py --swarm S --id 3 --rate 10 [zenoh options]

Every round, on the agent's beacon, command, links and status keys: bytes that are not
msgpack, nesting a hundred thousand deep, a beacon whose ``kind`` is a msgpack array
(once a TypeError that killed every agent), NaN and ±inf, an array of 10,000 floats,
messages stamped t = 1e9, messages of other schema versions (and another build's
envelope), and well-formed messages that name another sender (``src`` 4). Its session
takes the ordinary rdv Zenoh options, so the certificate of the agent it impersonates
plugs in with the session's own TLS flags.
"""

from __future__ import annotations

import argparse
import math
import signal
import time

import msgpack

from rdv.comms import codec, keys
from rdv.comms.impairment import ImpairmentConfig
from rdv.comms.messages import AgentStatus, Beacon, Command, Links, Rejections
from rdv.comms.session import Bus, add_session_arguments, identity_of, options_from_args


def valid(i: int, src: int, t: float) -> dict[str, bytes]:
    """Well-formed messages from ``src`` stamped ``t`` (for agent ``i``'s keys)."""
    return {
        "beacon": codec.encode(Beacon(src=src, seq=0, t=t, kind="single_integrator",
                                      position=(15.0, 15.0), velocity=(0.0, 0.0), heading=None,
                                      wall_ns=0)),
        "cmd": codec.encode(Command(src=src, seq=0, t=t, kind="single_integrator",
                                    u=(50.0, 0.0), next_t=t)),
        "links": codec.encode(Links(src=src, seq=0, t=t, neighbours=(0,), guidance=(1.0, 0.0))),
        "status": codec.encode(AgentStatus(
            src=src, seq=0, t=t, kind="single_integrator", sent=0, received=0, dropped_loss=0,
            dropped_range=0, rejected=0, outdated=0, expired=0, missed_beacons=0,
            missed_odometry=0, table=(), neighbours=(), latency_p50_ms=None,
            latency_p99_ms=None, impairment=ImpairmentConfig(), netem_nonce=0, final=False,
            rejections=Rejections(), stale_s=2.0, rate_hz=10.0)),
    }


def malformed(i: int, src_other: int) -> dict[str, list[bytes]]:
    """For each of agent ``i``'s keys, the malformed payloads of one round."""
    out: dict[str, list[bytes]] = {}
    good = valid(i, i, 1.0)
    far = valid(i, i, 1e9)
    other = valid(i, src_other, 1.0)
    for leaf, payload in good.items():
        d = msgpack.unpackb(payload)
        name, _, version = d["T"].partition("/")
        vector = "position" if "position" in d else ("u" if "u" in d else None)
        bad = [b"\xc1not msgpack", b"\x91" * 100_000, msgpack.packb([1, 2, 3]),
               msgpack.packb({**d, "kind": [1]}) if "kind" in d else b"\xff",
               msgpack.packb({**d, "T": f"{name}/{int(version) + 1}"}),
               msgpack.packb({**d, "T": name, "v": int(version) - 1}),
               msgpack.packb({**d, "t": math.nan}),
               msgpack.packb({**d, "t": math.inf}),
               far[leaf], other[leaf]]
        if vector is not None:
            bad += [msgpack.packb({**d, vector: [math.nan, 0.0]}),
                    msgpack.packb({**d, vector: [0.5] * 10_000})]
        out[leaf] = bad
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--swarm", required=True)
    ap.add_argument("--id", type=int, required=True, help="the agent whose keys it uses")
    ap.add_argument("--rate", type=float, default=10.0, help="rounds per wall second")
    add_session_arguments(ap)
    args = ap.parse_args()
    stop = {"now": False}
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.update(now=True))
    rounds = malformed(args.id, args.id + 1)
    key_of = {"beacon": keys.beacon, "cmd": keys.cmd, "links": keys.links,
              "status": keys.status}
    sent = 0
    # With TLS it presents agent <id>'s own certificate (stolen: from --pki DIR, or the
    # local run of the swarm), so the router's access control lets it write agent <id>'s
    # keys, and nothing else.
    with Bus(options_from_args(args, identity_of("agent", args.swarm, [args.id]))) as bus:
        print(f"insider: publishing on {keys.owned_prefix(args.swarm, 'agent', args.id)}",
              flush=True)
        while not stop["now"]:
            for leaf, payloads in rounds.items():
                key = key_of[leaf](args.swarm, args.id)
                for p in payloads:
                    bus.put(key, p)
                    sent += 1
            time.sleep(1.0 / args.rate)    # pacing the publisher, not a synchronisation
    print(f"insider: sent {sent} malformed messages", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
