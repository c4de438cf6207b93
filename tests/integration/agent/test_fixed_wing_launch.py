"""``rdv agent --launch`` on today's emulator, which starts armed and in the air: the launch
step sees there is nothing to launch and the agent goes on, taking over in GUIDED; what
it sends on the way (its streams, TIMESYNC, a parameter read) is all the bridge's
ArduPlane personality knows: it ignores nothing."""

from __future__ import annotations

import json
import math
import secrets
import signal

import pytest
from swarm_support import Observer, Procs, make_pki
from uav_support import free_udp_port

pytestmark = pytest.mark.integration

ORIGIN = "47.4,8.5,400"


@pytest.mark.timeout(120)
def test_launch_on_an_emulated_plane_in_the_air_has_nothing_to_launch(tmp_path):
    swarm = f"fwl-{secrets.token_hex(4)}"
    obs = Observer(swarm, make_pki(tmp_path / "pki", swarm, ((7,),)))
    procs = Procs(tmp_path)
    port = free_udp_port()
    stats = tmp_path / "bridge.json"
    lat = 47.4 + 1000.0 / 111_200.0
    lon = 8.5 + 500.0 / (111_320.0 * math.cos(math.radians(47.4)))
    try:
        procs.start("bridge", ["uav-bridge", "--swarm", swarm, "--id", "7", "--backend",
                               "pointmass", "--mavlink", f"udpin:127.0.0.1:{port}",
                               "--speed", "10", "--lat", repr(lat), "--lon", repr(lon),
                               "--alt-m", "1000", "--heading-deg", "0", "--origin", ORIGIN,
                               "--stats-json", str(stats)])
        procs.start("agent", ["agent", "--swarm", swarm, "--id", "7", "--kind",
                              "fixed_wing", "--mavlink", f"udpout:127.0.0.1:{port}",
                              "--origin", ORIGIN, "--launch", *obs.child_args()])
        obs.wait_for(lambda: "GUIDED, repositioning" in procs.log("agent"), 90,
                     "the take-over in GUIDED", procs)
        log = procs.log("agent")
        assert "launch: nothing to launch: already armed and flying" in log, log
        assert "TKOFF_ALT" not in log and "launch: armed" not in log, log  # no step taken
        agent = procs.procs["agent"]
        agent.send_signal(signal.SIGTERM)
        assert agent.wait(timeout=15) == 0, procs.tail()
        assert "0 refused" in procs.log("agent")
        procs.kill("bridge", signal.SIGTERM)
        doc = json.loads(stats.read_text())
        assert doc["vehicle"]["ignored_total"] == 0, doc["vehicle"]["ignored"]
        assert doc["final"]["mode"] == 15, doc          # GUIDED
    finally:
        procs.stop_all()
        obs.close()
    procs.assert_none_left()
