"""Several hosts, as the README describes them, on one machine: three network namespaces
made by the test, joined by veth links. The router runs in one (``rdv router`` with the
swarm's access control), the world and agents 0-4 in a second (``rdv up --agents 0-4``,
a client of the router), agents 5-9 in a third (one ``rdv agent --ids 5-9`` process on a
group certificate). Every link is mutual TLS with names verified (the router's
certificate names its two addresses); the credentials come from ``rdv pki``.

Skips with a one-line reason where namespaces cannot be made (not root, no iproute2).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from swarm_support import RDV, REPO, TEN, scenario_text

pytestmark = pytest.mark.integration

PORT = 7447


def _ip(*args: str, ns: str | None = None) -> subprocess.CompletedProcess:
    cmd = ["ip", *args] if ns is None else ["ip", "netns", "exec", ns, "ip", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=20)


class Hosts:
    """Namespaces ``<tag>r`` (router), ``<tag>a``, ``<tag>b``; veth pairs r↔a on
    10.77.<k>.0/30 and r↔b on 10.77.<k+1>.0/30 (k from the test's pid, so parallel runs
    do not collide)."""

    def __init__(self, tag: str) -> None:
        self.tag = tag
        k = 2 * (os.getpid() % 120) + 1
        self.nets = {"a": (f"10.77.{k}.1", f"10.77.{k}.2"),
                     "b": (f"10.77.{k + 1}.1", f"10.77.{k + 1}.2")}
        self.ns = {h: f"{tag}{h}" for h in ("r", "a", "b")}

    def __enter__(self) -> Hosts:
        for name in self.ns.values():
            r = _ip("netns", "add", name)
            if r.returncode != 0:
                self.__exit__()
                pytest.skip(f"cannot create network namespaces here: {r.stderr.strip()}")
            _ip("link", "set", "lo", "up", ns=name)
        for h, (router_ip, host_ip) in self.nets.items():
            rv, hv = f"{self.tag}r{h}", f"{self.tag}{h}r"
            for cmd in (["link", "add", rv, "type", "veth", "peer", "name", hv],
                        ["link", "set", rv, "netns", self.ns["r"]],
                        ["link", "set", hv, "netns", self.ns[h]]):
                r = _ip(*cmd)
                assert r.returncode == 0, r.stderr
            for ns, dev, ip in ((self.ns["r"], rv, router_ip), (self.ns[h], hv, host_ip)):
                assert _ip("addr", "add", f"{ip}/30", "dev", dev, ns=ns).returncode == 0
                assert _ip("link", "set", dev, "up", ns=ns).returncode == 0
        return self

    def __exit__(self, *exc: object) -> None:
        for name in self.ns.values():
            _ip("netns", "del", name)

    def run(self, host: str, args: list[str], log: Path) -> subprocess.Popen:
        with log.open("w") as f:
            return subprocess.Popen(["ip", "netns", "exec", self.ns[host], *RDV, *args],
                                    cwd=REPO, stdout=f, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, start_new_session=True)


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)


def _pki(d: Path, swarm: str, router_hosts: list[str]) -> None:
    for argv in (["init", str(d), "--swarm", swarm],
                 ["issue", str(d), "--role", "router", "--host", *router_hosts],
                 ["issue", str(d), "--role", "world"],
                 ["issue", str(d), "--role", "monitor"],
                 ["issue", str(d), "--role", "agent", "--ids", "0-4"],
                 ["issue", str(d), "--role", "agent", "--ids", "5-9", "--group"]):
        r = subprocess.run([*RDV, "pki", *argv], cwd=REPO, capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 0, r.stderr


@pytest.mark.timeout(300)
def test_three_hosts_over_tls_with_access_control_converge(tmp_path):
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2's ip")
    swarm = f"mh{os.getpid()}"
    scn = tmp_path / "ten.toml"
    scn.write_text(scenario_text(TEN))
    pki_dir = tmp_path / "pki"
    procs: list[subprocess.Popen] = []
    with Hosts(f"rdv{os.getpid() % 100000}") as hosts:
        ra, rb = hosts.nets["a"][0], hosts.nets["b"][0]
        _pki(pki_dir, swarm, [ra, rb])
        try:
            router = hosts.run("r", ["router", "--swarm", swarm, "--scenario", str(scn),
                                     "--agent-group", "5-9", "--listen",
                                     f"tls/0.0.0.0:{PORT}", "--no-multicast", "--pki",
                                     str(pki_dir)], tmp_path / "router.log")
            procs.append(router)
            deadline = time.monotonic() + 60
            while "router ready" not in (tmp_path / "router.log").read_text():
                assert router.poll() is None, (tmp_path / "router.log").read_text()
                assert time.monotonic() < deadline, "the router did not come up"
                time.sleep(0.05)    # polling its log for the ready line, bounded
            summary = tmp_path / "up.json"
            up = hosts.run("a", ["up", str(scn), "--swarm", swarm, "--agents", "0-4",
                                 "--mode", "client", "--connect", f"tls/{ra}:{PORT}",
                                 "--no-multicast", "--no-monitor", "--pki", str(pki_dir),
                                 "--json", str(summary), "--timeout", "200"],
                           tmp_path / "up.log")
            procs.append(up)
            procs.append(hosts.run("b", ["agent", "--swarm", swarm, "--scenario", str(scn),
                                         "--ids", "5-9", "--connect", f"tls/{rb}:{PORT}",
                                         "--no-multicast", "--pki", str(pki_dir)],
                                   tmp_path / "b.log"))
            up.wait(timeout=240)
        finally:
            for p in reversed(procs):
                _stop(p)
        logs = "\n".join(f"--- {p.name} ---\n{p.read_text()[-2500:]}"
                         for p in sorted(tmp_path.glob("*.log")))
        assert up.returncode == 0, logs
        s = json.loads(summary.read_text())
        assert s["converged"] and s["alive"] == 10, logs
        assert {int(i) for i in s["agents"]} == set(range(10))
        # Host B's agents were heard on host A only through the router's TLS links.
        assert all(s["agents"][str(i)]["received"] > 0 for i in range(5)), s["agents"]
