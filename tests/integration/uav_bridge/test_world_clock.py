"""``--clock world``: the bridge steps on the world's sim clock (Zenoh), never ahead of it.

The test stands in for the world process: it publishes comms Clock messages on
``rdv/<swarm>/clock`` over a loopback Zenoh endpoint, and reads the bridge's sim time
back from its MAVLink telemetry (``time_boot_ms``).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from uav_support import bridge

from rdv.comms import codec, keys
from rdv.comms.messages import WORLD_ID, Clock
from rdv.comms.session import CONTROL, Bus, SessionOptions, free_tcp_port, loopback_endpoint
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.link import VehicleLink

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]

SWARM = "clocktest"
DT = 0.05


def test_bridge_follows_the_world_clock(tmp_path: Path) -> None:
    zport = free_tcp_port()
    world = Bus(SessionOptions(listen=(loopback_endpoint(zport),), multicast=False))
    pub = world.publisher(keys.clock(SWARM), CONTROL)  # as the world sends it
    seq = [0]

    def publish(t: float, speed: float = 0.0, rate: float = 0.0) -> None:
        seq[0] += 1
        pub.put(codec.encode(Clock(src=WORLD_ID, seq=seq[0], t=t, tick=round(t / DT), dt=DT,
                                   speed=speed, rate=rate, wall_ns=time.time_ns())))

    link = VehicleLink("udpin:127.0.0.1:0")
    port = link.endpoint.local_address[1]
    try:
        with bridge(tmp_path, "--mavlink", f"udpout:127.0.0.1:{port}", "--clock", "world",
                    "--connect", loopback_endpoint(zport), "--no-multicast", "--insecure",
                    "--backend",
                    "pointmass", sysid=31, swarm=SWARM) as b:
            # The bridge waits for the world's first tick; it starts its sim time there.
            deadline = time.monotonic() + 20.0
            while link.target_system is None and time.monotonic() < deadline:
                publish(20.0)
                link.poll(0.05)
            assert link.target_system == 31, "bridge never started on the world clock"
            assert link.set_message_interval("ATTITUDE", 1000) == mv.MAV_RESULT_ACCEPTED
            # Lockstep (speed 0): the bridge steps exactly up to each published time.
            for k in range(1, 41):
                t_world = 20.0 + k * DT
                publish(t_world)
                assert link.wait_for(lambda t, tw=t_world: t.vehicle_time_s is not None
                                     and t.vehicle_time_s >= tw - 0.021, 5.0), t_world
                assert link.telemetry.vehicle_time_s <= t_world + 1e-6
            # The world pauses: so does the aircraft (no step past 22.0).
            assert not link.wait_for(lambda t: (t.vehicle_time_s or 0) > 22.0 + 1e-6, 0.5)
            # Paced world (speed 1): extrapolate between ticks, at most one period ahead.
            publish(22.0 + DT, speed=1.0, rate=1.0)
            assert link.wait_for(lambda t: (t.vehicle_time_s or 0) >= 22.0 + DT - 0.021, 5.0)
            assert not link.wait_for(lambda t: (t.vehicle_time_s or 0) > 22.0 + 2 * DT + 0.021,
                                     0.5)
            assert b.alive()
            code, err, stats = b.stop()
        assert code == 0, err
        assert "following the world clock" in err and "starts at 20 s" in err
        assert stats is not None and stats["sim_time_s"] == pytest.approx(2 * DT + 2.0,
                                                                          abs=0.03)
    finally:
        link.close()
        world.close()
