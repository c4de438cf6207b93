"""A rogue process for the security tests (run as a script, not collected by pytest).

    python rogue.py --swarm S --connect tls/127.0.0.1:PORT --as ROLE [--pki DIR] [--duration S]

ROLE is who it pretends to be, with what it holds:

* ``none``: no certificate at all (a plain tcp/ session to the hub's port);
* ``other-ca``: a certificate of the right common name from a CA of its own (it trusts
  the swarm's CA, whose certificate is public, so the router is the one to refuse);
* ``monitor``: the run's monitor certificate (stolen), which may only read;
* ``agent3``: agent 3's certificate (stolen), which may write agent 3's keys only.

The first two print ``REFUSED <reason>`` if the session cannot open (and ``OPENED`` if it
can). The last two try every forgery on keys that are not theirs (phantom beacons, a
beacon as agent 4, commands, netem, clock, metrics), each stamped so the test can spot it
(position 1000 m, seq MARK_SEQ), for ``--duration`` wall seconds, and print ``SENT n``.
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

from rdv.comms import codec, keys, pki
from rdv.comms.identity import Identity
from rdv.comms.impairment import ImpairmentUpdate
from rdv.comms.messages import (
    TOOL_ID,
    WORLD_ID,
    Beacon,
    Clock,
    Command,
    Metrics,
    Netem,
    Rejections,
)
from rdv.comms.security import Security
from rdv.comms.session import CONTROL, Bus, SessionOptions

MARK_SEQ = 4_242_424
FAR = (1000.0, 1000.0)


def forgeries(swarm: str, seq: int, own: int | None) -> list[tuple[str, bytes]]:
    """(key, payload) of every forgery on keys the rogue does not own (``own``: the
    agent whose certificate it holds), each valid to the codec and marked."""
    t = 0.0
    out = []
    for i in (3, 4, 99):                       # phantom and impersonated beacons
        if i == own:
            continue
        out.append((keys.beacon(swarm, i), codec.encode(Beacon(
            src=i, seq=MARK_SEQ + seq, t=t, kind="single_integrator", position=FAR,
            velocity=(0.0, 0.0), heading=None, wall_ns=0))))
    out.append((keys.cmd(swarm, 5), codec.encode(Command(
        src=5, seq=MARK_SEQ + seq, t=t, kind="single_integrator", u=(50.0, 0.0),
        next_t=t + 0.1))))
    out.append((keys.netem(swarm), codec.encode(Netem(
        src=TOOL_ID, seq=MARK_SEQ + seq, t=t, nonce=MARK_SEQ, target=None, reset=False,
        update=ImpairmentUpdate(loss=1.0)))))
    out.append((keys.clock(swarm), codec.encode(Clock(
        src=WORLD_ID, seq=MARK_SEQ + seq, t=1e8, tick=MARK_SEQ, dt=0.01, speed=1.0, rate=1.0,
        wall_ns=0))))
    out.append((keys.metrics(swarm), codec.encode(Metrics(
        src=WORLD_ID, seq=MARK_SEQ + seq, t=1e8, alive=10, ids=tuple(range(10)),
        positions=tuple(FAR for _ in range(10)), travelled=(0.0,) * 10, diameter=0.0,
        dxm=0.0, eps=1.0, rejected=Rejections()))))
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--swarm", required=True)
    ap.add_argument("--connect", required=True)
    ap.add_argument("--as", dest="role", required=True,
                    choices=["none", "other-ca", "monitor", "agent3"])
    ap.add_argument("--pki", type=Path, default=None)
    ap.add_argument("--duration", type=float, default=10.0)
    args = ap.parse_args()
    port = args.connect.rpartition(":")[2]
    if args.role == "none":
        opts = SessionOptions(mode="client", connect=(f"tcp/127.0.0.1:{port}",),
                              multicast=False)
    elif args.role == "other-ca":
        d = Path(tempfile.mkdtemp()) / "pki"
        pki.init_ca(d, args.swarm)
        ident = Identity(args.swarm, "world")
        # It trusts the swarm's CA (a CA certificate is public) and presents its own.
        creds = dataclasses.replace(pki.issue(d, ident), ca=args.pki / "ca.crt")
        opts = SessionOptions(mode="client", connect=(args.connect,), multicast=False,
                              security=Security(creds, ident))
    else:
        ident = (Identity(args.swarm, "monitor") if args.role == "monitor"
                 else Identity.agent(args.swarm, 3))
        opts = SessionOptions(mode="client", connect=(args.connect,), multicast=False,
                              security=Security(pki.load_credentials(args.pki, ident), ident))
    try:
        bus = Bus(opts, open_timeout_s=3.0)
    except ConnectionError as err:
        print("REFUSED", str(err).splitlines()[0][:200], flush=True)
        return 0
    print("OPENED", flush=True)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    sent = 0
    end = time.monotonic() + args.duration
    seq = 0
    try:
        while time.monotonic() < end and not stop.is_set():
            for key, payload in forgeries(args.swarm, seq, 3 if args.role == "agent3" else None):
                bus.put(key, payload, CONTROL)
                sent += 1
            seq += 1
            stop.wait(0.05)        # the rogue's own send rate (20 Hz), not a synchronisation
    finally:
        bus.close()
    print("SENT", sent, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
