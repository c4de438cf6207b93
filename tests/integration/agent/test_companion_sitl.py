"""The fixed-wing agent on a real ArduPlane 4.6.2 (SITL): safe and correct as a companion.

Each test starts its own ArduPilot SITL plane(s) (``sitl_support``: a free instance, its
own directory, stopped by its process group), with SERIAL0 on TCP without waiting for a
client, and SERIAL1/SERIAL2 as UDP clients of ports the test listens on: SERIAL1 is the
agent's link (``rdv agent --mavlink udpin:…``), SERIAL2 a ground station's
(:class:`rdv.mavlink.link.VehicleLink` in the test process). The agents are real ``rdv
agent`` processes on real Zenoh (the test's observer is the swarm's router, mutual TLS).

* an agent started before the autopilot's first fix waits for it (saying so), launches
  with ``--launch`` and flies: every command accepted, no position from 0/0;
* an agent never arms a plane on the ground, nor puts it in GUIDED, disarmed for minutes
  of the vehicle's time, nor armed on the runway; it says what it waits for;
* an operator's LOITER (from the ground station's link) is respected, with no command
  after it, and GUIDED given back is resumed (the plane launched by the ground station
  with :func:`rdv.mavlink.launch.launch`);
* on its own link, after the agent's set-up only what it asked for arrives;
* two planes booted half a minute apart fly in one swarm time (a world process).
"""

from __future__ import annotations

import collections
import math
import secrets
import signal
import socket
import time
from pathlib import Path

import pytest
from sitl_support import Sitl, requires_sitl
from swarm_support import Observer, Procs, make_pki
from uav_support import free_udp_port

from rdv.comms import codec, keys
from rdv.comms.messages import Beacon, VehicleStatus
from rdv.mavlink.intervals import (
    EVENT_MESSAGES,
    PROTOCOL_MESSAGES,
    STREAM_MESSAGES,
    Streams,
    agent_streams,
)
from rdv.mavlink.launch import launch
from rdv.mavlink.link import VehicleLink
from rdv.mavlink.protocol import MODES

pytestmark = [pytest.mark.integration, requires_sitl]

HOME = (47.397742, 8.545594, 488.0, 90.0)
ORIGIN = "47.397742,8.545594,488"
GUIDED, LOITER = MODES["GUIDED"], MODES["LOITER"]

# The SITL plane (plane.parm: AIRSPEED_CRUISE 22, AIRSPEED_MIN 10, AIRSPEED_MAX 30) as a
# swarm of fixed-wing agents: cruise 22 m/s, R = v²/(g tan 30°) ≈ 85 m.
SCENARIO = """
name = "sitl-planes"
dim = 3
geodetic_origin = [47.397742, 8.545594, 488.0]
[world]
speed = 1.0
[convergence]
delta = 100.0
hold = 30.0
timeout = 600.0
[agent_defaults]
kind = "fixed_wing"
eps = 20.0
L = 1
gains = 0.08
rate = 5.0
control_rate = 10.0
stale = 6.0
[agent_defaults.control]
cruise_mps = 22.0
v_min_mps = 12.0
v_max_mps = 28.0
loiter_bank_rad = 0.5235987755982988
[[agents]]
id = 1
position = [0.0, 0.0, 0.0]
[[agents]]
id = 2
position = [0.0, 0.0, 0.0]
"""


def plane(tmp: Path, name: str, *, speedup: float, sysid: int = 1,
          serials: dict[int, int] | None = None,
          home: tuple[float, float, float, float] = HOME) -> Sitl:
    """A SITL plane whose SERIALn (n in ``serials``) sends to UDP port serials[n]; SERIAL0
    on TCP, not waiting for a client (so its clock runs from the start)."""
    args = ["--serial0", "tcp:0"]
    for n, port in (serials or {}).items():
        args += [f"--serial{n}", f"udpclient:127.0.0.1:{port}"]
    return Sitl(tmp / name, model="plane", sysid=sysid, home=home, speedup=speedup,
                extra_args=tuple(args))


def agent_args(swarm: str, i: int, port: int, scenario: Path, obs: Observer,
               *extra: str) -> list[str]:
    return ["agent", "--swarm", swarm, "--id", str(i), "--scenario", str(scenario),
            "--mavlink", f"udpin:127.0.0.1:{port}", *extra, *obs.child_args()]


class Recorder:
    """Beacons and vehicle statuses of the swarm, as the observer's thread receives them."""

    def __init__(self, obs: Observer) -> None:
        self.obs = obs
        self.beacons: dict[int, list[Beacon]] = collections.defaultdict(list)
        self.vehicle: dict[int, list[VehicleStatus]] = collections.defaultdict(list)
        obs.bus.subscribe(keys.beacons_all(obs.swarm), self._on(Beacon, self.beacons))
        obs.bus.subscribe(keys.vehicles_all(obs.swarm), self._on(VehicleStatus, self.vehicle))

    def _on(self, cls, into):  # type: ignore[no-untyped-def]
        def cb(key: str, payload: bytes) -> None:
            msg = codec.decode(payload, cls)
            with self.obs.cond:
                into[msg.src].append(msg)
                self.obs.cond.notify_all()
        return cb

    def last_vehicle(self, i: int) -> VehicleStatus | None:
        return self.vehicle[i][-1] if self.vehicle[i] else None


def gcs(port: int) -> VehicleLink:
    """A ground station on a SITL serial port that sends to ``port``."""
    link = VehicleLink(f"udpin:127.0.0.1:{port}", source_system=254, source_component=190)
    link.wait_heartbeat(timeout_s=60.0)
    return link


def pump_until(link: VehicleLink, pred, timeout_s: float, what: str,  # type: ignore[no-untyped-def]
               streams: Streams | None = None) -> None:
    """Poll ``link`` (its heartbeat kept going, and ``streams`` watched) until ``pred()``
    or fail."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        link.poll(0.02)
        link.tick()
        if streams is not None:
            streams.watch()
        if pred():
            return
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")


def vehicle_time(link: VehicleLink) -> float:
    return link.telemetry.vehicle_time_s or 0.0


@pytest.fixture
def swarm_env(tmp_path: Path):  # type: ignore[no-untyped-def]
    swarm = f"sitl-{secrets.token_hex(4)}"
    scenario = tmp_path / "planes.toml"
    scenario.write_text(SCENARIO)
    obs = Observer(swarm, make_pki(tmp_path / "pki", swarm, ((1,), (2,))))
    procs = Procs(tmp_path)
    rec = Recorder(obs)
    yield swarm, scenario, obs, procs, rec
    procs.stop_all()
    obs.close()
    procs.assert_none_left()


# ------------------------------------------------------------------ before the first fix

def wait_bound(port: int, procs: Procs, timeout_s: float) -> None:
    """Until a process listens on UDP ``port`` (binding it fails)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        procs.check_running()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sk:
            try:
                sk.bind(("127.0.0.1", port))
            except OSError:
                return
        time.sleep(0.05)     # polling for the agent's socket, bounded by the deadline
    raise AssertionError(f"nothing listens on UDP {port} after {timeout_s:g} s")


@pytest.mark.timeout(480)
def test_sitl_agent_started_before_the_first_fix_launches_and_flies(tmp_path, swarm_env):
    swarm, scenario, obs, procs, rec = swarm_env
    port = free_udp_port()
    # The agent first, listening; then the autopilot boots (its first fix ~10 s later).
    procs.start("agent", agent_args(swarm, 1, port, scenario, obs, "--launch",
                                    "--launch-alt", "60"))
    wait_bound(port, procs, 60)
    with plane(tmp_path, "p1", speedup=1.0, serials={1: port}):
        obs.wait_for(lambda: "waiting for the vehicle's position" in procs.log("agent"),
                     120, "the agent to say it waits for a position", procs)
        log = procs.log("agent")
        assert "a 3D GPS fix (GPS_RAW_INT fix type" in log, log      # before its first fix
        obs.wait_for(lambda: "launch: launched" in procs.log("agent"), 300, "the launch",
                     procs)
        obs.wait_for(lambda: "GUIDED, repositioning" in procs.log("agent"), 120,
                     "the take-over in GUIDED", procs)
        obs.wait_for(lambda: (v := rec.last_vehicle(1)) is not None and v.mode == "guided"
                     and v.commands_sent >= 10, 120, "10 repositions in GUIDED", procs)
        v = rec.last_vehicle(1)
        assert v.refused == 0, procs.tail()
        beacons = rec.beacons[1]
        assert beacons
        for b in beacons:              # never a position from lat 0, lon 0
            assert math.hypot(b.position[0], b.position[1]) < 5000.0, b
            assert -50.0 < b.position[2] < 500.0, b
        assert max(b.position[2] for b in beacons[-5:]) > 40.0    # up at its take-off alt
        agent = procs.procs["agent"]
        agent.send_signal(signal.SIGTERM)
        assert agent.wait(timeout=20) == 0, procs.tail()
        log = procs.log("agent")
        assert "0 refused" in log and "Traceback" not in log, log[-3000:]
        assert "stamping with its own clock" in log      # no world: its own clock


# ------------------------------------------------------------------ never on the ground

@pytest.mark.timeout(420)
def test_sitl_agent_never_arms_or_guides_a_plane_on_the_ground(tmp_path, swarm_env):
    swarm, scenario, obs, procs, rec = swarm_env
    port, gcs_port = free_udp_port(), free_udp_port()
    with plane(tmp_path, "p1", speedup=10.0, serials={1: port, 2: gcs_port}):
        ground = gcs(gcs_port)
        try:
            procs.start("agent", agent_args(swarm, 1, port, scenario, obs))
            seen: set[tuple[bool, int]] = set()

            def watch() -> bool:
                t = ground.telemetry
                seen.add((bool(t.armed), int(t.mode or 0)))
                return False
            # Minutes of the vehicle's time, disarmed on the runway: never armed, never GUIDED.
            pump_until(ground, lambda: watch() or vehicle_time(ground) > 180.0, 300,
                       "180 s of the vehicle's time")
            procs.check_running()
            assert all(not armed for armed, _ in seen), seen
            assert all(mode != GUIDED for _, mode in seen), seen
            log = procs.log("agent")
            assert "waiting for the vehicle to be armed and airborne" in log, log
            assert "arming (it is disarmed)" in log, log
            assert "the vehicle's position is usable" in log, log
            # Armed on the runway by the ground station, in MANUAL at idle: ArduPlane says
            # it flies (is_flying assumes so when armed), but it does not: still no GUIDED.
            assert ground.arm() == 0, ground.statustexts
            start = vehicle_time(ground)
            pump_until(ground, lambda: watch() or vehicle_time(ground) > start + 60.0, 200,
                       "60 s of the vehicle's time armed on the ground")
            assert (True, MODES["MANUAL"]) in seen, seen
            assert all(mode != GUIDED for _, mode in seen), seen
            assert "taking over" not in procs.log("agent")
            assert not rec.vehicle[1] or rec.last_vehicle(1).commands_sent == 0
        finally:
            ground.close()


# ------------------------------------------------------------------ the operator's mode

@pytest.mark.timeout(480)
def test_sitl_operator_loiter_is_respected_and_guided_given_back_resumes(tmp_path,
                                                                        swarm_env):
    swarm, scenario, obs, procs, rec = swarm_env
    port, gcs_port = free_udp_port(), free_udp_port()
    with plane(tmp_path, "p1", speedup=5.0, serials={1: port, 2: gcs_port}):
        ground = gcs(gcs_port)
        try:
            procs.start("agent", agent_args(swarm, 1, port, scenario, obs))
            outcome = launch(ground, 60.0, timeout_s=240.0)      # the operator launches
            assert outcome.startswith("launched"), outcome
            pump_until(ground, lambda: ground.telemetry.mode == GUIDED, 120,
                       "the agent's take-over in GUIDED")
            obs.wait_for(lambda: (v := rec.last_vehicle(1)) is not None
                         and v.commands_sent >= 5, 60, "repositions", procs)
            assert rec.last_vehicle(1).refused == 0, procs.tail()

            assert ground.set_mode("LOITER") == 0                # the operator's choice
            obs.wait_for(lambda: "left GUIDED for LOITER" in procs.log("agent"), 30,
                         "the agent to see LOITER", procs)
            obs.wait_for(lambda: rec.last_vehicle(1).mode == "loiter", 30,
                         "a status in LOITER", procs)
            # The status that says LOITER was sent after the agent saw it: its count is
            # final. (A reposition sent before its HEARTBEAT showed LOITER, up to 1 s, is
            # answered FAILED: ArduPlane does not switch back without the change-mode flag.)
            sent = rec.last_vehicle(1).commands_sent
            start = vehicle_time(ground)
            modes = set()
            pump_until(ground, lambda: modes.add(ground.telemetry.mode)
                       or vehicle_time(ground) > start + 30.0, 120, "30 s in LOITER")
            assert modes == {LOITER}, modes                      # nobody took it back
            n = len(rec.vehicle[1])
            obs.wait_for(lambda: len(rec.vehicle[1]) > n, 20, "a later status", procs)
            assert rec.last_vehicle(1).commands_sent == sent     # no command after it
            assert rec.last_vehicle(1).refused <= 1, procs.tail()

            assert ground.set_mode("GUIDED") == 0                # given back
            obs.wait_for(lambda: "given back in GUIDED; resuming" in procs.log("agent"), 30,
                         "the agent to resume", procs)
            obs.wait_for(lambda: rec.last_vehicle(1).commands_sent >= sent + 5, 60,
                         "repositions again", procs)
            assert rec.last_vehicle(1).mode == "guided"
            assert rec.last_vehicle(1).refused <= 1, procs.tail()
            agent = procs.procs["agent"]
            agent.send_signal(signal.SIGTERM)
            assert agent.wait(timeout=20) == 0, procs.tail()
            assert "1 hand-backs" in procs.log("agent")
        finally:
            ground.close()


# ------------------------------------------------------------------ streams

@pytest.mark.timeout(240)
def test_sitl_only_the_streams_the_agent_asked_for_arrive(tmp_path):
    port = free_udp_port()
    with plane(tmp_path, "p1", speedup=5.0, serials={1: port}):
        link = VehicleLink(f"udpin:127.0.0.1:{port}")
        try:
            link.wait_heartbeat(timeout_s=60.0)

            asked = agent_streams(10.0)
            streams = Streams(link, asked)

            def count(vehicle_s: float) -> tuple[collections.Counter[str], float]:
                before = collections.Counter(link.message_counts)
                t0 = vehicle_time(link)
                pump_until(link, lambda: vehicle_time(link) > t0 + vehicle_s, 120,
                           f"{vehicle_s:g} s of the vehicle's time", streams)
                return (collections.Counter(link.message_counts) - before,
                        vehicle_time(link) - t0)

            default, _ = count(10.0)
            streamed = set(default) - PROTOCOL_MESSAGES - EVENT_MESSAGES
            assert len(streamed) >= 25, sorted(default)          # ArduPlane's defaults
            assert streamed <= STREAM_MESSAGES, streamed - STREAM_MESSAGES
            results = streams.set_up()
            assert all(results[m] == 0 for m in asked), results  # every one ACCEPTED
            assert streams.turned_off >= streamed - set(asked)   # and every other one off
            assert streams.turned_off <= STREAM_MESSAGES
            count(2.0)                                          # what was in flight
            after, span = count(30.0)
            assert set(after) - PROTOCOL_MESSAGES - EVENT_MESSAGES <= set(asked), sorted(after)
            assert after["GLOBAL_POSITION_INT"] / span == pytest.approx(10.0, rel=0.2)
            for m in ("VFR_HUD", "GPS_RAW_INT", "EKF_STATUS_REPORT", "EXTENDED_SYS_STATE"):
                assert after[m] / span == pytest.approx(asked[m], rel=0.25), (m, after)
        finally:
            link.close()


# ------------------------------------------------------------------ one swarm time

@pytest.mark.timeout(420)
def test_sitl_planes_booted_half_a_minute_apart_share_one_swarm_time(tmp_path, swarm_env):
    swarm, scenario, obs, procs, rec = swarm_env
    ports = {1: free_udp_port(), 2: free_udp_port()}
    gcs_ports = {1: free_udp_port(), 2: free_udp_port()}
    with plane(tmp_path, "p1", speedup=1.0, sysid=1,
               serials={1: ports[1], 2: gcs_ports[1]}):
        booted = time.monotonic()
        # The second boots 30 s later (its clock 30 s behind the first's).
        obs.wait_for(lambda: time.monotonic() > booted + 30.0, 40, "30 s", procs)
        with plane(tmp_path, "p2", speedup=1.0, sysid=2,
                   serials={1: ports[2], 2: gcs_ports[2]},
                   home=(47.398642, 8.545594, 488.0, 90.0)):
            procs.start("world", ["world", "--swarm", swarm, "--scenario", str(scenario),
                                  "--speed", "1", *obs.child_args()])
            for i in (1, 2):
                procs.start(f"agent {i}", agent_args(swarm, i, ports[i], scenario, obs))
            obs.wait_for(lambda: all(len(rec.beacons[i]) >= 10 for i in (1, 2)), 180,
                         "beacons of both", procs)
            obs.wait_for(lambda: all(obs.statuses.get(i) and
                                     (3 - i) in obs.statuses[i][-1].table for i in (1, 2)),
                         60, "each in the other's table", procs)
            world_t = obs.t
            boot = {}
            for i in (1, 2):                    # each vehicle's time since boot, now
                link = gcs(gcs_ports[i])
                try:
                    pump_until(link, lambda link=link: link.telemetry.vehicle_time_s, 30,
                               "its time")
                    boot[i] = vehicle_time(link)
                finally:
                    link.close()
            # Booted 30 s apart, the first over 30 s before the world's clock started.
            assert boot[1] - boot[2] > 25.0 and boot[1] > world_t + 25.0, (boot, world_t)
            for i in (1, 2):
                b = rec.beacons[i][-1]
                assert abs(b.t - world_t) < 2.0, (i, b.t, world_t)   # the world's time
                reasons = dict(obs.statuses[i][-1].rejections.by_reason)
                assert "future" not in reasons, (i, reasons)
                assert "stamping with the world's clock" in procs.log(f"agent {i}")
