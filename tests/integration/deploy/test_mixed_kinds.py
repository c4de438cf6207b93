"""Ground swarms of bodies with a size as real processes over Zenoh on loopback, in
lockstep: rdv/scenario/scenarios/mixed.toml (four NADF double integrators, three cars
with a ±35° steering stop, three single integrators), once through `rdv up` (one process
per agent) and once as a world process and one process holding all ten agents with the
world's metrics read from the bus, where the swarm must gather and stay gathered; and
`rdv up cars` (twenty cars with a ±35° stop on the nearest-neighbour protocol)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rdv.kinds import KINDS

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[3]
SCENARIO = ROOT / "src" / "rdv" / "scenario" / "scenarios" / "mixed.toml"
def _start(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "rdv", *args], cwd=ROOT,
                            stdout=log.open("w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop(proc: subprocess.Popen, deadline_s: float = 10.0) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=deadline_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=deadline_s)


@pytest.mark.timeout(240)
def test_mixed_kinds_converge_with_rdv_up(tmp_path):
    """`rdv up mixed` (10 processes plus the world) converges."""
    import json

    out = tmp_path / "up.json"
    proc = _start(["up", str(SCENARIO), "--no-monitor", "--no-multicast", "--timeout", "120",
                   "--json", str(out)], tmp_path / "up.log")
    try:
        proc.wait(timeout=200)
    finally:
        _stop(proc)
    log = (tmp_path / "up.log").read_text()[-3000:]
    assert proc.returncode == 0, log
    s = json.loads(out.read_text())
    assert s["converged"] and s["alive"] == 10, log
    g = s["gathered"]
    assert g["radius_m"] <= g["limit_m"] and g["contacts"] == 0 and g["min_gap_m"] > 0.0, g


@pytest.mark.timeout(300)
def test_twenty_cars_with_a_steering_stop_gather_with_no_contact(tmp_path):
    """`rdv up cars`: twenty car processes, the world and the router; gathered within
    R_g with no contact ever, the cars' steering stopped at ±35°."""
    import json
    import math

    from rdv.scenario import load_scenario

    scn = load_scenario("cars")
    assert len(scn.agents) == 20
    assert all(KINDS["car"].control_params(dict(a.params.control)).law == "gather" and
               math.degrees(dict(a.params.control)["max_steer_rad"]) < 35.01
               for a in scn.agents)
    out = tmp_path / "up.json"
    proc = _start(["up", "cars", "--no-monitor", "--no-multicast", "--timeout", "200",
                   "--json", str(out)], tmp_path / "up.log")
    try:
        proc.wait(timeout=280)
    finally:
        _stop(proc)
    log = (tmp_path / "up.log").read_text()
    assert proc.returncode == 0, log[-4000:]
    s = json.loads(out.read_text())
    g = s["gathered"]
    assert s["converged"] and s["alive"] == 20, log[-4000:]
    assert g["radius_m"] <= g["limit_m"] == pytest.approx(scn.gather_radius_m)
    assert g["contacts"] == 0 and g["contact_events"] == [] and g["min_gap_m"] > 0.0, g
    assert "contact between" not in log
    assert "rdv up: GATHERED at" in log, log[-2000:]              # not "converged" to a point


@pytest.mark.timeout(240)
def test_mixed_kinds_converge_as_processes(tmp_path):
    from rdv.comms import codec, keys
    from rdv.comms.messages import Metrics
    from rdv.comms.session import Bus, SessionOptions, free_tcp_port
    from rdv.deploy.judge import ground_met, judge_params
    from rdv.scenario import load_scenario

    scn = load_scenario(SCENARIO)
    criterion = judge_params(scn, 1000.0)
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    swarm = f"mixed{os.getpid()}"
    t_max = 40.0
    world = _start(["world", "--swarm", swarm, "--scenario", str(SCENARIO), "--speed", "0",
                    "--max-time", str(t_max), "--listen", ep, "--no-multicast", "--insecure"],
                   tmp_path / "world.log")
    agents = None
    samples: list[tuple[float, float, int]] = []
    try:
        with Bus(SessionOptions(connect=(ep,), multicast=False)) as bus:
            bus.subscribe(keys.metrics(swarm), lambda k, p: samples.append(
                (lambda m: (m.t, ground_met(m, criterion), m.alive))(codec.decode(p, Metrics))))
            agents = _start(["agent", "--swarm", swarm, "--ids", "0-9", "--scenario",
                             str(SCENARIO), "--connect", ep, "--no-multicast", "--insecure"],
                            tmp_path / "agents.log")
            deadline = time.monotonic() + 200.0
            while world.poll() is None and time.monotonic() < deadline:
                time.sleep(0.2)
            assert world.poll() is not None, "world did not finish within the deadline"
    finally:
        if agents is not None:
            _stop(agents)
        _stop(world)
    logs = "\n".join(p.read_text()[-2000:] for p in tmp_path.glob("*.log"))
    assert samples, f"no metrics heard\n{logs}"
    samples.sort()
    assert samples[-1][0] >= t_max - 1.0, logs
    assert all(a == 10 for _, _, a in samples if _ > 1.0), "a body went missing"
    late = [(t, d) for t, d, _ in samples if t >= t_max - 15.0]
    assert late and all(ok for _, ok in late), (late, logs)
    # It really started spread out (the scenario's start spans > 30 m) and was not gathered
    # at first (the observer's subscription can reach the world a little after the clock
    # starts, so the first sample heard is not t = 0).
    import numpy as np
    from scipy.spatial.distance import pdist

    start = np.array([a.pose.position for a in scn.agents])
    assert pdist(start).max() > 30.0 > 2 * scn.gather_radius_m
    assert not samples[0][1], samples[:3]
