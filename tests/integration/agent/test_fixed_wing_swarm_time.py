"""The swarm's time with an emulated aircraft on the world's clock (``rdv uav-bridge
--clock world``): the agent stamps its fixes with the world's clock at the moment they
were taken (TIMESYNC ages them), which for a bridge that keeps up is the bridge's own time,
as before: its beacons sit on the world's clock, none is refused, and its own account of
swarm time − vehicle time stays within a few control periods."""

from __future__ import annotations

import re
import secrets
import signal

import pytest
from swarm_support import Observer, Procs, make_pki
from uav_support import free_udp_port

from rdv.comms import codec, keys
from rdv.comms.messages import Beacon
from rdv.deploy.up import vehicle_bridge_args
from rdv.scenario import load_scenario

pytestmark = pytest.mark.integration

SCENARIO = """
name = "one-aircraft"
dim = 3
geodetic_origin = [47.40, 8.50, 400.0]
[world]
speed = 2.0
clock_rate = 50.0
[convergence]
delta = 150.0
hold = 60.0
timeout = 500.0
[agent_defaults]
kind = "fixed_wing"
eps = 20.0
L = 1
gains = 0.08
rate = 10.0
control_rate = 20.0
stale = 6.0
backend = "pointmass"
[[agents]]
id = 4
position = [0.0, 0.0, 600.0]
heading = 0.0
"""


@pytest.mark.timeout(180)
def test_an_emulated_plane_on_the_world_clock_is_stamped_with_it(tmp_path):
    swarm = f"fwt-{secrets.token_hex(4)}"
    path = tmp_path / "one.toml"
    path.write_text(SCENARIO)
    scn = load_scenario(path)
    obs = Observer(swarm, make_pki(tmp_path / "pki", swarm, ((4,),)))
    procs = Procs(tmp_path)
    pairs: list[tuple[float, float]] = []        # (beacon t, world clock t on arrival)

    def on_beacon(key: str, payload: bytes) -> None:
        b = codec.decode(payload, Beacon)
        with obs.cond:
            pairs.append((b.t, obs.t))
            obs.cond.notify_all()
    obs.bus.subscribe(keys.beacons_all(swarm), on_beacon)
    port = free_udp_port()
    try:
        procs.start("world", ["world", "--swarm", swarm, "--scenario", str(path),
                              *obs.child_args()])
        procs.start("bridge", [*vehicle_bridge_args(swarm, scn, scn.agent(4), port),
                               *obs.child_args()])
        procs.start("agent", ["agent", "--swarm", swarm, "--id", "4", "--scenario",
                              str(path), "--mavlink", f"udpout:127.0.0.1:{port}",
                              *obs.child_args()])
        obs.wait_for(lambda: len(pairs) >= 200, 120, "200 beacons", procs)
        late = [abs(bt - wt) for bt, wt in pairs[20:]]
        assert max(late) < 1.0, max(late)               # on the world's clock
        status = obs.statuses[4][-1]
        assert status.rejected == 0 and "future" not in dict(status.rejections.by_reason)
        agent = procs.procs["agent"]
        agent.send_signal(signal.SIGTERM)
        assert agent.wait(timeout=15) == 0, procs.tail()
        log = procs.log("agent")
        assert "stamping with the world's clock" in log, log
        m = re.search(r"swarm time − vehicle time (-?[0-9.]+) s median", log)
        assert m is not None, log
        assert abs(float(m.group(1))) < 0.25, m.group(0)   # the bridge's own time, as before
    finally:
        procs.stop_all()
        obs.close()
    procs.assert_none_left()
