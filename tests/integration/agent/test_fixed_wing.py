"""One fixed-wing agent and its vehicle as processes: what it publishes, and a dead link.

A real ``rdv uav-bridge`` (point-mass backend, its own clock at 10x, MAVLink 2 on a free
UDP port) and a real ``rdv agent --kind fixed_wing`` that flies it, on real Zenoh (the
test's session is the hub: explicit tcp endpoint, multicast off). The agent's beacons
carry its pose in the swarm's ENU frame at the given geodetic origin. Its vehicle is then
killed (the agent logs and counts the silence, and keeps its liveliness), and started
again with its clock back at 0 (the agent notices, re-enters GUIDED and flies on).

The bridge is the ArduPlane personality, and the agent sends it nothing it would ignore:
the bridge's count of ignored messages and fields stays zero.
"""

from __future__ import annotations

import json
import math
import secrets
import signal
import threading

import pytest
from swarm_support import Observer, Procs, make_pki
from uav_support import free_udp_port, wait_until

from rdv.comms import codec, keys
from rdv.comms.messages import Beacon

pytestmark = pytest.mark.integration

ORIGIN = "47.4,8.5,400"


def bridge_args(swarm: str, port: int, stats: str | None = None) -> list[str]:
    # Start 1 km east and 2 km north of the origin, 1000 m MSL = 600 m above it.
    lat = 47.4 + 2000.0 / 111_200.0
    lon = 8.5 + 1000.0 / (111_320.0 * math.cos(math.radians(47.4)))
    return ["uav-bridge", "--swarm", swarm, "--id", "5", "--backend", "pointmass",
            "--mavlink", f"udpin:127.0.0.1:{port}", "--speed", "10", "--lat", repr(lat),
            "--lon", repr(lon), "--alt-m", "1000", "--heading-deg", "90", "--origin", ORIGIN,
            *(["--stats-json", stats] if stats else [])]


@pytest.mark.timeout(120)
def test_agent_publishes_its_enu_pose_survives_a_dead_vehicle_and_resumes(tmp_path):
    swarm = f"fwa-{secrets.token_hex(4)}"
    obs = Observer(swarm, make_pki(tmp_path / "pki", swarm, ((5,),)))
    procs = Procs(tmp_path)
    beacons: list[Beacon] = []

    def on_beacon(key: str, payload: bytes) -> None:
        b = codec.decode(payload, Beacon)
        with obs.cond:
            beacons.append(b)
            obs.cond.notify_all()
    obs.bus.subscribe(keys.beacons_all(swarm), on_beacon)
    port = free_udp_port()
    try:
        procs.start("bridge", bridge_args(swarm, port))
        procs.start("agent", ["agent", "--swarm", swarm, "--id", "5", "--kind", "fixed_wing",
                              "--mavlink", f"udpout:127.0.0.1:{port}", "--origin", ORIGIN,
                              "--rate", "10", "--control-rate", "20", *obs.child_args()])
        obs.wait_for(lambda: 5 in obs.alive and len(beacons) >= 20, 60, "beacons", procs)
        b = beacons[-1]
        assert b.src == 5 and b.kind == "fixed_wing" and len(b.position) == 3
        x, y, z = b.position
        assert z == pytest.approx(600.0, abs=30.0)             # 1000 m MSL − 400 m origin
        assert math.hypot(x - 1000.0, y - 2000.0) < 50.0 * (b.t + 5.0)   # near its start
        assert math.hypot(*b.velocity[:2]) == pytest.approx(50.0, abs=8.0)
        assert obs.wait_for(lambda: 5 in obs.links, 10, "links", procs)
        assert wait_until(lambda: "GUIDED, repositioning" in procs.log("agent"), 20,
                          lambda: obs.wait_for(lambda: False or True, 0.2, "tick"))

        # Long enough on the first vehicle's clock that the second's restart at 0 is a
        # clear step back (the agent's set-up on reconnect takes a few sim seconds at 10x).
        obs.wait_for(lambda: beacons[-1].t > 15.0, 30, "15 s of vehicle time", procs)
        procs.kill("bridge")                                     # the vehicle is gone
        assert wait_until(lambda: "no telemetry for 3 s" in procs.log("agent"), 20,
                          lambda: obs.wait_for(lambda: True, 0.2, "tick")), procs.tail()
        assert procs.procs["agent"].poll() is None and 5 in obs.alive

        n_before = len(beacons)
        procs.expected_dead.discard("bridge")
        stats = tmp_path / "bridge2.json"
        procs.start("bridge", bridge_args(swarm, port, str(stats)))   # back, clock at 0 again
        assert wait_until(lambda: procs.log("agent").count("GUIDED, repositioning") >= 2,
                          40, lambda: obs.wait_for(lambda: True, 0.2, "tick")), procs.tail()
        log = procs.log("agent")
        assert "the vehicle is talking again" in log and "clock went back" in log
        obs.wait_for(lambda: len(beacons) >= n_before + 10, 20, "beacons again", procs)
        assert "Traceback" not in log

        agent = procs.procs["agent"]
        agent.send_signal(signal.SIGTERM)
        assert agent.wait(timeout=15) == 0, procs.tail()
        assert "1 silences, 1 clock jumps" in procs.log("agent")
        assert "0 refused" in procs.log("agent"), procs.tail()
        procs.kill("bridge", signal.SIGTERM)
        doc = json.loads(stats.read_text())
        assert doc["autopilot"] == "arduplane"
        assert doc["vehicle"]["commands_accepted"] >= 5, doc
        assert doc["vehicle"]["ignored_total"] == 0, doc["vehicle"]["ignored"]
        assert doc["final"]["mode"] == 15, doc          # GUIDED
    finally:
        procs.stop_all()
        obs.close()
    procs.assert_none_left()
    assert threading.active_count() >= 1
