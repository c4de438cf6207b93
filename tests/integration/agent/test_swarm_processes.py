"""The swarm as separately started processes (world + agents), observed over Zenoh by the
test itself, which is also the hub they connect to (tcp/127.0.0.1:PORT, multicast off).

Killed agents, garbage beacons, run-time netem and status, several agents per process,
and a router with client-mode processes (the two-host layout, on one host).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess

import msgpack
import pytest
from swarm_support import RDV, REPO, TEN, Observer, Procs, make_pki, scenario_text

from rdv.comms import codec, keys
from rdv.comms.messages import Beacon
from rdv.comms.session import free_tcp_port, loopback_endpoint

pytestmark = pytest.mark.integration
DELTA = 0.1


@pytest.fixture
def env(tmp_path, request):
    swarm = f"t{os.getpid()}-{request.node.name[-20:].strip('_')}".replace("[", "").replace(
        "]", "")
    procs = Procs(tmp_path)
    obs = Observer(swarm, make_pki(tmp_path / "pki", swarm))
    try:
        yield obs, procs, tmp_path
    finally:
        procs.stop_all()
        obs.close()
        procs.assert_none_left()


def start_swarm(obs: Observer, procs: Procs, scenario, ids, *, world_args=(), per_agent=True):
    procs.start("world", ["world", "--swarm", obs.swarm, "--scenario", str(scenario),
                          *world_args, *obs.child_args()])
    obs.wait_for(lambda: obs.world_up, 60, "the world's liveliness token", procs)
    if per_agent:
        for i in ids:
            procs.start(f"agent{i}", ["agent", "--swarm", obs.swarm, "--scenario",
                                      str(scenario), "--id", str(i), *obs.child_args()])
    else:
        procs.start("agents", ["agent", "--swarm", obs.swarm, "--scenario", str(scenario),
                               "--ids", ",".join(map(str, ids)), *obs.child_args()])
    obs.wait_for(lambda: obs.alive >= set(ids), 90, f"agents {list(ids)} alive", procs)


@pytest.mark.timeout(180)
def test_two_killed_agents_are_dropped_and_the_rest_converge(env):
    obs, procs, tmp = env
    scn = tmp / "ten.toml"
    scn.write_text(scenario_text(TEN, defaults="stale = 1.0").replace("stale = 2.0\n", ""))
    start_swarm(obs, procs, scn, range(10))
    m = obs.wait_for(lambda: (m := obs.last_metrics()) and m.alive == 10 and m.t >= 1.0 and m,
                     60, "the swarm running", procs)
    assert m.diameter > 5.0                         # really mid-run
    t_kill = obs.t
    procs.kill("agent3")
    procs.kill("agent7")
    survivors = [i for i in range(10) if i not in (3, 7)]
    stale = 1.0
    obs.wait_for(lambda: (m := obs.last_metrics()) and set(m.ids) == set(survivors), 60,
                 "the world to remove the killed agents' bodies", procs)

    def dropped_by_all():
        for i in survivors:
            late = [s for s in obs.statuses.get(i, []) if s.t >= t_kill + stale]
            if not late:
                return False
        return True
    obs.wait_for(dropped_by_all, 60, "a status after t_kill + stale from every survivor", procs)
    for i in survivors:
        after = [s for s in obs.statuses[i] if s.t >= t_kill + stale]
        assert all(not {3, 7} & set(s.table) for s in after), (i, after[0].table)
        assert all(not {3, 7} & set(s.neighbours) for s in after)
    m = obs.wait_for(lambda: obs.converged(DELTA, 8), 120, "the 8 survivors to converge", procs)
    assert sorted(m.ids) == survivors
    assert m.t - t_kill < 60.0


@pytest.mark.timeout(180)
def test_garbage_and_nan_beacons_are_counted_and_change_nothing(env):
    obs, procs, tmp = env
    scn = tmp / "six.toml"
    scn.write_text(scenario_text(TEN[:6]))
    start_swarm(obs, procs, scn, range(6))
    good = codec.encode(Beacon(src=2, seq=1, t=0.0, kind="single_integrator",
                               position=(1.0, 1.0), velocity=(0.0, 0.0), heading=None,
                               wall_ns=0))
    d = msgpack.unpackb(good)

    def variant(**kw):
        return msgpack.packb({**d, **kw})

    payloads = [b"", b"\xff\x00garbage", msgpack.packb([1, 2, 3]), os.urandom(64),
                variant(position=[math.nan, 0.0]), variant(velocity=[math.inf, 0.0]),
                variant(T="beacon/99"), variant(T="odom/2"), variant(position=[1e15, 0.0]),
                variant(kind=[1]),                    # unhashable: once a TypeError
                variant(src=5),                       # sender does not match the key
                variant(position=[1.0, 2.0, 3.0, 4.0], velocity=[0.0] * 4)]
    sources = [keys.beacon(obs.swarm, 99), keys.beacon(obs.swarm, 2)]   # 2 is a real agent
    rounds = 5
    for _ in range(rounds):
        for key in sources:
            for p in payloads:
                obs.bus.put(key, p)
    n_bad = rounds * len(sources) * len(payloads)
    obs.wait_for(lambda: all(obs.statuses.get(i) and obs.statuses[i][-1].rejected >= n_bad
                             for i in range(6)), 60, "every agent to count the garbage", procs)
    m = obs.wait_for(lambda: obs.converged(DELTA, 6), 120, "convergence", procs)
    assert m.alive == 6
    for i in range(6):
        last = obs.statuses[i][-1]
        assert last.rejected == n_bad                          # counted, every one, exactly
        reasons = last.rejections.reasons()
        assert set(reasons) == {"malformed", "nonfinite", "version", "type", "absurd", "src",
                                "field"}, reasons
        assert last.rejections.sources() == {key: n_bad // 2 for key in sources}
        log = procs.log(f"agent{i}")
        for key in sources:                                     # logged once per source
            assert log.count(f"bad message from {key}:") == 1, log[-2000:]
    procs.check_running()                                       # nothing crashed


@pytest.mark.timeout(180)
def test_netem_at_run_time_and_status(env):
    obs, procs, tmp = env
    scn = tmp / "five.toml"
    scn.write_text(scenario_text(TEN[:5]).replace("timeout = 200.0", "timeout = 2000.0"))
    # Agent 4 starts later: the world must not wait for it to start the clock.
    start_swarm(obs, procs, scn, range(4), world_args=["--speed", "2", "--quorum", "4"])
    obs.wait_for(lambda: all(obs.statuses.get(i) and len(obs.statuses[i][-1].table) == 3
                             for i in range(4)), 60, "full tables", procs)
    z = obs.child_args()

    st = subprocess.run([*RDV, "status", "--swarm", obs.swarm, "--json", *z], cwd=REPO,
                        capture_output=True, text=True, timeout=60)
    assert st.returncode == 0, st.stdout + st.stderr
    info = json.loads(st.stdout)
    assert info["world"] and info["alive"] == [0, 1, 2, 3]
    assert all(len(info["agents"][str(i)]["table"]) == 3 for i in range(4))

    # Agent 2 goes deaf: all its beacons are lost, so its table empties after `stale`.
    ne = subprocess.run([*RDV, "netem", "--swarm", obs.swarm, "--agent", "2", "--loss", "1",
                         *z], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert ne.returncode == 0, ne.stdout + ne.stderr
    assert "1/1 agents applied" in ne.stdout
    lag = float(ne.stdout.split("latest ")[1].split(" s")[0])
    assert lag <= 0.1 + 0.1 + 1e-6        # ≤ one beacon period (+ one clock period of slack)
    t_change = obs.t
    s2 = obs.wait_for(lambda: (s := obs.statuses[2][-1]) and s.t > t_change + 2.5 and s, 60,
                      "agent 2's status after the stale time", procs)
    assert s2.table == () and s2.impairment.loss == 1.0
    assert obs.statuses[0][-1].impairment.loss == 0.0          # the others are untouched
    text = subprocess.run([*RDV, "status", "--swarm", obs.swarm, *z], cwd=REPO,
                          capture_output=True, text=True, timeout=60).stdout
    assert "4 agents alive" in text and "loss 1" in text

    # Everyone gets 0.3 s of delay; agent 2 is reset to the scenario, then delayed too.
    ne = subprocess.run([*RDV, "netem", "--swarm", obs.swarm, "--reset", "--agent", "2", *z],
                        cwd=REPO, capture_output=True, text=True, timeout=60)
    assert ne.returncode == 0, ne.stdout
    ne = subprocess.run([*RDV, "netem", "--swarm", obs.swarm, "--delay", "0.3", *z], cwd=REPO,
                        capture_output=True, text=True, timeout=60)
    assert ne.returncode == 0 and "4/4 agents applied" in ne.stdout, ne.stdout
    t_change = obs.t
    obs.wait_for(lambda: all((s := obs.statuses[i][-1]).t > t_change and
                             s.impairment.delay_s == 0.3 and s.impairment.loss == 0.0
                             and len(s.table) == 3 for i in range(4)), 60,
                 "the delay everywhere and agent 2 hearing again", procs)

    # A late joiner is brought to the current setting by the world.
    procs.start("agent4", ["agent", "--swarm", obs.swarm, "--scenario", str(scn), "--id", "4",
                           *obs.child_args()])
    s4 = obs.wait_for(lambda: obs.statuses.get(4) and obs.statuses[4][-1], 60,
                      "agent 4's first status", procs)
    obs.wait_for(lambda: obs.statuses[4][-1].impairment.delay_s == 0.3, 30,
                 "agent 4 to get the run-time delay", procs)
    assert s4.src == 4


@pytest.mark.timeout(120)
def test_many_agents_in_one_process_talk_over_zenoh(env):
    obs, procs, tmp = env
    scn = tmp / "ten.toml"
    scn.write_text(scenario_text(TEN))
    start_swarm(obs, procs, scn, range(10), per_agent=False)
    obs.wait_for(lambda: all(obs.statuses.get(i) and len(obs.statuses[i][-1].table) == 9
                             for i in range(10)), 60, "every table to hold the 9 others", procs)
    m = obs.wait_for(lambda: obs.converged(DELTA, 10), 120, "convergence", procs)
    assert m.alive == 10
    s = obs.statuses[0][-1]
    assert s.received >= 9 * (s.sent - 2)      # its co-located peers' beacons came over Zenoh


@pytest.mark.timeout(120)
def test_router_and_client_mode_like_two_hosts(tmp_path):
    """`rdv router` in the middle, with mutual TLS and the swarm's access control; world,
    agents (two processes, "two hosts") and the observer all clients of it."""
    port = free_tcp_port()
    router_ep = loopback_endpoint(port, "tls")
    procs = Procs(tmp_path)
    swarm = f"router{os.getpid()}"
    pki_dir = make_pki(tmp_path / "pki", swarm, ((0, 1, 2), (3, 4, 5)))
    scn = tmp_path / "six.toml"
    scn.write_text(scenario_text(TEN[:6]))
    procs.start("router", ["router", "--listen", router_ep, "--no-multicast", "--swarm", swarm,
                           "--scenario", str(scn), "--agent-group", "0-2", "3-5",
                           "--pki", str(pki_dir)])
    obs = None
    try:
        obs = Observer(swarm, pki_dir, mode="client", connect=(router_ep,))
        z = ["--connect", router_ep, "--no-multicast", "--pki", str(pki_dir)]
        procs.start("world", ["world", "--swarm", swarm, "--scenario", str(scn), *z])
        obs.wait_for(lambda: obs.world_up, 60, "the world", procs)
        procs.start("host_a", ["agent", "--swarm", swarm, "--scenario", str(scn), "--ids",
                               "0-2", *z])
        procs.start("host_b", ["agent", "--swarm", swarm, "--scenario", str(scn), "--ids",
                               "3-5", *z])
        obs.wait_for(lambda: obs.alive == set(range(6)), 60, "6 agents", procs)
        m = obs.wait_for(lambda: obs.converged(DELTA, 6), 120, "convergence", procs)
        assert m.alive == 6
        assert all(len(obs.statuses[i][-1].table) == 5 for i in (0, 5))
    finally:
        status = procs.stop_all()
        if obs is not None:
            obs.close()
        procs.assert_none_left()
    assert status["router"] == 0 and status["world"] == 0


@pytest.mark.timeout(60)
def test_interrupted_agent_and_world_exit_cleanly(env):
    """SIGTERM: the agent publishes a final status and exits 0; so does the world."""
    obs, procs, tmp = env
    scn = tmp / "two.toml"
    scn.write_text(scenario_text(TEN[:2]))
    start_swarm(obs, procs, scn, range(2), world_args=["--speed", "1"])
    obs.wait_for(lambda: obs.statuses.get(0), 30, "a status", procs)
    os.killpg(procs.procs["agent0"].pid, signal.SIGTERM)
    assert procs.procs["agent0"].wait(timeout=10) == 0
    obs.wait_for(lambda: obs.statuses[0][-1].final, 10, "agent 0's final status", procs)
    obs.wait_for(lambda: 0 not in obs.alive, 10, "agent 0's token to go", procs)
    procs.expected_dead.add("agent0")
    obs.wait_for(lambda: (m := obs.last_metrics()) and m.ids == (1,), 30,
                 "the world to remove body 0", procs)
