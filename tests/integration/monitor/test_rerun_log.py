"""rdv/monitor/rerun_log.py against the real Rerun SDK: frames of a mixed ground/air swarm go
to the right entities (map for the ground, 3-D with attitude for the aircraft), and the
file reads back with Rerun's own reader."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rdv.comms.messages import Beacon, Command, Links
from rdv.monitor import rerun_log as rl
from rdv.monitor.swarm_view import SwarmState, Trails

pytestmark = pytest.mark.integration


@pytest.mark.timeout(60)
def test_ground_on_the_map_aircraft_in_3d_with_attitude(tmp_path):
    path = tmp_path / "mixed.rrd"
    rec, url = rl.open_recording(rl.SinkSpec(rrd=path), air=True)
    assert url is None
    out = rl.MonitorLog(rec, air=True, trail_frames=1)
    st = SwarmState(default_eps_m=0.5)
    trails = Trails(every_s=0.1)
    for k in range(5):
        t = 0.1 * k
        st.on_beacon(Beacon(src=1, seq=k, t=t, kind="single_integrator",
                            position=(float(k), 0.0), velocity=(1.0, 0.0), heading=None,
                            wall_ns=1))
        st.on_beacon(Beacon(src=2, seq=k, t=t, kind="car", position=(0.0, float(k)),
                            velocity=(0.0, 1.0), heading=math.pi / 2, wall_ns=1))
        st.on_beacon(Beacon(src=7, seq=k, t=t, kind="pointmass_aircraft",
                            position=(10.0, 0.0, 100.0), velocity=(0.0, 20.0, 0.0),
                            heading=math.pi / 2, wall_ns=1))
        st.on_links(Links(src=1, seq=k, t=t, neighbours=(2,), guidance=(0.0, 1.0)))
        st.on_links(Links(src=7, seq=k, t=t, neighbours=(1,), guidance=(-1.0, 0.0, 0.0)))
        st.on_command(Command(src=7, seq=k, t=t, kind="pointmass_aircraft",
                              u=(1.0, 1.0, 0.3), next_t=t + 0.1))
        st.on_clock(t)
        out.frame(st.frame(), trails)
    out.metrics([0.0, 0.4], [1.0, 0.5], [10.0, 5.0], [3.0, 3.0])
    out.beacons(0.4, 1, 40, 2, loss=0.05, neighbours=2)
    out.beacons(0.4, 2, 40, 0, loss=None, neighbours=0)
    out.swarm_loss(0.4, 0.025)
    out.isolated(0.4, 1)
    out.impairment(0.4, {"loss": (0.0, 0.3), "delay_s": (0.0, 0.5)})
    out.agent_text(0.4, 7, "WARN", "stale neighbour")
    out.close()
    r = subprocess.run([str(Path(sys.executable).with_name("rerun")), "rrd", "verify", str(path)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    d = rl.read_recording(path)
    assert d["/map/agents"]["Points2D:labels"][-1] == ["1", "2"]          # ground only
    assert len(d["/world3d/agents"]["Points3D:positions"][-1]) == 3      # everyone in 3-D
    assert d["/map/links"]["LineStrips2D:strips"][-1] == [[[4.0, 0.0], [0.0, 4.0]]]
    assert len(d["/world3d/links"]["LineStrips3D:strips"][-1]) == 2
    tf = d["/world3d/aircraft/7"]
    np.testing.assert_allclose(tf["Transform3D:translation"][-1], [[10.0, 0.0, 100.0]])
    q = np.array(tf["Transform3D:quaternion"][-1][0])       # heading 90°, bank 0.3 rad
    x, y, z, w = q
    nose = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])
    np.testing.assert_allclose(nose, [0.0, 1.0, 0.0], atol=1e-6)
    assert "static:Boxes3D:half_sizes" in d["/world3d/aircraft/7/body"]
    assert len(d["/map/trails"]["LineStrips2D:strips"][-1][0]) == 5
    assert d["/metrics/diameter"]["sim_time"] == [0.0, 0.4]
    assert d["/agents/1/beacons"]["Scalars:scalars"] == [[40.0, 2.0]]
    assert d["/beacon_loss/agent/1"]["Scalars:scalars"] == [[0.05]]
    assert "Scalars:scalars" not in d["/beacon_loss/agent/2"]           # no window yet
    assert d["/neighbours/agent/2"]["Scalars:scalars"] == [[0.0]]
    assert d["/beacon_loss/swarm"]["Scalars:scalars"] == [[0.025]]
    assert d["/neighbours/isolated"]["Scalars:scalars"] == [[1.0]]
    assert d["/impairment/loss"]["Scalars:scalars"] == [[0.0, 0.3]]
    # the map's axes: mirrored in y for the 2-D view (north up), z up in 3-D
    assert d["/map"]["static:Transform3D:scale"] == [[[1.0, -1.0, 1.0]]]
    assert "static:ViewCoordinates:xyz" in d["/world3d"]
    assert d["/agents/7/log"]["TextLog:level"] == [["WARN"]]
    # the guidance arrows: agent 1's (0, 1) from its position; the car has no links
    assert d["/map/guidance"]["Arrows2D:vectors"][-1] == [[0.0, 1.0]]


@pytest.mark.timeout(60)
def test_bodies_with_a_size_are_drawn_to_scale_with_their_gaps_and_contacts(tmp_path):
    path = tmp_path / "sized.rrd"
    rec, _ = rl.open_recording(rl.SinkSpec(rrd=path), air=False)
    out = rl.MonitorLog(rec, air=False, body_radii_m={1: 0.3})
    st = SwarmState(default_eps_m=0.5)
    for src, x in ((1, 0.0), (2, 2.0)):
        st.on_beacon(Beacon(src=src, seq=0, t=0.0, kind="car", position=(x, 0.0),
                            velocity=(0.0, 0.0), heading=0.0, wall_ns=1))
    st.on_clock(0.0)
    out.frame(st.frame())
    out.contacts([0.0, 0.5], [0.4, -0.05], [0.0, 1.0])
    out.close()
    d = rl.read_recording(path)
    assert d["/map/agents"]["Points2D:radii"][-1] == pytest.approx([0.3, 0.15])  # 2: default
    assert d["/metrics/gap"]["Scalars:scalars"] == [[0.4], [-0.05]]
    assert d["/metrics/contacts"]["sim_time"] == [0.0, 0.5]
