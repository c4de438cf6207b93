"""A fake hub for the identity tests (run as a script, not collected by pytest): a Zenoh
router on loopback that serves with a stolen certificate (an agent's, say) instead of the
swarm router's, and reports whoever reaches it.

    python fake_hub.py --swarm S --listen tls/127.0.0.1:PORT --cert F --key F --ca F

It prints ``LISTENING`` once up, then one line per event: ``LINK <common name>`` for
each session that got through the TLS handshake (the client's certificate), ``TOKEN
<key>`` for each liveliness token declared to it and ``PUT <key>`` for each message put
to it under ``rdv/<swarm>/``; and ``STOPPED`` on SIGTERM. A client that refuses the
hub leaves no LINK (its TLS refused the certificate) or no TOKEN and PUT (it refused the
hub's common name before declaring anything).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from rdv.comms import keys
from rdv.comms.identity import Credentials, Identity
from rdv.comms.security import Security
from rdv.comms.session import Bus, SessionOptions


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--swarm", required=True)
    ap.add_argument("--listen", required=True)
    ap.add_argument("--cert", type=Path, required=True)
    ap.add_argument("--key", type=Path, required=True)
    ap.add_argument("--ca", type=Path, required=True)
    args = ap.parse_args()
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    # Security's identity only names the session's swarm; the certificate is whatever
    # the thief holds (no access control: a fake hub lets everything through).
    sec = Security(Credentials(ca=args.ca, cert=args.cert, key=args.key),
                   Identity(args.swarm, "router"))
    bus = Bus(SessionOptions(mode="router", listen=(args.listen,), multicast=False,
                             security=sec))
    lock = threading.Lock()

    def say(line: str) -> None:
        with lock:
            print(line, flush=True)

    root = f"{keys.root(args.swarm)}/**"
    bus.subscribe_links(lambda zid, name, opened: say(f"LINK {name}") if opened else None)
    bus.subscribe_liveliness(root, lambda key, alive: say(f"TOKEN {key}") if alive else None)
    bus.subscribe(root, lambda key, payload: say(f"PUT {key}"))
    say("LISTENING")
    stop.wait()
    bus.close()
    say("STOPPED")
    return 0


if __name__ == "__main__":
    sys.exit(main())
