"""The fixed-wing agent flies its vehicle over TCP and over a serial line, as processes.

A real ``rdv uav-bridge`` (point-mass backend, its own clock at 10x, the ArduPlane
personality) and a real ``rdv agent --kind fixed_wing`` on real Zenoh (the test's session
is the hub, mutual TLS):

* the bridge listens on ``tcpin:`` as SITL's SERIALn ports do, the agent connects with
  ``tcp:``; the bridge is killed (the connection drops, as when an autopilot reboots) and
  started again on the same port: the agent reconnects and flies on;
* the bridge and the agent each open one end of a serial cable (two pseudo-terminals
  joined back to back, :class:`pty_support.NullModem`, relaying in 23-byte pieces), at
  921600 baud, MAVLink signed: the agent's DO_REPOSITIONs are ACCEPTED and flown (the
  aircraft leaves FBWB's straight line and circles in GUIDED).

In both, the bridge ignored nothing the agent sent.
"""

from __future__ import annotations

import itertools
import json
import math
import secrets
import signal

import pytest
from pty_support import NullModem
from swarm_support import Observer, Procs, make_pki
from uav_support import wait_until

from rdv.comms import codec, keys
from rdv.comms.messages import Beacon, VehicleStatus
from rdv.comms.session import free_tcp_port
from rdv.mavlink.io import write_signing_key_file

pytestmark = pytest.mark.integration

ORIGIN = "47.4,8.5,400"


def bridge_args(swarm: str, mavlink: str, stats: str, *extra: str) -> list[str]:
    return ["uav-bridge", "--swarm", swarm, "--id", "5", "--backend", "pointmass",
            "--mavlink", mavlink, "--speed", "10", "--lat", "47.41", "--lon", "8.51",
            "--alt-m", "1000", "--heading-deg", "90", "--origin", ORIGIN,
            "--stats-json", stats, *extra]


def agent_args(swarm: str, mavlink: str, obs: Observer, *extra: str) -> list[str]:
    return ["agent", "--swarm", swarm, "--id", "5", "--kind", "fixed_wing", "--mavlink",
            mavlink, "--origin", ORIGIN, "--rate", "10", "--control-rate", "20", *extra,
            *obs.child_args()]


class Swarm:
    """The observer (the hub), its beacon and vehicle-status records, and the children."""

    def __init__(self, tmp_path, name: str) -> None:
        self.name = f"{name}-{secrets.token_hex(4)}"
        self.obs = Observer(self.name, make_pki(tmp_path / "pki", self.name, ((5,),)))
        self.procs = Procs(tmp_path)
        self.beacons: list[Beacon] = []
        self.vehicle: list[VehicleStatus] = []
        self.obs.bus.subscribe(keys.beacons_all(self.name), self._record(Beacon, self.beacons))
        self.obs.bus.subscribe(keys.vehicle(self.name, 5),
                               self._record(VehicleStatus, self.vehicle))

    def _record(self, cls, into):
        def cb(key: str, payload: bytes) -> None:
            m = codec.decode(payload, cls)
            with self.obs.cond:
                into.append(m)
                self.obs.cond.notify_all()
        return cb

    def wait(self, pred, timeout_s: float, what: str):
        return self.obs.wait_for(pred, timeout_s, what, self.procs)

    def log_has(self, name: str, text: str, timeout_s: float, count: int = 1) -> bool:
        return wait_until(lambda: self.procs.log(name).count(text) >= count, timeout_s,
                          lambda: self.obs.wait_for(lambda: True, 0.2, "tick"))

    def stop_agent(self) -> str:
        agent = self.procs.procs["agent"]
        agent.send_signal(signal.SIGTERM)
        assert agent.wait(timeout=15) == 0, self.procs.tail()
        return self.procs.log("agent")

    def close(self) -> None:
        self.procs.stop_all()
        self.obs.close()
        self.procs.assert_none_left()


def turned_rad(beacons: list[Beacon]) -> float:
    """The course the aircraft turned through, summed over successive beacons."""
    total = 0.0
    for a, b in itertools.pairwise(beacons):
        ca = math.atan2(a.velocity[1], a.velocity[0])
        cb = math.atan2(b.velocity[1], b.velocity[0])
        total += abs(math.remainder(cb - ca, 2 * math.pi))
    return total


@pytest.mark.timeout(150)
def test_agent_flies_a_tcpin_bridge_over_tcp_and_reconnects_when_it_restarts(tmp_path):
    s = Swarm(tmp_path, "fwtcp")
    port = free_tcp_port()
    stats1, stats2 = tmp_path / "bridge1.json", tmp_path / "bridge2.json"
    try:
        s.procs.start("bridge", bridge_args(s.name, f"tcpin:127.0.0.1:{port}", str(stats1)))
        s.procs.start("agent", agent_args(s.name, f"tcp:127.0.0.1:{port}", s.obs))
        s.wait(lambda: 5 in s.obs.alive and len(s.beacons) >= 20, 60, "beacons")
        assert s.log_has("agent", "GUIDED, repositioning", 20), s.procs.tail()
        assert f"on tcpin:127.0.0.1:{port}" in s.procs.log("bridge")
        s.wait(lambda: s.beacons[-1].t > 15.0, 30, "15 s of vehicle time")

        s.procs.kill("bridge")                         # the connection drops
        # (a reset or an end of stream, as the kernel closes the killed bridge's socket)
        assert s.log_has("agent", f"tcp:127.0.0.1:{port}: ", 20) and s.log_has(
            "agent", "; reconnecting", 20), s.procs.tail()
        assert s.log_has("agent", "no telemetry for 3 s", 20), s.procs.tail()
        n_before = len(s.beacons)
        s.procs.expected_dead.discard("bridge")
        s.procs.start("bridge", bridge_args(s.name, f"tcpin:127.0.0.1:{port}", str(stats2)))
        assert s.log_has("agent", "GUIDED, repositioning", 40, count=2), s.procs.tail()
        log = s.procs.log("agent")
        assert "the vehicle is talking again" in log
        assert log.count(f"MAVLink tcp:127.0.0.1:{port}: link up") == 2, log
        s.wait(lambda: len(s.beacons) >= n_before + 10, 30, "beacons again")

        log = s.stop_agent()
        assert "Traceback" not in log
        assert "1 silences" in log and "0 refused" in log, log[-2000:]
        s.procs.kill("bridge", signal.SIGTERM)
        doc = json.loads(stats2.read_text())
        assert doc["link"]["connections"] == 1 and doc["link"]["clients_refused"] == 0, doc
        assert doc["link"]["bad_data"] == 0 and doc["link"]["truncated"] == 0, doc["link"]
        assert doc["vehicle"]["commands_accepted"] >= 5, doc
        assert doc["vehicle"]["ignored_total"] == 0, doc["vehicle"]["ignored"]
        assert doc["final"]["mode"] == 15, doc                      # GUIDED
    finally:
        s.close()


@pytest.mark.timeout(150)
def test_agent_flies_the_bridge_over_a_serial_null_modem(tmp_path):
    s = Swarm(tmp_path, "fwserial")
    key = tmp_path / "mavlink.key"
    write_signing_key_file(key, secrets.token_bytes(32))
    stats = tmp_path / "bridge.json"
    try:
        with NullModem(chunk=23) as cable:
            fc_end, companion_end = cable.paths
            s.procs.start("bridge", bridge_args(s.name, f"{fc_end},921600", str(stats),
                                                "--signing-key-file", str(key)))
            s.procs.start("agent", agent_args(s.name, f"serial:{companion_end}:921600", s.obs,
                                              "--signing-key-file", str(key)))
            s.wait(lambda: 5 in s.obs.alive and len(s.beacons) >= 10, 60, "beacons")
            assert s.log_has("agent", "GUIDED, repositioning", 20), s.procs.tail()
            assert f"on serial:{fc_end}:921600, signed" in s.procs.log("bridge")
            # Flown: in FBWB it flew a straight line east; the guided loiter circles.
            t0 = s.beacons[-1].t
            s.wait(lambda: s.beacons[-1].t > t0 + 30.0 and turned_rad(
                [b for b in s.beacons if b.t >= t0]) > math.pi, 60, "a half circle turned")
            s.wait(lambda: s.vehicle and s.vehicle[-1].commands_sent >= 10, 30,
                   "ten repositions")
            v = s.vehicle[-1]
            assert v.mode == "guided" and v.interface == "reposition" and v.refused == 0, v
            log = s.stop_agent()
            s.procs.kill("bridge", signal.SIGTERM)
            assert min(cable.bytes_relayed) > 1000, cable.bytes_relayed   # both ways
        assert "Traceback" not in log and "0 refused" in log, log[-2000:]
        doc = json.loads(stats.read_text())
        assert doc["signed"] and doc["link"]["connections"] == 1, doc
        for k in ("bad_data", "truncated", "unsigned_rejected", "bad_signature"):
            assert doc["link"][k] == 0, doc["link"]
        assert doc["vehicle"]["commands_accepted"] >= 10, doc["vehicle"]
        # The agent asks for EKF_STATUS_REPORT, which ArduPlane streams and today's
        # emulator refuses (issue 17; the agent then gates its position without it).
        refused = doc["vehicle"]["commands_refused"]
        assert refused == 0 or (refused == 1 and "EKF_STATUS_REPORT (MAV_RESULT_DENIED)"
                                in log), (doc["vehicle"], log[-2000:])
        assert doc["vehicle"]["ignored_total"] == 0, doc["vehicle"]["ignored"]
        assert doc["final"]["mode"] == 15, doc                      # GUIDED
    finally:
        s.close()
