"""Three fixed-wing aircraft rendezvous as processes, faster than real time, on JSBSim.

``rdv up`` runs the world (the sim clock only), three real ``rdv uav-bridge`` processes
(JSBSim c172x, MAVLink 2 over UDP on ports chosen free at launch, ``--clock world``) and
three ``rdv agent --kind fixed_wing`` processes that fly them with pymavlink, all over
real Zenoh on loopback (explicit tcp endpoints, multicast off) under a fresh swarm name.
The aircraft start 1.1-1.6 km apart, flying away from or across one another, and must
end up orbiting one common centre: every aircraft within R + δ of it for a full orbit.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import signal
import subprocess
from pathlib import Path

import pytest
from swarm_support import RDV, REPO, alive_pids, descendants

pytestmark = pytest.mark.integration

jsbsim = pytest.importorskip("jsbsim")

SCENARIO = """
name = "three-aircraft"
dim = 3
geodetic_origin = [47.40, 8.50, 400.0]
[world]
speed = 8.0
clock_rate = 50.0
[convergence]
delta = 150.0
hold = 60.0
timeout = 500.0
[agent_defaults]
kind = "fixed_wing"
eps = 20.0
L = 2
gains = 0.08
rate = 10.0
control_rate = 20.0
stale = 6.0
aircraft = "c172x"
[[agents]]
id = 1
position = [0.0, 0.0, 600.0]
heading = 0.0
[[agents]]
id = 2
position = [1500.0, 300.0, 700.0]
heading = 1.6
[[agents]]
id = 3
position = [600.0, 1400.0, 800.0]
heading = 3.1
"""


@pytest.mark.timeout(150)
def test_three_jsbsim_aircraft_rendezvous_and_orbit_faster_than_real_time(tmp_path: Path):
    scn = tmp_path / "three.toml"
    scn.write_text(SCENARIO)
    out, log = tmp_path / "summary.json", tmp_path / "up.log"
    swarm = f"fw-{secrets.token_hex(4)}"
    seen: dict[int, object] = {}
    with log.open("w") as f:
        # -v: the children's INFO lines (their joins, modes and stops) are checked below.
        p = subprocess.Popen([*RDV, "up", str(scn), "--swarm", swarm, "--no-multicast",
                              "--no-monitor", "-v", "--json", str(out)], cwd=REPO, stdout=f,
                             stderr=subprocess.STDOUT, start_new_session=True)
        try:
            while True:                       # bounded waits, recording every descendant
                for k in descendants(p.pid):
                    seen[k.pid] = k
                try:
                    p.wait(timeout=0.5)
                    break
                except subprocess.TimeoutExpired:
                    continue
        finally:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
    text = log.read_text()
    assert p.returncode == 0, text[-5000:]
    s = json.loads(out.read_text())
    assert s["converged"] and s["reason"] == "converged", text[-5000:]
    orbit = s["orbit"]
    assert orbit["ids"] == [1, 2, 3]
    assert orbit["converged"] and orbit["spread_m"] <= orbit["limit_m"]
    assert orbit["limit_m"] == pytest.approx(orbit["loiter_radius_m"] + 150.0)
    # R from the turn limit of a C172 at 50 m/s and 30° of bank: v²/(g tan φ) ≈ 441 m.
    assert orbit["loiter_radius_m"] == pytest.approx(50.0 ** 2 / (9.81 * 0.57735), rel=1e-3)
    # Faster than real time: the sim ran ahead of the wall clock (how far ahead of it a
    # machine can run the bridges is bench_uav_bridge's to measure).
    assert s["time_s"] > s["run_wall_s"], s
    for i, a in s["agents"].items():
        assert a["final_status"], (i, a)
        # It stops on SIGTERM and exits 0; the launcher's 3 s grace before SIGKILL can run
        # out on a heavily loaded machine (seen at load ~50 on 2 cores), which is still a
        # clean stop: it had logged its stop and published its final status.
        assert a["exit_code"] == 0 or (a["exit_code"] == -9 and
                                       f"agent {i} stopping (SIGTERM)" in text), (i, a)
        assert a["sent"] > 100, (i, a)
        assert a["received"] > a["sent"], (i, a)       # it heard the two others
        # A beacon stamped > 5 sim s ahead of the agent's own (vehicle) clock is refused.
        # With the bridges keeping up there are none; a bridge that cannot sustain the
        # speed (a loaded machine: seen at load ~35 on 2 cores) flies behind the world's
        # clock, and its agent then refuses the others' beacons for a while. Bound it.
        assert a["rejected"] <= 0.25 * a["received"], (i, a)
    for i in (1, 2, 3):
        assert f"[bridge {i}] rdv uav-bridge: system {i} (arduplane, jsbsim c172x)" in text
        assert f"agent {i}: GUIDED, repositioning at 1 Hz" in text
    # The aircraft's own measures, not the world's zeros: all three flying, the path each
    # flew, repositions re-sent at about 1 Hz of vehicle time and none refused, the ArduPlane
    # bridges ignored nothing the agents sent, every link signed.
    assert s["alive"] == 3, s
    air = s["aircraft"]
    assert air["flying"] == 3
    for i in ("1", "2", "3"):
        a, agent = air["aircraft"][i], s["agents"][i]
        assert agent["travelled_m"] > 1000.0 and agent["final_position"] is not None, a
        assert a["interface"] == "reposition" and a["mode"] == "guided", a
        assert 0.8 <= a["command_rate_hz"] <= 1.3 and a["refused"] == 0, a
        assert a["bridge"]["autopilot"] == "arduplane" and a["bridge"]["signed"], a
        assert a["bridge"]["ignored_total"] == 0, a["bridge"]["ignored"]
        assert a["bridge"]["link"]["bad_signature"] == 0, a
        assert a["max_bridge_lag_s"] is not None, a
    # A degraded run says so (a loaded machine can make the bridges fall behind).
    assert ("DEGRADED" in text) == bool(s["degraded"]), (s["degraded"], text[-2000:])
    assert "Traceback" not in text
    # Nothing outlives the launcher: world, bridges and agents are all gone.
    assert len(seen) >= 7, sorted(seen)
    assert alive_pids(list(seen)) == []


@pytest.mark.timeout(150)
def test_an_aircraft_run_reports_and_records_the_aircraft(tmp_path: Path):
    """The same three aircraft on the point-mass flight model, with the monitor: progress,
    summary and recording show the aircraft (not the world's empty map and zeros), and
    the world does not take them for strangers."""
    from rdv.monitor.rerun_log import read_recording

    scn = tmp_path / "three.toml"
    scn.write_text(SCENARIO.replace('aircraft = "c172x"', 'aircraft = "c172x"\n'
                                    'backend = "pointmass"'))
    out, rrd = tmp_path / "summary.json", tmp_path / "run.rrd"
    swarm = f"fwr-{secrets.token_hex(4)}"
    p = subprocess.run([*RDV, "up", str(scn), "--swarm", swarm, "--no-multicast", "--rrd",
                        str(rrd), "--json", str(out)], cwd=REPO, capture_output=True, text=True,
                       timeout=140, start_new_session=True)
    text = p.stdout + p.stderr
    assert p.returncode == 0, text[-4000:]
    assert "not in the scenario" not in text
    assert "aircraft 3/3" in text and "alive 0/0" not in text          # progress
    s = json.loads(out.read_text())
    assert s["alive"] == 3 and s["aircraft"]["flying"] == 3
    assert all(a["travelled_m"] and a["travelled_m"] > 1000.0 for a in s["agents"].values())
    assert re.search(r"aircraft 1: reposition in guided, \d+ commands", text), text[-3000:]
    rec = read_recording(rrd)
    spread = [row[0] for row in rec["/aircraft/spread_m"]["Scalars:scalars"]]
    assert len(spread) > 20 and spread[-1] <= s["orbit"]["limit_m"]
    assert max(spread) > spread[-1] + 100.0                         # they came together
    aircraft = rec["/map/aircraft"]["Points2D:positions"]
    # the map shows the three aircraft while they fly (fewer while they start, and while
    # they stop: the monitor records the ends, so the last frames may hold one or two)
    assert max(len(rows) for rows in aircraft) == 3
    assert sum(len(rows) == 3 for rows in aircraft) > max(20, len(aircraft) // 2)
    assert rec["/aircraft/2/vehicle"]["Scalars:scalars"][-1][0] == pytest.approx(1.0, abs=0.3)
