"""A thief serves a fake hub on loopback with a stolen certificate: every client of the
swarm refuses it. Real processes, real mutual TLS: the hub is a Zenoh router of its own
(tests/integration/deploy/fake_hub.py), and the clients are the rdv commands themselves.

* With an agent certificate of a real ``rdv up`` run (taken from its private run
  directory): it is a client certificate (clientAuth only, no host names), so every
  client's TLS refuses it as a server; no session ever reaches the fake hub.
* With an agent certificate as an older rdv issued them (serverAuth and the loopback
  names), which passes TLS: every client refuses the hub by its common name, before it
  declares anything; and a client whose router is replaced by such a hub on the same
  port stops once its Zenoh reconnects there.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pki_support import legacy_certificate
from swarm_support import RDV, REPO, TEN, Procs, make_pki, scenario_text, wait_hub

from rdv.comms.session import free_tcp_port, loopback_endpoint

pytestmark = pytest.mark.integration
FAKE_HUB = Path(__file__).with_name("fake_hub.py")
OPEN_S = 30.0          # rdv.comms.session.Bus's open timeout: a client gives up after it


class FakeHub:
    """The fake hub process and the lines it printed (LINK, TOKEN, PUT)."""

    def __init__(self, swarm: str, cert: Path, key: Path, ca: Path, env: dict,
                 endpoint: str | None = None) -> None:
        self.endpoint = endpoint or loopback_endpoint(free_tcp_port(), "tls")
        self.lines: list[str] = []
        self.ready = threading.Event()
        self.proc = subprocess.Popen(
            [sys.executable, str(FAKE_HUB), "--swarm", swarm, "--listen", self.endpoint,
             "--cert", str(cert), "--key", str(key), "--ca", str(ca)], cwd=REPO, env=env,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        assert self.ready.wait(60), "the fake hub did not start:\n" + "\n".join(self.lines)

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())
            if line.startswith("LISTENING"):
                self.ready.set()

    def events(self, kind: str) -> list[str]:
        return [ln for ln in self.lines if ln.startswith(kind + " ")]

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)
        self._reader.join(timeout=10)


def client_commands(swarm: str, scn: Path, pki_dir: Path, hub: str, tmp: Path
                    ) -> dict[str, list[str]]:
    """Every kind of client of a swarm, pointed at ``hub`` with the swarm's credentials."""
    z = ["--connect", hub, "--no-multicast", "--pki", str(pki_dir)]
    return {
        "agent": ["agent", "--swarm", swarm, "--scenario", str(scn), "--id", "0", *z],
        "world": ["world", "--swarm", swarm, "--scenario", str(scn), *z],
        "monitor": ["monitor", "--swarm", swarm, "--rrd", str(tmp / "fake.rrd"), *z],
        "status": ["status", "--swarm", swarm, *z],
        "netem": ["netem", "--swarm", swarm, "--loss", "0.5", *z],
        "up": ["up", str(scn), "--swarm", swarm, "--agents", "0-4", "--mode", "client",
               "--no-monitor", *z],
    }


def run_clients(commands: dict[str, list[str]], env: dict) -> dict[str, tuple[int, str]]:
    """Run every client at once; each one's exit status and output."""
    procs = {name: subprocess.Popen([*RDV, *argv], cwd=REPO, env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True,
                                    start_new_session=True)
             for name, argv in commands.items()}
    out = {}
    for name, p in procs.items():
        try:
            text = p.communicate(timeout=OPEN_S + 90)[0]
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            text = p.communicate(timeout=10)[0] + "\n(killed: did not give up)"
        out[name] = (p.returncode, text)
    return out


def assert_all_refused(results: dict[str, tuple[int, str]], needle: str) -> None:
    for name, (code, text) in results.items():
        print(f"{name}: exit {code}: {text.strip().splitlines()[-1:]}")
        assert code not in (0, None), (name, code, text[-2000:])
        assert needle in text and "Traceback" not in text, (name, text[-2000:])


@pytest.mark.timeout(300)
def test_an_agent_certificate_of_a_real_run_cannot_serve_a_hub(tmp_path):
    swarm = f"fh-{os.getpid()}"
    scn = tmp_path / "ten.toml"
    scn.write_text(scenario_text(TEN).replace("speed = 0.0", "speed = 0.2"))
    env = dict(os.environ, XDG_RUNTIME_DIR=str(tmp_path))
    run_dir = tmp_path / "rdv" / swarm
    with (tmp_path / "up.log").open("w") as f:
        up = subprocess.Popen([*RDV, "up", str(scn), "--swarm", swarm, "--no-multicast",
                               "--no-monitor", "--timeout", "600"], cwd=REPO, stdout=f,
                              stderr=subprocess.STDOUT, start_new_session=True, env=env)
    fake = None
    try:
        wait_hub(run_dir, up, 60)
        # The thief's copy of agent 3's credentials, taken from the run directory.
        stolen = tmp_path / "stolen"
        stolen.mkdir(mode=0o700)
        for name in ("agent-3.crt", "agent-3.key", "ca.crt"):
            (stolen / name).write_bytes((run_dir / name).read_bytes())
        (stolen / "agent-3.key").chmod(0o600)
        fake = FakeHub(swarm, stolen / "agent-3.crt", stolen / "agent-3.key",
                       stolen / "ca.crt", env)
        results = run_clients(client_commands(swarm, scn, run_dir, fake.endpoint, tmp_path),
                              env)
    finally:
        if fake is not None:
            fake.stop()
        if up.poll() is None:
            os.killpg(up.pid, signal.SIGTERM)
        up.wait(timeout=30)
    assert_all_refused(results, "cannot open a Zenoh session")
    # Their TLS refused the certificate at the handshake: not one session reached it.
    assert fake.events("LINK") == [], fake.lines


@pytest.mark.timeout(300)
def test_a_server_certificate_of_another_role_is_refused_by_its_common_name(tmp_path):
    swarm = f"fh2-{os.getpid()}"
    pki_dir = make_pki(tmp_path / "pki", swarm, agent_groups=((0,), (1,), (2,), (3,), (4,)))
    legacy = legacy_certificate(pki_dir, f"rdv/{swarm}/agent/9", "agent-9")
    scn = tmp_path / "ten.toml"
    scn.write_text(scenario_text(TEN))
    env = dict(os.environ, XDG_RUNTIME_DIR=str(tmp_path))
    fake = FakeHub(swarm, legacy, legacy.with_suffix(".key"), pki_dir / "ca.crt", env)
    try:
        results = run_clients(client_commands(swarm, scn, pki_dir, fake.endpoint, tmp_path),
                              env)
    finally:
        fake.stop()
    assert_all_refused(results, f"its certificate is rdv/{swarm}/agent/9, not the swarm's "
                                f"router rdv/{swarm}/router")
    # They got through TLS (the certificate is a server's), then left before declaring
    # a token or putting a message.
    assert fake.events("LINK"), fake.lines
    assert fake.events("TOKEN") == [] and fake.events("PUT") == [], fake.lines


@pytest.mark.timeout(200)
def test_a_client_whose_router_is_replaced_by_a_fake_hub_stops(tmp_path):
    """The router goes and a fake hub takes its port: the client's Zenoh reconnects to it,
    and the client stops (as on SIGTERM) as soon as that link shows the hub's common name
    is not the router's. (Zenoh re-declares the client's subscriptions and token on the
    new link meanwhile: the TLS check, which refuses a client certificate as a server's,
    is the one that keeps a stolen agent certificate out.)"""
    swarm = f"fh3-{os.getpid()}"
    pki_dir = make_pki(tmp_path / "pki", swarm, agent_groups=((0,),))
    legacy = legacy_certificate(pki_dir, f"rdv/{swarm}/agent/9", "agent-9")
    procs = Procs(tmp_path)
    endpoint = loopback_endpoint(free_tcp_port(), "tls")
    fake = None
    try:
        procs.start("router", ["router", "--swarm", swarm, "--scenario", "ten", "--pki",
                               str(pki_dir), "--listen", endpoint, "--no-multicast"])
        procs.start("agent", ["agent", "--swarm", swarm, "--scenario", "ten", "--id", "0",
                              "--pki", str(pki_dir), "--connect", endpoint, "--no-multicast",
                              "-v"])
        wait_for(procs, "agent", "up in swarm", 60)
        procs.kill("router")
        fake = FakeHub(swarm, legacy, legacy.with_suffix(".key"), pki_dir / "ca.crt",
                       dict(os.environ), endpoint=endpoint)
        agent = procs.procs["agent"]
        agent.wait(timeout=60)
        procs.expected_dead.add("agent")
    finally:
        if fake is not None:
            fake.stop()
        procs.stop_all()
        procs.assert_none_left()
    text = procs.log("agent")
    assert agent.returncode == 0, text
    assert f"its certificate is rdv/{swarm}/agent/9, not the swarm's router" in text, text
    assert "stopping (SIGTERM)" in text, text


def wait_for(procs: Procs, name: str, text: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in procs.log(name):
        assert time.monotonic() < deadline, procs.tail()
        procs.check_running()
        time.sleep(0.05)   # polling a log file, bounded by the deadline
