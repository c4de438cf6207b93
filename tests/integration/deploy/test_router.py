"""``rdv router`` counts the sessions connected to it: real clients connect and leave, over
plain TCP and over mutual TLS, and its log says how many are connected after each change
(from Zenoh's transport events, not a periodic poll that a short run never reaches)."""

from __future__ import annotations

import re
import secrets
import time

import pytest
from swarm_support import Procs, make_pki, security_of

from rdv.comms.identity import Identity
from rdv.comms.session import Bus, SessionOptions, free_tcp_port, loopback_endpoint

pytestmark = pytest.mark.integration


def counts(log: str) -> list[int]:
    return [int(n) for n in re.findall(r"(\d+) sessions? connected", log)]


def wait_count(procs: Procs, n: int, seen: int, timeout_s: float = 60.0) -> int:
    """Wait for the router's next count lines until one says ``n``; how many lines now."""
    deadline = time.monotonic() + timeout_s
    while True:
        c = counts(procs.log("router"))
        if n in c[seen:]:
            return len(c)
        if time.monotonic() > deadline:
            raise AssertionError(f"the router never said {n} sessions connected (said "
                                 f"{c})\n{procs.tail()}")
        procs.check_running()
        time.sleep(0.05)   # polling a log file, bounded by the deadline


@pytest.mark.timeout(180)
@pytest.mark.parametrize("secure", [False, True], ids=["tcp", "tls"])
def test_router_logs_how_many_sessions_are_connected(tmp_path, secure):
    swarm = f"rt-{secrets.token_hex(4)}"
    port = free_tcp_port()
    pki_dir = make_pki(tmp_path / "pki", swarm) if secure else None
    endpoint = loopback_endpoint(port, "tls" if secure else "tcp")
    args = ["router", "--listen", endpoint, "--no-multicast", "--log-level", "INFO"]
    args += ["--swarm", swarm, "--scenario", "ten", "--pki", str(pki_dir)] if secure else \
        ["--insecure"]
    procs = Procs(tmp_path)
    clients: list[Bus] = []

    def connect(role: str, mode: str = "client") -> Bus:
        b = Bus(SessionOptions(mode=mode, connect=(endpoint,), multicast=False,
                               security=security_of(pki_dir, Identity(swarm, role))))
        clients.append(b)
        return b

    try:
        procs.start("router", args)
        deadline = time.monotonic() + 60
        while "router ready" not in procs.log("router"):
            assert time.monotonic() < deadline, procs.tail()
            procs.check_running()
            time.sleep(0.05)   # polling a log file, bounded by the deadline
        seen = 0
        connect("monitor")
        seen = wait_count(procs, 1, seen)
        connect("operator")
        connect("world")
        seen = wait_count(procs, 3, seen)
        clients.pop(0).close()
        seen = wait_count(procs, 2, seen)
        while clients:
            clients.pop().close()
        wait_count(procs, 0, seen)
    finally:
        for b in clients:
            b.close()
        procs.stop_all()
        procs.assert_none_left()


@pytest.mark.timeout(120)
def test_insecure_router_listens_on_the_network_when_told_and_says_what_it_exposes(tmp_path):
    """``--insecure`` and a non-loopback ``--listen`` together (two explicit choices): the
    router listens there, as its help and the README say, with a warning line naming the
    exposure (``--insecure`` alone listens on loopback: tests/unit/deploy)."""
    port = free_tcp_port()
    procs = Procs(tmp_path)
    try:
        procs.start("router", ["router", "--insecure", "--listen", f"tcp/0.0.0.0:{port}",
                               "--no-multicast", "--log-level", "INFO"])
        deadline = time.monotonic() + 60
        while "router ready" not in procs.log("router"):
            assert time.monotonic() < deadline, procs.tail()
            procs.check_running()
            time.sleep(0.05)   # polling a log file, bounded by the deadline
        text = procs.log("router")
        assert f"INSECURE ON THE NETWORK (--insecure --listen tcp/0.0.0.0:{port})" in text
        assert f"listening on tcp/0.0.0.0:{port}" in text
        b = Bus(SessionOptions(mode="client", connect=(loopback_endpoint(port, "tcp"),),
                               multicast=False))
        wait_count(procs, 1, 0)                    # a client reached it
        b.close()
    finally:
        procs.stop_all()
        procs.assert_none_left()
