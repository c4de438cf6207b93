"""`rdv monitor` on a real multi-process run: the recording is valid (`rerun rrd verify`)
and, read back with Rerun's own reader, holds an entity per agent, the communication
graph, and metric series with sensible values.

Real processes, real Zenoh on loopback (explicit endpoints, multicast off), a fresh
swarm name and port per test. The monitor listens; `rdv up` connects to it.
"""

from __future__ import annotations

import json
import os
import secrets
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from swarm_support import RDV, TEN, Procs, scenario_text

from rdv.comms.session import free_tcp_port, loopback_endpoint

pytestmark = pytest.mark.integration

RERUN = str(Path(sys.executable).with_name("rerun"))
N = 6


def wait_for_text(procs: Procs, name: str, text: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in procs.log(name):
        if time.monotonic() > deadline:
            raise AssertionError(f"no {text!r} from {name} in {timeout_s} s\n{procs.tail()}")
        procs.check_running()
        time.sleep(0.05)   # polling a log file, bounded by the deadline


def verify(path: Path) -> None:
    r = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "verified without error" in r.stdout + r.stderr


@pytest.fixture()
def recorded_run(tmp_path):
    """A 6-agent run (10 % loss) recorded by a monitor; yields (rrd, up summary, stats)."""
    scn = tmp_path / "six.toml"
    scn.write_text(scenario_text(TEN[:N], extra="[impairment]\nloss = 0.1\nseed = 5\n"))
    swarm = f"mon-{secrets.token_hex(4)}"
    port = free_tcp_port()
    rrd = tmp_path / "run.rrd"
    stats = tmp_path / "monitor.json"
    summary = tmp_path / "up.json"
    procs = Procs(tmp_path)
    try:
        procs.start("monitor", ["monitor", "--swarm", swarm, "--scenario", str(scn),
                                "--rrd", str(rrd), "--listen", loopback_endpoint(port),
                                "--no-multicast", "--insecure", "--exit-with-world", "--stats-json",
                                str(stats), "--duration", "120"])
        wait_for_text(procs, "monitor", "watching swarm", 60)
        up = procs.start("up", ["up", str(scn), "--swarm", swarm, "--connect",
                                loopback_endpoint(port), "--no-multicast", "--insecure",
                                "--no-monitor",
                                "--json", str(summary)])
        up.wait(timeout=120)
        procs.expected_dead.add("up")
        assert up.returncode == 0, procs.tail()
        procs.procs["monitor"].wait(timeout=30)
        procs.expected_dead.add("monitor")
        assert procs.procs["monitor"].returncode == 0, procs.tail()
    finally:
        procs.stop_all()
        procs.assert_none_left()
    yield rrd, json.loads(summary.read_text()), json.loads(stats.read_text())


@pytest.mark.timeout(200)
def test_monitor_recording_of_a_multi_process_run(recorded_run):
    from rdv.monitor.rerun_log import read_recording

    rrd, summary, stats = recorded_run
    assert summary["converged"]
    assert stats["stop"] == "world gone" and stats["bad_messages"] == 0
    assert stats["agents_seen"] == N and stats["frames"] > 3
    verify(rrd)
    d = read_recording(rrd)
    # one entity per agent: its beacon counters, and its text log (it left at the end)
    for i in range(N):
        b = d[f"/agents/{i}/beacons"]
        rows = np.array([r for r in b["Scalars:scalars"]])
        assert rows.shape[1] == 2 and (rows >= 0).all()
        assert rows[-1, 0] > 0                                  # it received beacons
        assert np.all(np.diff(b["sim_time"]) >= 0)
        texts = [t[0] for t in d[f"/agents/{i}/log"]["TextLog:text"]]
        assert any("left the swarm" in t or t.startswith("stopped: sent") for t in texts)
    total_dropped = sum(d[f"/agents/{i}/beacons"]["Scalars:scalars"][-1][1] for i in range(N))
    assert total_dropped > 0                                    # 10 % loss
    # the map: every agent, labelled by id
    agents = d["/map/agents"]
    labels = agents["Points2D:labels"]
    full = [k for k, lab in enumerate(labels) if sorted(lab) == sorted(map(str, range(N)))]
    assert full, labels[-3:]
    # the communication graph (logged with every frame): L = 1, so one edge per agent
    links = d["/map/links"]["LineStrips2D:strips"]
    assert len(links) == len(labels)
    k = full[-1]
    assert len(links[k]) == N
    pos = np.array(agents["Points2D:positions"][k])
    for edge in links[k]:                            # both ends are agents' positions
        assert all(np.min(np.linalg.norm(pos - np.array(p), axis=1)) < 1e-4 for p in edge)
    # metric series: diameter from the initial spread down to δ; d_xm ≥ 0; alive = N
    t = np.array(d["/metrics/diameter"]["sim_time"])
    diam = np.array([v[0] for v in d["/metrics/diameter"]["Scalars:scalars"]])
    init = np.array(TEN[:N])
    spread = max(np.linalg.norm(a - b) for a in init for b in init)
    assert t[0] < 0.5 and diam[0] == pytest.approx(spread, rel=0.05)
    assert diam[-1] <= 0.1 and np.all(np.diff(t) > 0)
    assert len(t) >= 0.5 * t[-1] * 4      # every metrics message (4 Hz sim), not per frame
    dxm = np.array([v[0] for v in d["/metrics/d_xm"]["Scalars:scalars"]])
    assert np.isfinite(dxm).all() and (dxm >= 0).all()
    alive = np.array([v[0] for v in d["/metrics/alive"]["Scalars:scalars"]])
    # All N alive when the swarm converged. (The last samples can fall in the teardown,
    # where agents stop while the world still publishes: the final one may be N − 1.)
    assert len(alive) == len(diam)
    converged_at = int(np.argmax(diam <= 0.1))
    assert alive[converged_at] == N and alive.max() == N, alive[-5:]
    loss = d["/impairment/loss"]["Scalars:scalars"][-1]
    assert loss == pytest.approx([0.1, 0.1])
    # what was dropped, against what was set: about the 10 % (the windows are short)
    swarm_lost = np.array([v[0] for v in d["/beacon_loss/swarm"]["Scalars:scalars"]])
    assert ((swarm_lost >= 0) & (swarm_lost <= 1)).all()
    assert np.median(swarm_lost) == pytest.approx(0.1, abs=0.07), swarm_lost
    for i in range(N):      # everyone heard others (no one isolated at the end)
        nb = [v[0] for v in d[f"/neighbours/agent/{i}"]["Scalars:scalars"]]
        assert 1 <= nb[-1] <= N - 1, nb


@pytest.mark.timeout(200)
def test_up_starts_the_monitor_headless_and_prints_how_to_open_the_file(tmp_path):
    """No display: `rdv up` records to <recordings_dir>/<swarm>.rrd (never the current
    directory) and prints the command that opens it, a command that works as typed
    (--no-monitor is checked in tests/unit/monitor/test_config.py)."""
    from rdv.monitor.rerun_log import read_recording

    scn = tmp_path / "four.toml"
    scn.write_text(scenario_text(TEN[:4]))
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["XDG_DATA_HOME"] = str(tmp_path / "data")
    swarm = f"upmon-{secrets.token_hex(4)}"
    log = tmp_path / "up.log"
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    with log.open("w") as f:
        p = subprocess.Popen([*RDV, "up", str(scn), "--swarm", swarm, "--no-multicast"],
                             cwd=cwd, env=env, stdout=f, stderr=subprocess.STDOUT,
                             start_new_session=True)
        try:
            p.wait(timeout=150)
        finally:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
    text = log.read_text()
    assert p.returncode == 0, text[-4000:]
    rrd = tmp_path / "data" / "rdv" / "recordings" / f"{swarm}.rrd"
    opener = text.split("open it with: ", 1)[1].splitlines()[0]
    assert shlex.split(opener)[-1] == str(rrd), text[-2000:]
    assert Path(shlex.split(opener)[0]).is_absolute()     # no activated venv needed
    assert "CONVERGED" in text
    assert list(cwd.iterdir()) == []
    verify(rrd)
    d = read_recording(rrd)
    assert {f"/agents/{i}/beacons" for i in range(4)} <= set(d)
    diam = [v[0] for v in d["/metrics/diameter"]["Scalars:scalars"]]
    assert diam[-1] <= 0.1 < diam[0]


@pytest.mark.timeout(120)
def test_bad_messages_are_counted_logged_once_per_source_and_never_crash(tmp_path):
    """Garbage, a spoofed sender and a valid beacon, published straight to the monitor."""
    from rdv.comms import codec, keys
    from rdv.comms.messages import Beacon
    from rdv.comms.session import Bus, SessionOptions

    swarm = f"monbad-{secrets.token_hex(4)}"
    port = free_tcp_port()
    stats = tmp_path / "stats.json"
    procs = Procs(tmp_path)
    bus = None
    try:
        procs.start("monitor", ["monitor", "--swarm", swarm, "--rrd", str(tmp_path / "b.rrd"),
                                "--listen", loopback_endpoint(port), "--no-multicast",
                                "--insecure", "--stats-json", str(stats), "--duration", "60"])
        wait_for_text(procs, "monitor", "watching swarm", 60)
        bus = Bus(SessionOptions(connect=(loopback_endpoint(port),), multicast=False))

        def beacon(src: int, seq: int) -> bytes:
            return codec.encode(Beacon(src=src, seq=seq, t=0.1 * seq, kind="single_integrator",
                                       position=(1.0, 2.0), velocity=(0.0, 0.0), heading=None,
                                       wall_ns=time.time_ns()))

        deadline = time.monotonic() + 30
        seq = 0
        while True:             # 3 s of traffic at 10 Hz
            bus.put(keys.beacon(swarm, 3), beacon(3, seq))
            bus.put(keys.beacon(swarm, 4), b"\x00garbage")
            bus.put(keys.beacon(swarm, 5), beacon(6, seq))          # spoofed: key 5, src 6
            bus.put(keys.links(swarm, 3), b"\xc1")
            seq += 1
            if seq >= 30:
                break
            assert time.monotonic() < deadline
            time.sleep(0.1)    # pacing the publisher (10 Hz), not a synchronisation
        os.killpg(procs.procs["monitor"].pid, signal.SIGTERM)
        procs.procs["monitor"].wait(timeout=30)
        procs.expected_dead.add("monitor")
    finally:
        if bus is not None:
            bus.close()
        procs.stop_all()
        procs.assert_none_left()
    s = json.loads(stats.read_text())
    assert s["stop"] == "SIGTERM" and s["frames"] > 0
    assert s["bad_messages"] >= 3              # at least one per bad source, all counted
    log = procs.log("monitor")
    assert s["agents_seen"] >= 1
    for key in (keys.beacon(swarm, 4), keys.beacon(swarm, 5), keys.links(swarm, 3)):
        assert log.count(f"bad message from {key}:") == 1, log
    assert "is not the owner of the key" in log
    assert s["rejected"].get("src", 0) >= 1 and s["rejected"].get("malformed", 0) >= 1, s
    verify(tmp_path / "b.rrd")
    from rdv.monitor.rerun_log import read_recording

    texts = [t[0] for t in read_recording(tmp_path / "b.rrd")["/monitor/log"]["TextLog:text"]]
    assert sum(t.startswith("bad message from") for t in texts) == 3, texts


@pytest.mark.timeout(240)
def test_the_recording_shows_who_is_isolated_and_losing_beacons_and_what_netem_set(tmp_path):
    """Four agents; `rdv netem` makes agent 2 deaf (loss 1) mid-run. Read back, the
    recording's impairment series steps to the loss set, agent 2's fraction dropped goes
    to 1 and its neighbour count to 0 while agent 0's stay as they were, the isolated
    count rises, and the swarm's fraction dropped with it."""
    from swarm_support import Observer, make_pki

    from rdv.monitor.rerun_log import read_recording

    swarm = f"monnet-{secrets.token_hex(4)}"
    scn = tmp_path / "four.toml"
    scn.write_text(scenario_text(TEN[:4]).replace("timeout = 200.0", "timeout = 2000.0"))
    rrd = tmp_path / "netem.rrd"
    procs = Procs(tmp_path)
    groups = ((0, 1, 2, 3),)                           # one agent process, one certificate
    obs = Observer(swarm, make_pki(tmp_path / "pki", swarm, groups), agent_groups=groups)
    z = obs.child_args()
    try:
        procs.start("monitor", ["monitor", "--swarm", swarm, "--scenario", str(scn), "--rrd",
                                str(rrd), "--counters-every", "0.2", *z])
        wait_for_text(procs, "monitor", "watching swarm", 60)
        procs.start("world", ["world", "--swarm", swarm, "--scenario", str(scn), "--speed",
                              "2", *z])
        procs.start("agents", ["agent", "--swarm", swarm, "--scenario", str(scn), "--ids",
                               "0,1,2,3", *z])
        obs.wait_for(lambda: all(obs.statuses.get(i) and len(obs.statuses[i][-1].table) == 3
                                 for i in range(4)), 90, "full tables", procs)
        obs.wait_for(lambda: obs.t >= 2.0, 90, "2 s of sim time before the change", procs)
        t_before = obs.t              # nothing stamped before this can have seen the change
        ne = subprocess.run([*RDV, "netem", "--swarm", swarm, "--agent", "2", "--loss", "1",
                             *z], capture_output=True, text=True, timeout=60)
        assert ne.returncode == 0, ne.stdout + ne.stderr
        t_change = obs.t              # applied (acknowledged) by now
        obs.wait_for(lambda: (s := obs.statuses[2][-1]).t > t_change + 3.0 and not s.table,
                     90, "agent 2's table to empty", procs)
        os.killpg(procs.procs["monitor"].pid, signal.SIGTERM)
        procs.procs["monitor"].wait(timeout=30)
        procs.expected_dead.add("monitor")
        assert procs.procs["monitor"].returncode == 0, procs.tail()
    finally:
        procs.stop_all()
        obs.close()
        procs.assert_none_left()
    verify(rrd)
    d = read_recording(rrd)

    def series(entity: str) -> tuple[np.ndarray, np.ndarray]:
        e = d[entity]
        return np.array(e["sim_time"]), np.array([v[0] if len(v) == 1 else v
                                                  for v in e["Scalars:scalars"]])

    _, loss_set = series("/impairment/loss")          # (min, max) over agents
    assert loss_set[0].tolist() == [0.0, 0.0] and loss_set[-1].tolist() == [0.0, 1.0]
    after = t_change + 0.5            # the change was in force (with the observer's lag)
    t2, lost2 = series("/beacon_loss/agent/2")
    # each point is the window since the agent's previous point
    assert (t2 < t_before).sum() >= 2 and lost2[t2 < t_before].max() < 0.05, \
        (t_before, t2, lost2)
    assert lost2[1:][t2[:-1] > after].min() == 1.0, (after, t2, lost2)
    _, lost0 = series("/beacon_loss/agent/0")
    assert lost0.max() < 0.05
    _, nb2 = series("/neighbours/agent/2")
    assert nb2.max() == 3 and nb2[-1] == 0
    assert series("/neighbours/agent/0")[1][-1] == 3
    ti, isolated = series("/neighbours/isolated")        # stamped with the monitor's clock
    # logged on each change: once the tables filled no one was isolated, then agent 2 was
    assert isolated[-1] == 1 and 0 in isolated, (ti, isolated)
    assert np.flatnonzero(isolated == 0)[0] < np.flatnonzero(isolated == 1)[-1]
    ts, swarm_lost = series("/beacon_loss/swarm")
    assert swarm_lost[ts < t_before].max() < 0.05
    # one of four hears nothing (each point is a window of readings: the median of them)
    assert np.median(swarm_lost[ts > after + 1.0]) == pytest.approx(0.25, abs=0.06), swarm_lost


@pytest.mark.timeout(120)
def test_serve_on_a_port_in_use_is_one_line_naming_serve(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run([*RDV, "monitor", "--swarm", "busy", "--serve", "--web-port",
                            str(port), "--insecure", "--no-multicast", "--duration", "5"],
                           capture_output=True, text=True, timeout=90, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rdv monitor: error: --serve: "), lines
    assert "Address already in use" in lines[0] and "Traceback" not in r.stderr
