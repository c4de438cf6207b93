"""The world's start: it holds its clock at 0 for its quorum, and each join restarts the
wait, so agents that come up slowly one after another (a loaded machine) all make the
start, while a quorum that stops arriving is given up on after ``--start-timeout``.

The agents here are bare Zenoh sessions holding each agent's liveliness token (how the
world learns of a join); the world is a real ``rdv world`` process."""

from __future__ import annotations

import threading
import time

import pytest
from swarm_support import Procs, scenario_text

from rdv.comms import codec, keys
from rdv.comms.messages import Clock
from rdv.comms.session import Bus, SessionOptions, free_tcp_port

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

START_TIMEOUT_S = 8.0
GAP_S = 5.0          # between joins: each below the timeout, together above it


def _wait_log(procs: Procs, text: str, timeout_s: float) -> float:
    deadline = time.monotonic() + timeout_s
    while text not in procs.log("world"):
        procs.check_running()
        assert time.monotonic() < deadline, f"no {text!r} in the world's log\n{procs.tail()}"
        time.sleep(0.05)
    return time.monotonic()


def test_each_join_restarts_the_wait_and_a_stalled_quorum_is_given_up(tmp_path) -> None:
    swarm = f"start-{free_tcp_port()}"
    scn = tmp_path / "three.toml"
    scn.write_text(scenario_text([(0.0, 0.0), (4.0, 0.0), (0.0, 4.0)]).replace(
        "speed = 0.0", "speed = 1.0"))
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    procs = Procs(tmp_path)
    started = threading.Event()
    try:
        procs.start("world", ["world", "--swarm", swarm, "--scenario", str(scn), "--listen",
                              ep, "--no-multicast", "--insecure", "--start-timeout",
                              repr(START_TIMEOUT_S)])
        with Bus(SessionOptions(connect=(ep,), multicast=False),
                 open_timeout_s=60.0) as bus:
            bus.subscribe(keys.clock(swarm), lambda k, p: codec.decode(p, Clock).t > 0.0
                          and started.set())
            _wait_log(procs, "waiting for 3 agents", 60.0)
            joined = []
            for i in range(3):
                if joined:
                    time.sleep(GAP_S)      # the gap under test, not a synchronisation
                bus.declare_token(keys.alive(swarm, i))
                joined.append(_wait_log(procs, f"agent {i} joined", 30.0))
                assert not started.is_set() or i == 2, f"the clock started with {i + 1} of 3"
            assert joined[-1] - joined[0] > START_TIMEOUT_S       # longer than one wait
            assert started.wait(30.0), procs.tail()
            assert "starting anyway" not in procs.log("world")
    finally:
        procs.stop_all()
    procs.assert_none_left()

    # A quorum that never completes: one agent joins, then nobody for --start-timeout.
    swarm2, ep2 = f"{swarm}-b", f"tcp/127.0.0.1:{free_tcp_port()}"
    procs2 = Procs(tmp_path / "b")
    (tmp_path / "b").mkdir()
    try:
        procs2.start("world", ["world", "--swarm", swarm2, "--scenario", str(scn), "--listen",
                               ep2, "--no-multicast", "--insecure", "--start-timeout", "2"])
        with Bus(SessionOptions(connect=(ep2,), multicast=False),
                 open_timeout_s=60.0) as bus:
            _wait_log(procs2, "waiting for 3 agents", 60.0)
            bus.declare_token(keys.alive(swarm2, 0))
            t_join = _wait_log(procs2, "agent 0 joined", 30.0)
            t_gave_up = _wait_log(procs2, "none joined for 2 s; starting anyway", 30.0)
            assert t_gave_up - t_join >= 2.0 - 0.1
    finally:
        procs2.stop_all()
    procs2.assert_none_left()
