"""One identity, one voice, as processes: real ``rdv up`` swarms over mutual TLS.

* A thief holding agent 3's certificate (stolen from the run directory) opens a second
  session beside the real agent 3 and puts beacons on its key stamped 0.9 s ahead, placed
  to drag the swarm away (tests/integration/deploy/second_voice.py). The router names the
  conflict within a second, and so does every other agent; rdv status, rdv up's progress,
  summary and JSON name it; the alive count never exceeds the scenario; the others
  converge inside their own initial hull.
* Without a router to say so (``--insecure``), every agent tells the two interleaved
  beacon sequences apart within a second of sim time.
* No false positive: an honest agent 3 killed with kill -9 and restarted is one voice, and
  so is every agent of a clean run over a mesh of peers (no router: only the beacon
  sequences speak there).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from swarm_support import RDV, REPO, TEN, descendants, scenario_text, wait_hub

from rdv.comms import codec, keys, pki
from rdv.comms.identity import Identity
from rdv.comms.messages import AgentStatus, Beacon, Voices
from rdv.comms.security import Security, local_run_dir
from rdv.comms.session import Bus, SessionOptions, free_tcp_port, loopback_endpoint
from rdv.deploy.summary import in_convex_hull

pytestmark = pytest.mark.integration
SECOND_VOICE = Path(__file__).with_name("second_voice.py")
THIEF_LEAD_S = 0.9           # second_voice.py's default --lead
STATUS_PERIOD_S = 0.5        # the agents' statuses, 2 per sim second (the default)


class Witness:
    """A session on the swarm (the run's monitor certificate; ``run_dir`` None: insecure)
    that notes when (time.monotonic) the router and each agent first named agent 3 as
    conflicted, the router's sim time then, the sim time of the thief's first beacon
    (the genuine agent stamps its wall clock, the thief 0), and every status of the
    others that did not name agent 3, as (agent, sim time)."""

    def __init__(self, swarm: str, hub: tuple[str, ...], run_dir: Path | None) -> None:
        ident = Identity(swarm, "monitor")
        security = (None if run_dir is None
                    else Security(pki.load_credentials(run_dir, ident), ident))
        self.bus = Bus(SessionOptions(mode="client", connect=hub, multicast=False,
                                      security=security))
        self.cond = threading.Condition()
        self.router_named: float | None = None
        self.router_named_t: float | None = None
        self.thief_t: float | None = None
        self.agents_named: dict[int, float] = {}
        self.unnamed: list[tuple[int, float]] = []
        self.bus.subscribe(keys.router_voices(swarm), self._on_voices)
        self.bus.subscribe(keys.statuses_all(swarm), self._on_status)
        self.bus.subscribe(keys.beacon(swarm, 3), self._on_beacon)

    def _on_voices(self, key: str, payload: bytes) -> None:
        v = codec.decode(payload, Voices)
        with self.cond:
            if 3 in v.conflicted and self.router_named is None:
                self.router_named, self.router_named_t = time.monotonic(), v.t
            self.cond.notify_all()

    def _on_beacon(self, key: str, payload: bytes) -> None:
        b = codec.decode(payload, Beacon)
        with self.cond:
            if b.wall_ns == 0 and self.thief_t is None:
                self.thief_t = b.t - THIEF_LEAD_S
            self.cond.notify_all()

    def _on_status(self, key: str, payload: bytes) -> None:
        s = codec.decode(payload, AgentStatus)
        with self.cond:
            if 3 in s.conflicted:
                self.agents_named.setdefault(s.src, time.monotonic())
            elif s.src != 3:
                self.unnamed.append((s.src, s.t))
            self.cond.notify_all()

    def unnamed_after(self, t: float) -> list[tuple[int, float]]:
        """The others' statuses stamped after sim time ``t`` that did not name agent 3."""
        with self.cond:
            return [(i, ts) for i, ts in self.unnamed if ts > t]

    def wait(self, pred, timeout_s: float, what: str) -> None:
        with self.cond:
            assert self.cond.wait_for(pred, timeout_s), what


def start_up(tmp: Path, name: str, scn: Path, *args: str) -> tuple[str, subprocess.Popen]:
    """rdv up in the background (with ``args``; no monitor unless they record one)."""
    swarm = f"{name}-{os.getpid()}"
    monitor = [] if "--rrd" in args else ["--no-monitor"]
    with (tmp / "up.log").open("w") as f:
        up = subprocess.Popen([*RDV, "up", str(scn), "--swarm", swarm, "--no-multicast",
                               *monitor, "--json", str(tmp / "summary.json"), *args],
                              cwd=REPO, stdout=f, stderr=subprocess.STDOUT,
                              start_new_session=True)
    return swarm, up


def finish(up: subprocess.Popen, tmp: Path, timeout_s: float) -> tuple[int, str, dict]:
    try:
        up.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(up.pid, signal.SIGTERM)
        up.wait(timeout=60)
    text = (tmp / "up.log").read_text(errors="replace")
    return up.returncode, text, json.loads((tmp / "summary.json").read_text())


def stop(*procs: subprocess.Popen) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)


def alive_counts(text: str) -> list[tuple[int, int]]:
    return [(int(a), int(b)) for a, b in re.findall(r"alive (\d+)/(\d+)", text)]


@pytest.mark.timeout(400)
def test_a_second_session_as_agent_3_is_named_within_a_second_and_not_followed(tmp_path):
    scn = tmp_path / "ten.toml"
    # Slow gains at real time: the swarm is still far from met when the thief arrives.
    scn.write_text(scenario_text(TEN).replace("gains = 1.0", "gains = 0.3")
                   .replace("speed = 0.0", "speed = 1.0"))
    rrd = tmp_path / "voices.rrd"
    swarm, up = start_up(tmp_path, "voices", scn, "--timeout", "300", "--rrd", str(rrd))
    run_dir = local_run_dir(swarm)
    thief = witness = None
    try:
        hub = wait_hub(run_dir, up, 60)
        witness = Witness(swarm, hub, run_dir)
        witness.wait(lambda: len(witness.agents_named) == 0 and _all_heard(up, tmp_path),
                     120, "the ten agents running")
        thief = subprocess.Popen([sys.executable, str(SECOND_VOICE), "--swarm", swarm,
                                  "--id", "3", "--pki", str(run_dir), "--connect", *hub,
                                  "--no-multicast"], cwd=REPO, stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True, start_new_session=True)
        opened = float(thief.stdout.readline().split()[1])
        witness.wait(lambda: witness.router_named is not None, 30, "the router to name 3")
        witness.wait(lambda: set(witness.agents_named) >= set(range(10)) - {3}, 30,
                     "every other agent to ignore agent 3")
        # The router's word is out within a second of the thief's session (at once: it is
        # the link event); each agent acts on it as it arrives and says so in its next
        # status, a status period later at most (and a clock period more: the router's
        # stamp is the clock as it last heard it).
        late = max(witness.agents_named[i] for i in range(10) if i != 3) - opened
        print(f"named by the router {witness.router_named - opened:.3f} s after the thief's "
              f"session opened, in every other agent's status after {late:.3f} s")
        assert witness.router_named - opened < 1.0, witness.router_named - opened
        late = witness.unnamed_after(witness.router_named_t + STATUS_PERIOD_S + 0.1)
        assert not late, (witness.router_named_t, late)
        st = subprocess.run([*RDV, "status", "--swarm", swarm, "--json", "--wait", "10"],
                            cwd=REPO, capture_output=True, text=True, timeout=90)
        assert st.returncode == 0, st.stdout + st.stderr
        seen = json.loads(st.stdout)
        assert seen["alive"] == list(range(10)), seen["alive"]   # one token for agent 3
        assert [c["id"] for c in seen["conflicted"]] == [3], seen["conflicted"]
        assert seen["conflicted"][0]["router_sessions"] == 2
        status, text, s = finish(up, tmp_path, 300)
    finally:
        stop(*(p for p in (thief, up) if p is not None))
        if witness is not None:
            witness.bus.close()
    sent = thief.stdout.read()
    assert "SENT" in sent and int(sent.split("SENT")[1].split()[0]) > 50, sent
    assert "Traceback" not in text, text[-4000:]
    assert status == 0 and s["converged"], text[-4000:]   # agent 3's body followed them
    # Named in the progress line, the router's warning, the summary and its JSON.
    assert "two voices: 3" in text and "[router]" in text, text[-3000:]
    assert "two voices: agent 3 from t =" in text, text[-3000:]
    (conflict,) = s["conflicted"]
    assert conflict["id"] == 3 and conflict["router_sessions"] == 2
    assert set(conflict["ignored_by"]) == set(range(10)) - {3}
    # ... and on agent 3's own log in the monitor's recording.
    from rdv.monitor.rerun_log import read_recording

    texts = [t[0] for t in read_recording(rrd)["/agents/3/log"]["TextLog:text"]]
    assert any(t.startswith("speaks with two voices (the router saw 2 sessions")
               for t in texts), texts
    # The alive count never exceeded the scenario.
    counts = alive_counts(text)
    assert counts and all(a <= b == 10 for a, b in counts), counts
    assert s["alive"] <= 10
    # The others were not dragged: they met inside their own initial hull.
    others = [i for i in range(10) if i != 3]
    final = np.array([s["agents"][str(i)]["final_position"] for i in others])
    init = np.array([s["agents"][str(i)]["initial_position"] for i in others])
    assert np.ptp(final, axis=0).max() < 1.0, final
    assert in_convex_hull(final.mean(axis=0), init), final.mean(axis=0)


def _all_heard(up: subprocess.Popen, tmp: Path) -> bool:
    assert up.poll() is None, (tmp / "up.log").read_text()[-3000:]
    return "alive 10/10" in (tmp / "up.log").read_text(errors="replace")


@pytest.mark.timeout(400)
def test_an_honest_agent_that_restarts_is_one_voice(tmp_path):
    scn = tmp_path / "ten.toml"
    scn.write_text(scenario_text(TEN).replace("gains = 1.0", "gains = 0.3")
                   .replace("speed = 0.0", "speed = 1.0"))
    swarm, up = start_up(tmp_path, "restart", scn, "--timeout", "300", "-v")
    again = None
    try:
        wait_hub(local_run_dir(swarm), up, 60)
        deadline = time.monotonic() + 120
        while not _all_heard(up, tmp_path):
            assert time.monotonic() < deadline, "the ten agents never ran"
            time.sleep(0.1)                  # polling a log file, bounded by the deadline
        (agent3,) = [p for p in descendants(up.pid)
                     if "--ids" in (cmd := p.cmdline()) and cmd[cmd.index("--ids") + 1] == "3"]
        agent3.send_signal(signal.SIGKILL)
        agent3.wait(timeout=10)
        # The same agent, restarted at once with the run's credentials (its local run).
        again = subprocess.Popen([*RDV, "agent", "--swarm", swarm, "--scenario", str(scn),
                                  "--id", "3"], cwd=REPO, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.STDOUT, start_new_session=True)
        status, text, s = finish(up, tmp_path, 300)
    finally:
        stop(*(p for p in (again, up) if p is not None))
    assert status == 0, text[-4000:]
    assert s["converged"] and s["conflicted"] == [], s["conflicted"]
    assert s["agents"]["3"]["present_at_end"], s["agents"]["3"]     # it rejoined, followed
    assert "two voices" not in text, text[-4000:]


@pytest.mark.timeout(300)
def test_a_clean_mesh_of_peers_has_one_voice_per_agent(tmp_path):
    """No router: the agents' own sequence check is the only signal, and it is quiet."""
    scn = tmp_path / "ten.toml"
    scn.write_text(scenario_text(TEN))
    port = free_tcp_port()
    _, up = start_up(tmp_path, "mesh", scn, "--insecure", "--topology", "mesh",
                         "--listen", loopback_endpoint(port), "--timeout", "200")
    status, text, s = finish(up, tmp_path, 280)
    assert status == 0, text[-4000:]
    assert s["converged"] and s["conflicted"] == [], s["conflicted"]
    assert "two voices" not in text


@pytest.mark.timeout(400)
def test_without_a_router_to_say_so_the_agents_hear_two_voices_within_a_second(tmp_path):
    """--insecure: no certificates, so no names for the router to count; every agent
    tells the thief's stream from the genuine one by their interleaved sequence numbers,
    within a second of sim time of the thief's first beacon."""
    scn = tmp_path / "ten.toml"
    scn.write_text(scenario_text(TEN).replace("gains = 1.0", "gains = 0.3")
                   .replace("speed = 0.0", "speed = 1.0"))
    hub = loopback_endpoint(free_tcp_port())
    swarm, up = start_up(tmp_path, "seq", scn, "--insecure", "--listen", hub,
                         "--timeout", "300")
    thief = witness = None
    try:
        witness = Witness(swarm, (hub,), None)
        witness.wait(lambda: _all_heard(up, tmp_path), 120, "the ten agents running")
        thief = subprocess.Popen([sys.executable, str(SECOND_VOICE), "--swarm", swarm,
                                  "--id", "3", "--insecure", "--mode", "client",
                                  "--connect", hub, "--no-multicast"], cwd=REPO,
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                 start_new_session=True)
        thief.stdout.readline()
        witness.wait(lambda: set(witness.agents_named) >= set(range(10)) - {3}, 60,
                     "every other agent to ignore agent 3")
        assert witness.router_named is None          # nobody said so but the agents
        late = witness.unnamed_after(witness.thief_t + 1.0)
        assert not late, (witness.thief_t, late)
        status, text, s = finish(up, tmp_path, 300)
    finally:
        stop(*(p for p in (thief, up) if p is not None))
        if witness is not None:
            witness.bus.close()
    assert status == 0 and s["converged"], text[-4000:]
    (conflict,) = s["conflicted"]
    assert conflict["id"] == 3 and conflict["router_sessions"] is None
    assert set(conflict["ignored_by"]) == set(range(10)) - {3}
    others = [i for i in range(10) if i != 3]
    final = np.array([s["agents"][str(i)]["final_position"] for i in others])
    init = np.array([s["agents"][str(i)]["initial_position"] for i in others])
    assert in_convex_hull(final.mean(axis=0), init), final.mean(axis=0)
