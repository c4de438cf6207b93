"""A secure swarm against rogues: real processes, real mutual TLS, the router's access
control. ``rdv up`` makes its own CA; rogues (tests/integration/deploy/rogue.py, each its own
process) try to join without a certificate, with another CA's, and with the run's own
monitor and agent-3 certificates (as if stolen) to forge what those may not write."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import Delaunay
from swarm_support import RDV, REPO, TEN, scenario_text, wait_hub

from rdv.comms import codec, keys, pki
from rdv.comms.identity import Identity
from rdv.comms.messages import AgentStatus
from rdv.comms.security import Security
from rdv.comms.session import Bus, SessionOptions

pytestmark = pytest.mark.integration
ROGUE = Path(__file__).with_name("rogue.py")
MARK_SEQ = 4_242_424          # rogue.MARK_SEQ


class Recorder:
    """A session with the run's monitor certificate that keeps every message of the swarm
    carrying the rogues' mark (none should ever be delivered)."""

    def __init__(self, swarm: str, hub: tuple[str, ...], pki_dir: Path) -> None:
        ident = Identity(swarm, "monitor")
        self.bus = Bus(SessionOptions(mode="client", connect=hub, multicast=False,
                                      security=Security(pki.load_credentials(pki_dir, ident),
                                                        ident)))
        self.cond = threading.Condition()
        self.marked: list[tuple[str, object]] = []
        self.count = 0
        self.status_from: set[int] = set()
        self.bus.subscribe(f"{keys.root(swarm)}/**", self._on)

    def _on(self, key: str, payload: bytes) -> None:
        try:
            msg = codec.decode_any(payload)
        except codec.DecodeError:
            return
        with self.cond:
            self.count += 1
            if msg.seq >= MARK_SEQ or getattr(msg, "position", None) == (1000.0, 1000.0):
                self.marked.append((key, msg))
            if isinstance(msg, AgentStatus):
                self.status_from.add(msg.src)
            self.cond.notify_all()

    def wait_statuses(self, n: int, timeout_s: float) -> None:
        with self.cond:
            assert self.cond.wait_for(lambda: len(self.status_from) >= n, timeout_s), \
                f"statuses from {sorted(self.status_from)} only"


@pytest.mark.timeout(240)
def test_rogues_cannot_join_or_steer_a_secure_swarm(tmp_path):
    swarm = f"sec-{os.getpid()}"
    scn = tmp_path / "ten.toml"
    scn.write_text(scenario_text(TEN).replace("speed = 0.0", "speed = 0.5"))
    env = dict(os.environ, XDG_RUNTIME_DIR=str(tmp_path))
    run_dir = tmp_path / "rdv" / swarm          # local_run_dir with XDG_RUNTIME_DIR set
    out = tmp_path / "summary.json"
    log = tmp_path / "up.log"
    rogues: dict[str, subprocess.Popen] = {}
    recorder = None
    with log.open("w") as f:
        up = subprocess.Popen([*RDV, "up", str(scn), "--swarm", swarm, "--no-multicast",
                               "--no-monitor", "-v", "--json", str(out)], cwd=REPO, stdout=f,
                              stderr=subprocess.STDOUT, start_new_session=True, env=env)
    try:
        hub = wait_hub(run_dir, up, 60)
        assert hub[0].startswith("tls/127.0.0.1:")
        recorder = Recorder(swarm, hub, run_dir)
        for role in ("none", "other-ca", "monitor", "agent3"):
            rogues[role] = subprocess.Popen(
                [sys.executable, str(ROGUE), "--swarm", swarm, "--connect", hub[0],
                 "--as", role, "--pki", str(run_dir), "--duration", "60"], cwd=REPO,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                start_new_session=True, env=env)
        recorder.wait_statuses(10, 60)
        # The operator's tools find the run by its name alone (its private run directory).
        st = subprocess.run([*RDV, "status", "--swarm", swarm, "--json"], cwd=REPO, env=env,
                            capture_output=True, text=True, timeout=60)
        assert st.returncode == 0, st.stdout + st.stderr
        assert json.loads(st.stdout)["alive"] == list(range(10))
        up.wait(timeout=150)
    finally:
        for p in (up, *rogues.values()):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        outputs = {}
        for role, p in rogues.items():
            try:
                outputs[role] = p.communicate(timeout=20)[0]
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                outputs[role] = p.communicate(timeout=10)[0]
        up.wait(timeout=30)
        if recorder is not None:
            recorder.bus.close()
    text = log.read_text()
    assert up.returncode == 0, text[-4000:]
    # No certificate, or another CA's: no session at all; the router says why.
    for role in ("none", "other-ca"):
        assert outputs[role].startswith("REFUSED"), (role, outputs[role])
    assert "zenoh_link_tls" in text and "[router]" in text, text[-3000:]
    # Stolen certificates open a session, and everything they forged was dropped by the
    # router: no subscriber ever saw one, and the agents had nothing to reject.
    for role in ("monitor", "agent3"):
        assert "OPENED" in outputs[role] and "SENT" in outputs[role], (role, outputs[role])
    assert recorder.count > 100 and recorder.marked == [], recorder.marked[:3]
    s = json.loads(out.read_text())
    assert s["converged"] and s["alive"] == 10
    init = np.array([a["initial_position"] for a in s["agents"].values()])
    assert Delaunay(init).find_simplex(np.array(s["meeting_point"])[None, :])[0] >= 0
    assert all(a["rejected"] == 0 for a in s["agents"].values()), s["agents"]
    # The stolen agent-3 certificate's session beside the real agent 3 is a second voice:
    # the router named it, and the others ignored agent 3 meanwhile.
    assert [(c["id"], c["router_sessions"]) for c in s["conflicted"]] == [(3, 2)], \
        s["conflicted"]
    # ... and the summary counts the handshakes the router refused, by reason.
    refused = s["router_refused"]["by_reason"]
    assert refused.get("not_tls", 0) >= 1 and refused.get("foreign_certificate", 0) >= 1, \
        s["router_refused"]
    assert "the router refused" in text and "foreign_certificate" in text, text[-3000:]
    assert not run_dir.exists()                  # the run's credentials are gone
