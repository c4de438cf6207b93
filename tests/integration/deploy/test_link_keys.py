"""Every MAVLink link of an ``rdv up`` run has a signing key of its own: a thief who took
one aircraft's key (from the run directory, or that aircraft's companion computer)
commands that aircraft at most. Real ``rdv up``, real bridges and agents, real pymavlink:
with aircraft 1's key the thief is answered by bridge 1 and refused by bridge 2, which
counts each refused packet as a bad signature."""

from __future__ import annotations

import json
import os
import re
import secrets
import signal
import subprocess
import time
from pathlib import Path

import pytest
from swarm_support import RDV, REPO, descendants

from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.link import CommandTimeout, VehicleLink

pytestmark = pytest.mark.integration

SCENARIO = """
name = "two-aircraft"
dim = 3
geodetic_origin = [47.40, 8.50, 400.0]
[world]
speed = 2.0
clock_rate = 50.0
[convergence]
delta = 150.0
hold = 60.0
timeout = 3000.0
[agent_defaults]
kind = "fixed_wing"
eps = 20.0
L = 1
gains = 0.08
rate = 10.0
control_rate = 20.0
stale = 6.0
aircraft = "c172x"
backend = "pointmass"
[[agents]]
id = 1
position = [0.0, 0.0, 600.0]
heading = 0.0
[[agents]]
id = 2
position = [1500.0, 300.0, 700.0]
heading = 1.6
"""


def bridge_ports(up_pid: int, ids: tuple[int, ...]) -> dict[int, int]:
    """The UDP port each running bridge listens on (``--mavlink udpin:127.0.0.1:PORT``)."""
    out: dict[int, int] = {}
    for p in descendants(up_pid):
        try:
            argv = p.cmdline()
        except Exception:       # gone meanwhile
            continue
        if "uav-bridge" in argv and "--id" in argv:
            i = int(argv[argv.index("--id") + 1])
            url = argv[argv.index("--mavlink") + 1]
            m = re.fullmatch(r"udpin:127\.0\.0\.1:(\d+)", url)
            if i in ids and m:
                out[i] = int(m.group(1))
    return out


def wait_flying(up: subprocess.Popen, tmp: Path, timeout_s: float
                ) -> tuple[Path, dict[int, int]]:
    """Once both aircraft fly (rdv up's progress says so): the run directory holding the
    link keys, and both bridges' ports."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert up.poll() is None, "rdv up exited early:\n" + (tmp / "up.log").read_text()
        if "aircraft 2/2" in (tmp / "up.log").read_text():
            dirs = [d for d in tmp.glob("rdv-*") if (d / "mavlink-2.key").exists()]
            ports = bridge_ports(up.pid, (1, 2))
            assert dirs and len(ports) == 2, (dirs, ports)
            return dirs[0], ports
        time.sleep(0.1)        # polling a log file, bounded by the deadline
    raise AssertionError("the two aircraft never flew:\n" + (tmp / "up.log").read_text())


@pytest.mark.timeout(240)
def test_a_key_stolen_from_one_link_commands_no_other_aircraft(tmp_path):
    scn = tmp_path / "two.toml"
    scn.write_text(SCENARIO)
    out = tmp_path / "summary.json"
    swarm = f"lk-{secrets.token_hex(4)}"
    env = dict(os.environ, TMPDIR=str(tmp_path))          # the run directory lands here
    with (tmp_path / "up.log").open("w") as f:
        up = subprocess.Popen([*RDV, "up", str(scn), "--swarm", swarm, "--no-multicast",
                               "--no-monitor", "--json", str(out)], cwd=REPO, stdout=f,
                              stderr=subprocess.STDOUT, start_new_session=True, env=env)
    tries = 5
    try:
        run_dir, ports = wait_flying(up, tmp_path, 120)
        key_files = [run_dir / f"mavlink-{i}.key" for i in (1, 2)]
        assert all(k.stat().st_mode & 0o777 == 0o600 for k in key_files)
        key1, key2 = (bytes.fromhex(k.read_text().strip()) for k in key_files)
        assert key1 != key2 and not (run_dir / "mavlink.key").exists()
        # The thief: a ground station holding aircraft 1's key.
        for target, answered in ((1, True), (2, False)):
            gcs = VehicleLink(f"udpout:127.0.0.1:{ports[target]}", source_system=250,
                              signing_key=key1)
            gcs.target_system = target
            try:
                if answered:
                    assert gcs.request_message(mv.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == \
                        mv.MAV_RESULT_ACCEPTED
                else:
                    for _ in range(tries):
                        with pytest.raises(CommandTimeout):
                            gcs.command(mv.MAV_CMD_DO_SET_MODE, 1, 12, timeout_s=0.3,
                                        retries=1)
            finally:
                gcs.close()
    finally:
        if up.poll() is None:
            os.killpg(up.pid, signal.SIGTERM)
        up.wait(timeout=60)
    s = json.loads(out.read_text())
    links = {int(i): a["bridge"]["link"] for i, a in s["aircraft"]["aircraft"].items()}
    assert links[2]["bad_signature"] >= tries, links          # refused and counted
    assert links[1]["bad_signature"] == 0, links
    assert all(a["bridge"]["signed"] for a in s["aircraft"]["aircraft"].values())
    assert not run_dir.exists()                                # the keys went with it
