"""The swarm as processes under the network the paper assumes and under an insider:
real processes, real Zenoh on loopback (multicast off), each test with a swarm name and
a hub of its own: rdv up's default, mutual TLS with its own CA, except for the insider.

* Delay is not death: ``thirty`` with 50 % loss and a 2 s delay set live (``rdv netem``,
  figs. 26-27) converges; and so it does with 30 % of its agents killed with kill -9.
* ``rdv up`` notices when every agent is gone, within a second or two.
* An insider publishing malformed messages on agent 3's own keys while the swarm runs
  without agent 3: nothing crashes, every refusal is counted where an operator sees it
  (``rdv status --json``, the summary), the rest converge.
* A thief of agent 3's certificate (tests/integration/deploy/thief.py) holds its token,
  agent 3's process is killed, and the thief commands u = (1e6, 1e6) m/s on agent 3's own
  ``cmd`` key (once the world's crash: body 3 passed the codec's position limit and the
  metrics raised): the world lives, body 3 moves at the scenario's speed bound and no
  faster, fails at the world's extent, both are reported, and the others converge.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
from scipy.spatial import Delaunay
from swarm_support import RDV, REPO, TEN, Observer, descendants, scenario_text, wait_hub

from rdv.comms import keys
from rdv.comms.security import local_run_dir
from rdv.comms.session import free_tcp_port, loopback_endpoint

pytestmark = pytest.mark.integration
INSIDER = Path(__file__).with_name("insider.py")
THIEF = Path(__file__).with_name("thief.py")


class Up:
    """``rdv up`` in the background (its own process group), its output in ``up.log``,
    its summary in JSON. Secure (the default): its own CA and TLS hub, which the test's
    observer and tools reach through the run's local directory, by the swarm's name;
    ``secure=False``: ``--insecure``, its hub on a plain tcp port of its own."""

    def __init__(self, tmp: Path, name: str, scenario: str | Path, *args: str,
                 secure: bool = True) -> None:
        self.swarm = f"{name}-{os.getpid()}"
        self.secure = secure
        self.run_dir = local_run_dir(self.swarm)
        self.endpoint = None if secure else loopback_endpoint(free_tcp_port())
        transport = [] if secure else ["--insecure", "--listen", self.endpoint]
        self.json = tmp / "summary.json"
        self.log = tmp / "up.log"
        with self.log.open("w") as f:
            self.proc = subprocess.Popen(
                # -v: the tests read the children's INFO lines (their stops, refusals).
                [*RDV, "up", str(scenario), "--swarm", self.swarm, "--no-multicast", "-v",
                 *transport, "--json", str(self.json), *args], cwd=REPO,
                stdout=f, stderr=subprocess.STDOUT, start_new_session=True)

    def hub(self) -> tuple[str, ...]:
        if self.endpoint is not None:
            return (self.endpoint,)
        return wait_hub(self.run_dir, self.proc, 60)

    def session_args(self) -> list[str]:
        """The Zenoh options of another process joining this swarm: none when secure (the
        local run is found by the swarm's name), else a plain client of its hub."""
        if self.secure:
            return []
        return ["--insecure", "--mode", "client", "--connect", self.endpoint, "--no-multicast"]

    def observer(self) -> Observer:
        """A client of the hub, with the run's monitor certificate when secure."""
        return Observer(self.swarm, self.run_dir if self.secure else None, mode="client",
                        connect=self.hub())

    def agent_processes(self) -> dict[int, psutil.Process]:
        """The agent processes (one agent each), by agent id."""
        out = {}
        for p in descendants(self.proc.pid):
            try:
                cmd = p.cmdline()
            except psutil.NoSuchProcess:
                continue
            if "agent" in cmd and "--ids" in cmd:
                out[int(cmd[cmd.index("--ids") + 1])] = p
        return out

    def rdv(self, *args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
        """Run another rdv command against this swarm."""
        return subprocess.run([*RDV, *args, "--swarm", self.swarm, *self.session_args()],
                              cwd=REPO, capture_output=True, text=True, timeout=timeout_s)

    def wait(self, timeout_s: float) -> tuple[int, str, dict | None]:
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.stop()
            raise AssertionError(f"rdv up did not finish in {timeout_s} s\n"
                                 f"{self.text()[-4000:]}") from None
        summary = json.loads(self.json.read_text()) if self.json.exists() else None
        return self.proc.returncode, self.text(), summary

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)


@pytest.fixture
def launch(tmp_path):
    """``launch(name, scenario, *args)`` starts rdv up (and an observer on its hub);
    whatever happens, nothing is left running afterwards."""
    ups: list[Up] = []
    observers: list[Observer] = []

    def start(name: str, scenario: str | Path, *args: str, secure: bool = True
              ) -> tuple[Up, Observer]:
        up = Up(tmp_path, name, scenario, *args, secure=secure)
        ups.append(up)
        obs = up.observer()
        observers.append(obs)
        return up, obs

    yield start
    for obs in observers:
        obs.close()
    for up in ups:
        up.stop()
        left = [p.pid for p in descendants(up.proc.pid)]
        assert not left, f"processes left behind: {left}"


def assert_no_crash(text: str) -> None:
    assert "Traceback" not in text, text[-4000:]


def assert_clean_exits(s: dict, text: str, exclude: set[int] = frozenset()) -> None:
    """Every agent (but ``exclude``) stopped on rdv up's SIGTERM: it said so, and exited 0,
    or was killed after the teardown's grace (thirty processes closing their TLS sessions
    at once on a loaded 2-core machine can take longer than its 3 s): none crashed."""
    for i, a in s["agents"].items():
        if int(i) in exclude:
            continue
        assert a["exit_code"] in (0, -signal.SIGKILL), (i, a)
        assert f"[agent {i}] INFO rdv.agent: agents {i} stopping (SIGTERM)" in text, i


def delay_set_live(up: Up, obs: Observer) -> float:
    """Once the swarm runs, set 50 % loss and a 2 s delay on every agent (figs. 26-27);
    returns the sim time it was set at. rdv netem warns that a 2 s stale time cannot
    carry the step up of the delay (every neighbour is dropped once)."""
    obs.wait_for(lambda: (m := obs.last_metrics()) is not None and m.alive == 30 and
                 m.t >= 1.0, 120, "thirty agents running")
    t_set = obs.t
    r = up.rdv("netem", "--loss", "0.5", "--delay", "2.0", "--wait", "30")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "30/30 agents applied the change" in r.stdout, r.stdout
    assert "warning:" in r.stdout and "dropped once" in r.stdout, r.stdout
    m = obs.last_metrics()
    assert m.diameter > 10.0, m          # set while they are still far apart
    return t_set


@pytest.mark.timeout(420)
def test_thirty_converge_with_half_the_beacons_lost_and_a_two_second_delay_set_live(launch):
    """Figs. 26-27 as processes: the paper's 2 s delay, 50 % loss, set on a running swarm
    whose stale time is 2 s. Beacons are kept from their arrival: the swarm converges."""
    up, obs = launch("delay", "thirty", "--no-monitor", "--timeout", "400")
    delay_set_live(up, obs)
    status, text, s = up.wait(400)
    assert status == 0, text[-4000:]
    assert s["converged"] and s["alive"] == 30 and s["diameter_m"] <= 0.1
    assert s["meeting_point_in_initial_hull"]
    tot = s["totals"]
    assert 0.40 <= tot["loss_fraction"] <= 0.55, tot        # half lost, since t ≈ 1 s
    assert_clean_exits(s, text)
    assert_no_crash(text)


@pytest.mark.timeout(420)
def test_and_with_thirty_percent_of_the_agents_killed_during_the_run(launch):
    """The same, and 9 of the 30 agents (chosen at random, seeded) killed with kill -9
    a few seconds later: the world drops their bodies, their neighbours drop them at
    once (liveliness), and the 21 left converge."""
    up, obs = launch("killed", "thirty", "--no-monitor", "--timeout", "400")
    t_set = delay_set_live(up, obs)
    obs.wait_for(lambda: obs.t >= t_set + 3.0, 60, "3 s of the delayed swarm")
    procs = up.agent_processes()
    assert sorted(procs) == list(range(30)), sorted(procs)
    doomed = sorted(int(i) for i in np.random.default_rng(30).choice(30, 9, replace=False))
    for i in doomed:
        procs[i].send_signal(signal.SIGKILL)
    survivors = set(range(30)) - set(doomed)
    obs.wait_for(lambda: (m := obs.last_metrics()) is not None and set(m.ids) == survivors,
                 60, "the world to drop the killed agents' bodies")
    status, text, s = up.wait(400)
    assert status == 0, text[-4000:]
    assert s["converged"] and s["alive"] == 21 and s["diameter_m"] <= 0.1
    for i, a in s["agents"].items():
        assert a["present_at_end"] == (int(i) in survivors), (i, a)
        if int(i) in doomed:
            assert a["exit_code"] == -signal.SIGKILL, (i, a)
    assert_clean_exits(s, text, exclude=set(doomed))
    assert_no_crash(text)


@pytest.mark.timeout(180)
def test_rdv_up_notices_when_every_agent_is_gone(launch, tmp_path):
    """kill -9 every agent of a running swarm: rdv up says so and exits 1 within a
    second or two (their liveliness tokens vanish), not after the 60 s clock stall."""
    scn = tmp_path / "five.toml"
    scn.write_text(scenario_text(TEN[:5]).replace("timeout = 200.0", "timeout = 5000.0"))
    up, obs = launch("gone", scn, "--no-monitor", "--speed", "1")
    obs.wait_for(lambda: (m := obs.last_metrics()) is not None and m.alive == 5 and m.t > 0.5,
                 90, "five agents running")
    procs = up.agent_processes()
    assert sorted(procs) == list(range(5))
    for p in procs.values():
        p.send_signal(signal.SIGKILL)
    killed = time.monotonic()
    status, text, s = up.wait(60)
    noticed_s = time.monotonic() - killed
    assert status == 1, text[-3000:]
    assert s["reason"].startswith("every agent is gone"), s["reason"]
    assert "NOT CONVERGED (every agent is gone" in text
    # the decision, the teardown of the world and the router, and the summary
    assert noticed_s < 6.0, noticed_s
    print(f"rdv up exited {noticed_s:.2f} s after the last agent was killed")


@pytest.mark.timeout(300)
def test_an_insider_on_agent_3s_keys_crashes_nothing_and_is_counted(launch, tmp_path):
    """A process holding agent 3's own certificate (stolen from the run) puts malformed
    messages (unhashable kinds, NaN, huge arrays, t = 1e9, other versions, another
    sender) on agent 3's keys, the only ones the router lets it write, while the real
    swarm, agent 3 included, runs over TLS. Nothing crashes, every refusal is counted
    where an operator sees it, and all ten converge."""
    agents = list(enumerate(TEN))
    scn = tmp_path / "ten.toml"
    # Slow gains at real time (about 30 s to converge), so the swarm is still running
    # while the test reads the counts (a slower machine only gives it more time).
    scn.write_text(scenario_text(TEN).replace("gains = 1.0", "gains = 0.3"))
    up, obs = launch("insider", scn, "--rrd", str(tmp_path / "insider.rrd"), "--speed", "1",
                     "--timeout", "300")
    obs.wait_for(lambda: (m := obs.last_metrics()) is not None and m.alive == 10, 90,
                 "ten agents running")
    insider = subprocess.Popen([sys.executable, str(INSIDER), "--swarm", up.swarm, "--id",
                                "3", "--rate", "10", *up.session_args()], cwd=REPO,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               start_new_session=True)
    try:
        first = insider.stdout.readline()
        assert first.startswith("insider: publishing on"), first
        obs.wait_for(lambda: all(obs.statuses.get(i) and obs.statuses[i][-1].rejected > 100
                                 for i, _ in agents), 90, "every agent to count the insider")
        r = up.rdv("status", "--json", "--wait", "10")
        assert r.returncode == 0, r.stdout + r.stderr
        seen = json.loads(r.stdout)
        assert obs.last_metrics().diameter > 0.1       # all of it while they still move
        for i, _ in agents:
            a = seen["agents"][str(i)]
            assert a["rejected_by_source"].get(keys.beacon(up.swarm, 3), 0) > 0, a
            # (agent 3 drops a well-formed beacon in its own name as its own: no "future")
            expected = {"malformed", "version", "field", "nonfinite", "absurd", "src",
                        *(("future",) if i != 3 else ())}
            assert expected <= set(a["rejected_by_reason"]), (i, a["rejected_by_reason"])
        world = seen["world_rejected"]
        assert world["by_source"].get(keys.cmd(up.swarm, 3), 0) > 0, world
        assert seen["status_rejected"]["by_source"].get(keys.status(up.swarm, 3), 0) > 0
        status, text, s = up.wait(300)
    finally:
        insider.send_signal(signal.SIGTERM)
        out, _ = insider.communicate(timeout=30)
    assert "insider: sent" in out, out
    assert status == 0, text[-4000:]
    assert s["converged"] and s["alive"] == 10
    assert s["meeting_point_in_initial_hull"]
    for i, a in s["agents"].items():
        assert a["exit_code"] in (0, -signal.SIGKILL) and a["final_status"], (i, a)
        assert a["rejected"] > 100, (i, a)
        assert i == "3" or a["rejected_by_reason"].get("future", 0) > 0, (i, a)
    assert s["world_rejected"]["by_source"].get(keys.cmd(up.swarm, 3), 0) > 0
    own = s["rejected_messages"]
    assert own["by_source"].get(keys.status(up.swarm, 3), 0) > 0, own
    assert {"malformed", "version", "src", "future"} <= set(own["by_reason"]), own
    assert "the agents refused:" in text and "rdv up refused:" in text
    monitor = [ln for ln in text.splitlines() if "rdv monitor: stopped" in ln]
    assert monitor and " 0 bad)" not in monitor[-1], monitor
    assert_no_crash(text)


V_MAX = 15.0          # m/s, the scenario's speed bound (single integrators have no limit)
EXTENT = 60.0         # m, the world's extent: body 3 leaves it a few seconds after the theft


@pytest.mark.timeout(300)
def test_a_thief_commanding_1e6_mps_is_held_to_the_bound_and_the_rest_converge(launch,
                                                                              tmp_path):
    """Agent 3's certificate stolen, its token held, its process killed, its body commanded
    at 1e6 m/s: held to the bound, failed at the extent, reported; the rest converge."""
    scn = tmp_path / "ten.toml"
    # Slow gains at real time (about 30 s to converge): honest commands stay below the
    # bound (0.3 · 42 m < 15 m/s), and the swarm still runs when the theft begins.
    scn.write_text(scenario_text(TEN).replace(
        "speed = 0.0", f"speed = 0.0\nmax_body_speed = {V_MAX}\nextent = {EXTENT}")
        .replace("gains = 1.0", "gains = 0.3"))
    up, obs = launch("thief", scn, "--speed", "1", "--timeout", "200",
                     "--rrd", str(tmp_path / "thief.rrd"))
    obs.wait_for(lambda: (m := obs.last_metrics()) is not None and m.alive == 10, 90,
                 "ten agents running")
    thief = subprocess.Popen([sys.executable, str(THIEF), "--swarm", up.swarm, "--id", "3",
                              "--u", "1e6", "1e6", "--token", *up.session_args()], cwd=REPO,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
    try:
        first = thief.stdout.readline()
        assert first.startswith("thief: commanding"), first
        up.agent_processes()[3].kill()         # the thief keeps agent 3's token
        m_bounded = obs.wait_for(lambda: next((m for m in obs.metrics if 3 in m.bounded),
                                              None), 60, "body 3 held to the bound")
        m_failed = obs.wait_for(lambda: next((m for m in obs.metrics if 3 in m.failed),
                                             None), 60, "body 3 failed")
        status, text, s = up.wait(240)
    finally:
        thief.send_signal(signal.SIGTERM)
        out, _ = thief.communicate(timeout=30)
    assert "thief: sent" in out, out
    # Body 3 moved at the bound and no faster, from the theft to its failure.
    track = [(m.t, np.array(m.positions[m.ids.index(3)])) for m in obs.metrics
             if m_bounded.t <= m.t < m_failed.t and 3 in m.ids]
    speeds = [np.linalg.norm(p1 - p0) / (t1 - t0)
              for (t0, p0), (t1, p1) in itertools.pairwise(track) if t1 > t0]
    assert speeds and max(speeds) <= V_MAX * (1 + 1e-9), speeds
    assert max(speeds) > 0.9 * V_MAX, speeds
    assert 3 not in m_failed.ids and m_failed.alive == 9
    # The world lived; rdv up converged on the others and says what happened to body 3.
    assert status == 0, text[-4000:]
    assert s["converged"] and s["judged_ids"] == [0, 1, 2, 4, 5, 6, 7, 8, 9], s["reason"]
    assert set(s["bodies"]["bounded"]) == {"3"} and set(s["bodies"]["failed"]) == {"3"}
    assert s["bodies"]["max_body_speed_mps"] == V_MAX and s["bodies"]["world_unsent"] == 0
    others = np.array([p for i, p in enumerate(TEN) if i != 3])
    assert Delaunay(others).find_simplex(np.array(s["meeting_point"])[None, :])[0] >= 0
    assert s["diameter_m"] <= 0.1
    assert "body 3 failed: it left the world" in text, text[-3000:]
    assert "body 3 was commanded faster than the world's speed bound" in text
    assert "body 3 FAILED by t =" in text and "held to it" in text
    # The progress line never counts more agents than the scenario has.
    alive = [tuple(map(int, a)) for a in re.findall(r"alive (\d+)/(\d+)", text)]
    assert alive and all(a <= b == 10 for a, b in alive), alive
    assert_no_crash(text)
    print(text[text.rindex("rdv up: "):])
