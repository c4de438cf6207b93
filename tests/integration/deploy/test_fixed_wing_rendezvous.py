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
        p = subprocess.Popen([*RDV, "up", str(scn), "--swarm", swarm, "--no-multicast",
                              "--no-monitor", "--json", str(out)], cwd=REPO, stdout=f,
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
    # Faster than real time: the sim ran ahead of the wall clock.
    assert s["time_s"] > 2.0 * s["run_wall_s"], s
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
        assert f"[bridge {i}] rdv uav-bridge: system {i} (jsbsim c172x)" in text
        assert f"agent {i}: GUIDED, streaming setpoints" in text
        # Setpoints streamed at ≥ 10 Hz of sim time (20 Hz asked; a fix the agent reads
        # late, in one batch with the next, costs one).
        m = re.search(rf"agent {i} stopping \(SIGTERM\); (\d+) setpoints sent in ([\d.]+) s "
                      r"of vehicle time in GUIDED \(([\d.]+) Hz\)", text)
        assert m and float(m.group(2)) > 30.0 and float(m.group(3)) >= 10.0, text[-3000:]
    assert "Traceback" not in text
    # Nothing outlives the launcher: world, bridges and agents are all gone.
    assert len(seen) >= 7, sorted(seen)
    assert alive_pids(list(seen)) == []
