"""The fixed-wing agent reads its vehicle's HEARTBEAT and refuses, in one line and with
exit status 2, a vehicle it cannot fly (here a PX4 quadrotor), before it joins a swarm.

The "vehicle" is a MAVLink endpoint in the test process that answers whoever speaks
with a PX4 multicopter's HEARTBEAT; the agent is a real ``rdv agent`` process, insecure on
Zenoh: it refuses before it joins any swarm.
"""

from __future__ import annotations

import subprocess
import time

import pytest
from swarm_support import RDV, REPO
from uav_support import free_udp_port

from rdv.mavlink.io import MavEndpoint
from rdv.mavlink.io import mavlink as mv

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]


def test_the_agent_refuses_a_px4_quadrotor(tmp_path) -> None:
    port = free_udp_port()
    fake = MavEndpoint(f"udpin:127.0.0.1:{port}", source_system=5, source_component=1)
    agent = subprocess.Popen([*RDV, "agent", "--swarm", "refuse-test", "--id", "5", "--kind",
                              "fixed_wing", "--mavlink", f"udpout:127.0.0.1:{port}",
                              "--origin", "47.4,8.5,400", "--no-multicast", "--insecure"],
                             cwd=REPO,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
    try:
        deadline = time.monotonic() + 30.0
        while agent.poll() is None and time.monotonic() < deadline:
            if fake.recv(0.1):                  # the agent spoke: answer as a PX4 quad
                fake.send(fake.mav.heartbeat_encode(
                    mv.MAV_TYPE_QUADROTOR, mv.MAV_AUTOPILOT_PX4,
                    mv.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6 << 16, mv.MAV_STATE_STANDBY, 3))
        out, _ = agent.communicate(timeout=15)
    finally:
        if agent.poll() is None:
            agent.kill()
            agent.communicate(timeout=10)
        fake.close()
    assert agent.returncode == 2, out
    lines = [line for line in out.splitlines() if "ERROR" in line]
    assert len(lines) == 1, out
    assert "is MAV_AUTOPILOT_PX4 MAV_TYPE_QUADROTOR" in lines[0]
    assert "flies ArduPlane" in lines[0]
    assert "Traceback" not in out
