"""The fixed-wing agent process: one agent flying one MAVLink vehicle.

``run(config)`` is an ordinary agent (:class:`rdv.agent.core.AgentCore`: beacons, neighbour
table, guidance, links and status over Zenoh, one liveliness token) whose body is a
MAVLink vehicle (the bridge, ``rdv uav-bridge``, or a real autopilot) reached through
:class:`rdv.mavlink.link.VehicleLink`, the companion-computer client:

1. connect and wait for the autopilot's HEARTBEAT; refuse, with one line, a vehicle that
   is not an ArduPilot fixed wing (its HEARTBEAT's autopilot and type); ask for
   GLOBAL_POSITION_INT at the control rate, SYS_STATUS/ATTITUDE/VFR_HUD at 2 Hz and
   nothing else (arm if needed);
2. every GLOBAL_POSITION_INT becomes the core's odometry: the geodetic fix converted to
   the swarm's local ENU frame at the scenario's one geodetic origin, the velocity in
   ENU, stamped with the vehicle's time (with ``--clock world`` on the bridge that is
   the swarm's sim time, the world's ``rdv/<swarm>/clock``);
3. the core's command is flown with only what ArduPlane honours in GUIDED
   (:class:`_Pilot`), by the control key ``interface``
   (:mod:`rdv.kinds.fixed_wing`):

   - ``reposition`` (default): the orbit centre to loiter about is sent as
     MAV_CMD_DO_REPOSITION with radius R, counter-clockwise, at ``reposition_rate_hz`` of
     vehicle time (the first one with the change-mode flag: it is what enters GUIDED;
     the later ones without, so that a mode a ground station chose is not overridden);
   - ``attitude``: GUIDED by DO_SET_MODE, then the bank η of eqs. 61-64 streamed as
     SET_ATTITUDE_TARGET (roll only) at ``setpoint_rate_hz``;

   and in both, once in GUIDED, the cruise airspeed and the altitude by
   MAV_CMD_GUIDED_CHANGE_SPEED and MAV_CMD_GUIDED_CHANGE_ALTITUDE (ArduPlane keeps them
   until the next mode change; after one, they are sent again).

Its receive side on the swarm (beacons, the world clock, netem, liveliness) is the agent
process's own (:class:`rdv.agent.node.AgentReceiver`, through the typed inbox), so it
refuses and counts what an agent process refuses. Bad telemetry (NaN, out of range) and
a silent vehicle are logged and counted, never fatal. SIGINT/SIGTERM or the death of the
launcher stop it.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace

from rdv.agent.core import AgentCore
from rdv.agent.node import FINAL_LINGER_S, AgentReceiver, put_message
from rdv.comms import codec, keys
from rdv.comms.config import ConfigError
from rdv.comms.inbox import Inbox
from rdv.comms.messages import Odometry, VehicleStatus
from rdv.comms.proc import CountLog
from rdv.comms.session import Bus, SessionOptions
from rdv.math.geodesy import GeodeticPoint
from rdv.scenario import AgentParams

__all__ = ["FixedWingConfig", "odometry_from_telemetry", "run"]

log = logging.getLogger("rdv.agent.fixed_wing")

_SILENT_WALL_S = 3.0
_GUIDED_RETRY_S = 2.0   # vehicle seconds between requests for GUIDED after a refusal


@dataclass(frozen=True)
class FixedWingConfig:
    """One fixed-wing agent: its parameters, its vehicle's MAVLink URL, the swarm origin."""

    swarm: str
    params: AgentParams
    mavlink: str
    origin: GeodeticPoint
    session: SessionOptions = field(default_factory=SessionOptions)
    parent_pid: int | None = None
    setpoint_rate_hz: float = 20.0
    signing_key: bytes | None = None
    connect_timeout_wall_s: float = 60.0

    def __post_init__(self) -> None:
        try:
            keys.check_swarm(self.swarm)
        except ValueError as err:
            raise ConfigError("--swarm", str(err)) from None
        if self.params.kind != "fixed_wing":
            raise ConfigError("--kind", f"the MAVLink agent flies kind fixed_wing, "
                              f"not {self.params.kind!r}")
        if not 1 <= self.params.agent_id <= 254:
            raise ConfigError("--id", "a MAVLink vehicle's id is its system id, 1..254")
        if not self.setpoint_rate_hz >= 10.0:
            raise ConfigError("--setpoint-rate", "must be ≥ 10 Hz")


def odometry_from_telemetry(agent_id: int, seq: int, t_s: float,
                            position_enu_m: tuple[float, float, float] | None,
                            velocity_enu_mps: tuple[float, float, float] | None
                            ) -> Odometry | None:
    """The core's odometry from one telemetry sample, or None if it is unusable: missing,
    faster than 1000 m/s, or what the codec would refuse in an odometry message
    (non-finite, out of range, a time outside [0, MAX_TIME_S]). Heading: the ENU course
    of the velocity (None when it is ~0)."""
    if position_enu_m is None or velocity_enu_mps is None:
        return None
    if not all(abs(x) <= 1000.0 for x in velocity_enu_mps):      # also false for NaN
        return None
    ve, vn = velocity_enu_mps[0], velocity_enu_mps[1]
    heading = math.atan2(vn, ve) if math.hypot(ve, vn) > 1e-3 else None
    odom = Odometry(src=agent_id, seq=seq, t=float(t_s), body=agent_id, kind="fixed_wing",
                    position=tuple(float(x) for x in position_enu_m),
                    velocity=tuple(float(x) for x in velocity_enu_mps), heading=heading,
                    aux=())
    try:
        codec.encode(odom)          # the one set of rules for what an odometry may hold
    except codec.EncodeError:
        return None
    return odom


def run(config: FixedWingConfig) -> int:
    """Fly until stopped. Returns the exit status (0; 1 if the vehicle never answered; 2 if
    it is not a vehicle this agent can fly)."""
    from rdv.mavlink.link import VehicleLink, describe_vehicle, flies_arduplane

    swarm, i = config.swarm, config.params.agent_id
    inbox = Inbox(config.parent_pid, logger=log)
    # Telemetry (GLOBAL_POSITION_INT) is asked for at the control rate, and the core acts
    # on the first fix at or after its next control time. The vehicle's fixes sit on its
    # own step grid (120 Hz for JSBSim, 50 Hz for the point mass: 20 Hz comes as 0.04 s
    # and 0.06 s gaps there), so one may come a step early; with the period exactly the
    # telemetry's, that fix would be skipped and the rate halved for a cycle. A control
    # period of 0.7 telemetry periods acts on every fix the agent reads (one that reads
    # two fixes in one batch, being slow, acts once).
    # The agent's clock is its vehicle's. Vehicles following one world clock agree, but
    # a bridge that cannot sustain the speed falls behind it, so a neighbour's beacon can
    # be stamped seconds after this agent's clock; never after the world's, which the
    # core follows too and measures "ahead" from.
    telemetry_hz = max(config.params.control_rate_hz or config.params.rate_hz, 10.0)
    core = AgentCore(replace(config.params, control_rate_hz=telemetry_hz / 0.7))
    ctl = core.control_params
    failed_steps = CountLog(log, "agent %d: control step failed (%d so far): %s", i)
    bad_telemetry = 0
    try:
        link = VehicleLink(config.mavlink, origin=config.origin,
                           setpoint_rate_hz=config.setpoint_rate_hz,
                           signing_key=config.signing_key)
    except OSError as err:      # a port taken, a serial device missing, busy, not allowed
        raise ConfigError("--mavlink", f"{config.mavlink}: {err.strerror or err}") from None
    bus = None
    stop_reason: str | None = None
    try:
        # ------------------------------------------------------------ the vehicle
        deadline = time.monotonic() + config.connect_timeout_wall_s
        while stop_reason is None:
            try:
                link.wait_heartbeat(timeout_s=1.0)
                break
            except TimeoutError:
                inbox.drain()
                stop_reason = inbox.stop_reason
                if time.monotonic() > deadline:
                    log.error("agent %d: no vehicle heartbeat on %s in %g s", i,
                              config.mavlink, config.connect_timeout_wall_s)
                    return 1
        if stop_reason is not None:
            return 0
        if not flies_arduplane(link.telemetry):
            log.error("agent %d: the vehicle on %s is %s; this agent flies ArduPlane (an "
                      "MAV_AUTOPILOT_ARDUPILOTMEGA MAV_TYPE_FIXED_WING) only", i,
                      config.mavlink, describe_vehicle(link.telemetry))
            return 2
        _set_up(link, i, telemetry_hz)
        log.info("agent %d: vehicle system %s on %s (%s), mode %s, interface %s", i,
                 link.target_system, config.mavlink, describe_vehicle(link.telemetry),
                 link.telemetry.mode_name, ctl.interface)
        pilot = _Pilot(link, ctl, config.origin, i)

        # ------------------------------------------------------------ the swarm
        bus = Bus(config.session)
        rx = AgentReceiver([core], inbox)
        rx.subscribe(bus, swarm, odometry=False)    # its odometry is its vehicle's
        pub_beacon = bus.publisher(keys.beacon(swarm, i))
        pub_links = bus.publisher(keys.links(swarm, i))
        pub_status = bus.publisher(keys.status(swarm, i))
        pub_vehicle = bus.publisher(keys.vehicle(swarm, i))
        bus.declare_token(keys.alive(swarm, i))
        log.info("agent %d (fixed_wing) up in swarm %r; loiter radius %.0f m", i, swarm,
                 ctl.loiter_radius_m)

        last_fix_t: float | None = None
        odom_seq = 0
        last_rx_wall = time.monotonic()
        silent = False
        silences = clock_jumps = 0
        next_vehicle_status_t = -math.inf
        while stop_reason is None:
            tel = link.telemetry
            if link.poll(0.005):
                last_rx_wall = time.monotonic()
                if silent:
                    # A reconnect (maybe a restarted vehicle): hand-shake again, i.e. ask
                    # for GUIDED with the next command (harmless if it still is).
                    silent = False
                    log.info("agent %d: the vehicle is talking again", i)
                    _set_up(link, i, telemetry_hz)        # a restarted one forgot it all
                    pilot.reset()
                pilot.watch_mode()
            elif not silent and time.monotonic() - last_rx_wall > _SILENT_WALL_S:
                silent = True
                silences += 1
                log.warning("agent %d: no telemetry for %g s (wall); the vehicle or the link "
                            "is gone (%d so far)", i, _SILENT_WALL_S, silences)
            t_fix = tel.position_time_s
            if t_fix is not None and t_fix != last_fix_t:
                if last_fix_t is not None and t_fix < last_fix_t - 1.0:
                    clock_jumps += 1
                    log.warning("agent %d: the vehicle's clock went back from %.2f to %.2f s "
                                "(a restart?); older fixes are ignored until it catches up",
                                i, last_fix_t, t_fix)
                elif last_fix_t is not None and t_fix - last_fix_t < 1.0:
                    pilot.flown(t_fix - last_fix_t)
                last_fix_t = t_fix
                odom = odometry_from_telemetry(i, odom_seq, t_fix, tel.position_enu_m,
                                               tel.velocity_enu_mps)
                if odom is None:
                    bad_telemetry += 1
                    if bad_telemetry in (1, 10, 100, 1000):
                        log.warning("agent %d: unusable telemetry (%d so far)", i,
                                    bad_telemetry)
                else:
                    # One number per usable fix: unusable ones are counted apart, and
                    # fixes the link replaced between polls are not odometry missed.
                    odom_seq += 1
                    inbox.drain()             # the world clock and netem first, then
                    rx.drain_beacons()        # the beacons, as in an agent process
                    u = _act(core, odom, pub_beacon, pub_links, pub_status, failed_steps)
                    if u is not None:
                        pilot.fly(u, t_fix)
                if t_fix >= next_vehicle_status_t:
                    next_vehicle_status_t = t_fix + 1.0
                    put_message(pub_vehicle, pilot.status(t_fix, silences), core.faults)
                rx.log_faults()
            # On the vehicle's clock; while it is silent that clock stands still, so keep
            # the heartbeat going on wall time: a vehicle that listens (udpin) and comes
            # back only answers a companion it hears from.
            link.tick(time.monotonic() if silent else None)
            inbox.drain()
            rx.drain_beacons()
            stop_reason = inbox.stop_reason
        span = pilot.guided_span_s
        sent = pilot.commands_sent
        log.info("agent %d stopping (%s); %d %s sent in %.1f s of vehicle time in "
                 "GUIDED (%.1f Hz), %d refused, %d bad telemetry, %d silences, %d clock "
                 "jumps, %d failsafe entries", i, stop_reason, sent, pilot.command_name, span,
                 sent / span if span > 0 else 0.0, pilot.refused(), bad_telemetry, silences,
                 clock_jumps, pilot.failsafe_entries)
        put_message(pub_status, core.status(final=True), core.faults)
        put_message(pub_vehicle, pilot.status(last_fix_t or 0.0, silences, final=True),
                    core.faults)
        return 0
    finally:
        link.close()
        if bus is not None:
            bus.close(linger_s=FINAL_LINGER_S)


def _set_up(link, agent_id: int, telemetry_hz: float) -> None:
    """Ask for what the agent uses (the position fix at the control rate, the state a few
    times a second, nothing else: every message costs decoding on a shared CPU), and arm."""
    from rdv.mavlink.link import CommandTimeout

    for message, hz in (("GLOBAL_POSITION_INT", telemetry_hz), ("SYS_STATUS", 2.0),
                        ("ATTITUDE", 2.0), ("VFR_HUD", 2.0), ("LOCAL_POSITION_NED", 0.0),
                        ("GPS_RAW_INT", 0.0)):
        try:
            result = link.set_message_interval(message, hz)
            if result != 0:
                log.info("agent %d: the vehicle refused %s at %g Hz (MAV_RESULT %d)",
                         agent_id, message, hz, result)
        except CommandTimeout as err:
            log.error("agent %d: vehicle set-up: %s", agent_id, err)
    try:
        if not link.telemetry.armed:
            link.arm()
    except CommandTimeout as err:
        log.error("agent %d: vehicle set-up: %s", agent_id, err)


class _Pilot:
    """Flies the core's commands through the ArduPlane GUIDED interface of ``ctl``
    (see the module docstring); counts what it sent and what the vehicle refused."""

    def __init__(self, link, ctl, origin: GeodeticPoint, agent_id: int) -> None:
        from rdv.mavlink.protocol import MODES

        self.link, self.ctl, self.origin, self.id = link, ctl, origin, agent_id
        self.guided_mode = MODES["GUIDED"]
        self.reposition = ctl.interface == "reposition"
        self.command_name = "repositions" if self.reposition else "attitude set-points"
        self.guided = False              # ours: GUIDED entered and its targets set
        self.let_go = False              # another party changed the mode: do not override
        self.next_try_t = -math.inf
        self.next_send_t = -math.inf
        self.guided_span_s = 0.0
        self.failsafe_entries = 0
        self._failsafe = False
        self._reposition_sent = 0
        self._asked = False              # GUIDED asked for since the last (re)connect
        self._status_seq = 0
        self._mode_seen = link.telemetry.mode

    @property
    def commands_sent(self) -> int:
        return self._reposition_sent if self.reposition else self.link.setpoints_sent

    def refused(self) -> int:
        """COMMAND_ACKs of the flying commands that were not ACCEPTED."""
        return self.link.refused()

    def status(self, t_s: float, silences: int, final: bool = False) -> VehicleStatus:
        span, sent = self.guided_span_s, self.commands_sent
        self._status_seq += 1
        mode = self.link.telemetry.mode_name or "unknown"
        return VehicleStatus(
            src=self.id, seq=self._status_seq - 1, t=float(t_s), interface=self.ctl.interface,
            mode=mode.lower() if mode.isidentifier() else "unknown", commands_sent=sent,
            command_rate_hz=sent / span if span > 1.0 else 0.0,
            expected_rate_hz=(self.ctl.reposition_rate_hz if self.reposition
                              else self.link.setpoint_rate_hz),
            refused=self.refused(), failsafe_entries=self.failsafe_entries,
            silences=silences, final=final)

    def reset(self) -> None:
        self.guided = self.let_go = self._asked = False
        self._mode_seen = None
        self.next_try_t = -math.inf

    def flown(self, dt_s: float) -> None:
        if self.guided and self.link.telemetry.mode == self.guided_mode:
            self.guided_span_s += dt_s

    def watch_mode(self) -> None:
        tel = self.link.telemetry
        if tel.failsafe and not self._failsafe:
            self.failsafe_entries += 1
            log.warning("agent %d: the vehicle is in failsafe (%d so far)", self.id,
                        self.failsafe_entries)
        self._failsafe = bool(tel.failsafe)
        if self.guided and tel.mode != self._mode_seen and self._mode_seen == self.guided_mode:
            log.warning("agent %d: the vehicle left GUIDED for %s; not overriding", self.id,
                        tel.mode_name)
            self.link.stop_setpoints()
            self.guided, self.let_go = False, True
        self._mode_seen = tel.mode

    def fly(self, u, t_s: float) -> None:
        if self.let_go:
            return
        if self.reposition:
            self._fly_reposition(u, t_s)
        else:
            self._fly_attitude(u, t_s)

    def _entered(self, u, t_s: float) -> bool:
        """Enter GUIDED without blocking the agent's loop: ask (DO_REPOSITION with the
        change-mode flag, or DO_SET_MODE), and, once a HEARTBEAT shows GUIDED, send the
        cruise airspeed (as EAS) and the altitude, which ArduPlane reset on entry. Their
        COMMAND_ACKs are counted as they come (a refusal shows in :meth:`refused`).
        True once in GUIDED with its targets sent."""
        if self.guided:
            return True
        tel = self.link.telemetry
        if tel.mode == self.guided_mode and self._asked:
            ratio = 1.0
            if tel.airspeed_mps and tel.groundspeed_mps and tel.groundspeed_mps > 10.0:
                ratio = tel.airspeed_mps / tel.groundspeed_mps      # EAS/TAS in still air
            self.link.guided_change_speed(round(self.ctl.cruise_mps * ratio, 1), wait=False)
            self.link.guided_change_altitude(self.origin.alt_m + self._alt_up(u), wait=False)
            self.guided = True
            self._mode_seen = self.guided_mode
            log.info("agent %d: GUIDED, %s", self.id,
                     f"repositioning at {self.ctl.reposition_rate_hz:g} Hz" if self.reposition
                     else "streaming attitude set-points")
            return True
        if t_s >= self.next_try_t:               # ask (again: no answer, or refused)
            if self._asked and tel.mode != self.guided_mode:
                log.warning("agent %d: the vehicle is not in GUIDED yet (mode %s); asking "
                            "again", self.id, tel.mode_name)
            self.next_try_t = t_s + _GUIDED_RETRY_S
            self._asked = True
            if self.reposition:
                self._send_reposition(u, t_s, change_mode=True)
            else:
                self.link.set_mode("GUIDED", wait=False)
        return False

    def _alt_up(self, u) -> float:
        if self.reposition:
            return float(u[2])
        if self.ctl.altitude_m is not None:
            return self.ctl.altitude_m
        return (self.link.telemetry.position_enu_m or (0.0, 0.0, 0.0))[2]

    def _send_reposition(self, u, t_s: float, *, change_mode: bool) -> None:
        from rdv.math.geodesy import enu_to_geodetic

        c_x, c_y, alt_up, radius = (float(x) for x in u[:4])
        lat, lon, _ = enu_to_geodetic(c_x, c_y, 0.0, self.origin)
        self.link.reposition(lat, lon, self.origin.alt_m + alt_up, radius_m=radius, ccw=True,
                             change_mode=change_mode)
        self._reposition_sent += 1
        self.next_send_t = t_s + 1.0 / self.ctl.reposition_rate_hz

    def _fly_reposition(self, u, t_s: float) -> None:
        if self._entered(u, t_s) and t_s >= self.next_send_t:
            self._send_reposition(u, t_s, change_mode=False)

    def _fly_attitude(self, u, t_s: float) -> None:
        # GUIDED first: ArduPlane drops an attitude target in any other mode.
        if self._entered(u, t_s):
            eta = float(u[3])
            self.link.set_attitude(-eta)     # ENU η > 0 banks left; ArduPlane's roll: right


def _act(core: AgentCore, odom: Odometry, pub_beacon, pub_links, pub_status,
         failed_steps: CountLog):
    """One odometry through the core; publish; return the command's u (or None)."""
    try:
        out = core.on_odometry(odom)
    except (ValueError, FloatingPointError) as err:     # never fatal: skip this sample
        failed_steps(err)
        return None
    for pub, msg in ((pub_beacon, out.beacon), (pub_links, out.links),
                     (pub_status, out.status)):
        if msg is not None:
            put_message(pub, msg, core.faults)
    cmd = out.command
    if cmd is None or len(cmd.u) != 5 or not all(math.isfinite(x) for x in cmd.u):
        return None
    return cmd.u
