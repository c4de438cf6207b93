"""The fixed-wing agent process: one agent flying one MAVLink vehicle.

``run(config)`` is an ordinary agent (:class:`rdv.agent.core.AgentCore`: beacons, neighbour
table, guidance, links and status over Zenoh, one liveliness token) whose body is a
MAVLink vehicle (the bridge, ``rdv uav-bridge``, or a real autopilot) reached through
:class:`rdv.mavlink.link.VehicleLink`, the companion-computer client:

1. connect and wait for the autopilot's HEARTBEAT; refuse, with one line, a vehicle that
   is not an ArduPilot fixed wing (its HEARTBEAT's autopilot and type); ask for what it
   uses and turn off every other message of ArduPilot's stream groups that it sends
   (:class:`rdv.mavlink.intervals.Streams`), read AIRSPEED_MIN; then join the swarm;
2. with ``launch`` (``--launch``, or the control table's ``launch``), take the vehicle
   off (:class:`rdv.mavlink.launch.Launch`; nothing to do for one already flying);
   never otherwise: the agent neither arms, nor takes off, nor switches a vehicle on the
   ground to GUIDED (:class:`rdv.agent.pilot.Pilot`, which takes over once it is armed
   and airborne, and hands back to an operator's mode change);
3. a GLOBAL_POSITION_INT becomes the core's odometry only while the vehicle's position
   is usable (:func:`rdv.mavlink.readiness.position_waits`: 3D fix, the EKF's position,
   the EKF origin; never the 0/0 sent before a fix): the geodetic fix converted to the
   swarm's local ENU frame at the scenario's one geodetic origin, the velocity in ENU.
   What it waits for is said in one line, and again when that changes; a position lost
   later stops its use (said so) until it is back;
4. **stamped with the swarm's time** (:class:`rdv.agent.swarm_time.SwarmClock`: the
   world's clock where there is a world, else the agent's own), at the moment the fix
   was taken: its age comes from TIMESYNC (:class:`rdv.mavlink.timesync.VehicleClock`).
   The vehicle's own time since boot only orders its fixes and paces the pilot's
   commands (re-sent at ``reposition_rate_hz`` of the vehicle's time), so vehicles booted
   at any time fly in one swarm; stamps never go backwards;
5. the core's command is flown by the pilot, by the control key ``interface``
   (:mod:`rdv.kinds.fixed_wing`): ``reposition`` (the orbit centre as DO_REPOSITION) or
   ``attitude`` (the bank η of eqs. 61-64 as SET_ATTITUDE_TARGET).

Its receive side on the swarm (beacons, the world clock, netem, liveliness) is the agent
process's own (:class:`rdv.agent.node.AgentReceiver`, through the typed inbox), so it
refuses and counts what an agent process refuses. Bad telemetry (NaN, out of range) and
a silent vehicle are logged and counted, never fatal. SIGINT/SIGTERM or the death of the
launcher stop it; the vehicle then keeps loitering what ArduPlane latched.
"""

from __future__ import annotations

import collections
import logging
import math
import statistics
import time
from dataclasses import dataclass, field, replace

from rdv.agent.core import AgentCore
from rdv.agent.node import FINAL_LINGER_S, AgentReceiver
from rdv.agent.swarm_time import SwarmClock
from rdv.comms import codec, keys
from rdv.comms.config import ConfigError
from rdv.comms.inbox import Inbox
from rdv.comms.messages import Clock, Odometry
from rdv.comms.outbox import Outbox
from rdv.comms.proc import CountLog
from rdv.comms.session import Bus, SessionOptions
from rdv.math.geodesy import GeodeticPoint
from rdv.scenario import AgentParams

__all__ = ["FixedWingConfig", "odometry_from_telemetry", "run"]

log = logging.getLogger("rdv.agent.fixed_wing")

_SILENT_WALL_S = 3.0


@dataclass(frozen=True)
class FixedWingConfig:
    """One fixed-wing agent: its parameters, its vehicle's MAVLink URL, the swarm origin,
    and whether it launches its vehicle (``launch``, to ``launch_alt_m`` above home; None:
    the control table's ``launch`` and ``launch_alt_m``)."""

    swarm: str
    params: AgentParams
    mavlink: str
    origin: GeodeticPoint
    session: SessionOptions = field(default_factory=SessionOptions)
    parent_pid: int | None = None
    setpoint_rate_hz: float = 20.0
    signing_key: bytes | None = None
    connect_timeout_wall_s: float = 60.0
    launch: bool | None = None
    launch_alt_m: float | None = None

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
        if self.launch_alt_m is not None and not 5.0 <= self.launch_alt_m <= 1000.0:
            raise ConfigError("--launch-alt", f"must be in [5, 1000] m above home, got "
                              f"{self.launch_alt_m:g}")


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


class _Receiver(AgentReceiver):
    """The agent process's receive side, whose accepted world clock also sets the swarm
    clock the fixes are stamped with."""

    def __init__(self, core: AgentCore, inbox: Inbox, clock: SwarmClock) -> None:
        super().__init__([core], inbox)
        self.swarm_clock = clock

    def on_clock(self, key: str, c: Clock) -> None:
        if self.cores[0].on_clock(c, key):
            self.swarm_clock.on_world_clock(c.t, c.speed, c.rate, time.monotonic())


class _Said:
    """One line per change of a state worth saying (what the agent waits for)."""

    def __init__(self) -> None:
        self.last: object = None

    def __call__(self, state: object, fmt: str, *args: object,
                 level: int = logging.INFO) -> None:
        if state != self.last:
            self.last = state
            log.log(level, fmt, *args)


def run(config: FixedWingConfig) -> int:
    """Fly until stopped. Returns the exit status (0; 1 if the vehicle never answered; 2 if
    it is not a vehicle this agent can fly)."""
    from rdv.mavlink.link import VehicleLink

    inbox = Inbox(config.parent_pid, logger=log)
    try:
        link = VehicleLink(config.mavlink, origin=config.origin,
                           setpoint_rate_hz=config.setpoint_rate_hz,
                           signing_key=config.signing_key)
    except OSError as err:      # a port taken, a serial device missing, busy, not allowed
        raise ConfigError("--mavlink", f"{config.mavlink}: {err.strerror or err}") from None
    try:
        status = _connect(config, link, inbox)
        if status is not None:
            return status
        return _Flight(config, link, inbox).run()
    finally:
        link.close()


def _connect(config: FixedWingConfig, link, inbox: Inbox) -> int | None:
    """Wait for the vehicle's HEARTBEAT: None once it is an ArduPlane; else the exit status
    (0 when stopped meanwhile)."""
    from rdv.mavlink.link import describe_vehicle, flies_arduplane

    i = config.params.agent_id
    deadline = time.monotonic() + config.connect_timeout_wall_s
    while True:
        try:
            link.wait_heartbeat(timeout_s=1.0)
            break
        except TimeoutError:
            inbox.drain()
            if inbox.stop_reason is not None:
                return 0
            if time.monotonic() > deadline:
                log.error("agent %d: no vehicle heartbeat on %s in %g s", i,
                          config.mavlink, config.connect_timeout_wall_s)
                return 1
    if not flies_arduplane(link.telemetry):
        log.error("agent %d: the vehicle on %s is %s; this agent flies ArduPlane (an "
                  "MAV_AUTOPILOT_ARDUPILOTMEGA MAV_TYPE_FIXED_WING) only", i,
                  config.mavlink, describe_vehicle(link.telemetry))
        return 2
    return None


class _Flight:
    """The agent's life with its vehicle once connected: set-up, the swarm, the loop."""

    def __init__(self, config: FixedWingConfig, link, inbox: Inbox) -> None:
        from rdv.agent.pilot import Pilot
        from rdv.mavlink.readiness import AirborneWatch

        self.config, self.link, self.inbox = config, link, inbox
        self.id = i = config.params.agent_id
        # Telemetry (GLOBAL_POSITION_INT) is asked for at the control rate, and the core
        # acts on the first fix at or after its next control time. The vehicle's fixes sit
        # on its own step grid (120 Hz for JSBSim, 50 Hz for the point mass: 20 Hz comes
        # as 0.04 s and 0.06 s gaps there), so one may come a step early; with the period
        # exactly the telemetry's, that fix would be skipped and the rate halved for a
        # cycle. A control period of 0.7 telemetry periods acts on every fix the agent
        # reads (one that reads two fixes in one batch, being slow, acts once).
        p = config.params
        self.telemetry_hz = max(p.control_rate_hz or p.rate_hz, 10.0)
        self.core = AgentCore(replace(p, control_rate_hz=self.telemetry_hz / 0.7))
        self.ctl = ctl = self.core.control_params
        self.launching = config.launch if config.launch is not None else ctl.launch
        self.launch_alt_m = (config.launch_alt_m if config.launch_alt_m is not None
                             else ctl.launch_alt_m)
        self.failed_steps = CountLog(log, "agent %d: control step failed (%d so far): %s", i)
        from rdv.mavlink.intervals import Streams, agent_streams

        self.streams = Streams(link, agent_streams(self.telemetry_hz))
        self._set_up()
        self.pilot = Pilot(link, ctl, config.origin, i, AirborneWatch(
            extended_state=self.streams.accepted("EXTENDED_SYS_STATE")))
        self.launch = None
        self.swarm_clock = SwarmClock()
        self.bad_telemetry = self.silences = self.clock_jumps = 0
        self.last_fix_t: float | None = None
        self.last_stamp: float | None = None
        self.odom_seq = 0
        self.takeovers_seen = 0
        self.ages_s: collections.deque[float] = collections.deque(maxlen=1000)  # wall s
        self.offsets_s: collections.deque[float] = collections.deque(maxlen=1000)
        self.next_vehicle_status_t = -math.inf
        self.said_position, self.said_clock = _Said(), _Said()

    def _set_up(self) -> None:
        """Ask for what the agent uses and nothing else (every message costs decoding on a
        shared CPU); read AIRSPEED_MIN (the airborne gate). Never arms."""
        self.streams.set_up()
        self.link.request_param("AIRSPEED_MIN")
        self.set_up_wall_s = time.monotonic()

    def run(self) -> int:
        config, link, core, i = self.config, self.link, self.core, self.id
        swarm = config.swarm
        log.info("agent %d: vehicle system %s on %s, mode %s, %s, interface %s", i,
                 link.target_system, config.mavlink, link.telemetry.mode_name,
                 "armed" if link.telemetry.armed else "disarmed", self.ctl.interface)
        bus = Bus(config.session)
        try:
            self.rx = _Receiver(core, self.inbox, self.swarm_clock)
            self.rx.subscribe(bus, swarm, odometry=False)   # its odometry is its vehicle's
            bus.subscribe_liveliness(keys.world_alive(swarm), self.inbox.raw(self._on_world))
            self.swarm_clock.listening(time.monotonic())
            self.outbox = Outbox(core.faults.append)   # never raises; rx.log_faults says why
            self.pubs = {name: bus.publisher(key(swarm, i)) for name, key in (
                ("beacon", keys.beacon), ("links", keys.links), ("status", keys.status),
                ("vehicle", keys.vehicle))}
            bus.declare_token(keys.alive(swarm, i))
            log.info("agent %d (fixed_wing) up in swarm %r; loiter radius %.0f m", i, swarm,
                     self.ctl.loiter_radius_m)
            if self.launching:
                self.launch = self._launch()
            self._loop()
            self._final()
            return 0
        finally:
            bus.close(linger_s=FINAL_LINGER_S)

    def _launch(self):
        """The launch step, on the agent's own link (its streams set already)."""
        from rdv.mavlink.launch import Launch

        i = self.id
        return Launch(self.link, self.launch_alt_m,
                      say=lambda text: log.info("agent %d: %s", i, text), ask_streams=False,
                      quiet_position=True,
                      ekf_reported=self.streams.accepted("EKF_STATUS_REPORT"),
                      extended_state=self.pilot.airborne.extended_state)

    def _on_world(self, key: str, alive: bool) -> None:
        self.swarm_clock.world_alive = alive

    def _loop(self) -> None:
        link, pilot, inbox, rx = self.link, self.pilot, self.inbox, self.rx
        last_rx_wall = time.monotonic()
        silent = False
        while inbox.stop_reason is None:
            if link.poll(0.005):
                arrived = last_rx_wall = time.monotonic()
                if silent:
                    # A reconnect (maybe a restarted vehicle): set up again, and wait for
                    # it to fly before taking over again (harmless if it still does).
                    silent = False
                    log.info("agent %d: the vehicle is talking again", self.id)
                    self._set_up()                    # a restarted one forgot it all
                    pilot.reset()
                self.streams.watch()
                self._vehicle_step(arrived)
            elif not silent and time.monotonic() - last_rx_wall > _SILENT_WALL_S:
                silent = True
                self.silences += 1
                log.warning("agent %d: no telemetry for %g s (wall); the vehicle or the link "
                            "is gone (%d so far)", self.id, _SILENT_WALL_S, self.silences)
            # On the vehicle's clock; while it is silent that clock stands still, so keep
            # the heartbeat going on wall time: a vehicle that listens (udpin) and comes
            # back only answers a companion it hears from.
            link.tick(time.monotonic() if silent else None)
            link.sync_clock()
            inbox.drain()
            rx.drain_beacons()

    def _vehicle_step(self, arrived_wall_s: float) -> None:
        """After a poll that brought telemetry (received by ``arrived_wall_s``)."""
        tel = self.link.telemetry
        t_fix = tel.position_time_s
        if self.launch is not None and not self.launch.done:
            outcome = self.launch.step()
            if outcome is not None and outcome.startswith("abandoned"):
                self.pilot.defer(f"the launch was {outcome}")
        elif t_fix is not None:
            self.pilot.watch(t_fix)
            if self.pilot.takeovers != self.takeovers_seen:
                # The altitude to hold is the one at the take-over (or the control
                # table's), not the runway's where the first fix may have been taken.
                self.takeovers_seen = self.pilot.takeovers
                self.core.control_state = None
        if t_fix is None or t_fix == self.last_fix_t:
            return
        last = self.last_fix_t
        if last is not None and t_fix < last - 1.0:
            # A restarted vehicle: it forgot its streams and GUIDED; wait for it to fly.
            self.clock_jumps += 1
            log.warning("agent %d: the vehicle's clock went back from %.2f to %.2f s (a "
                        "restart?); setting it up again", self.id, last, t_fix)
            if time.monotonic() - self.set_up_wall_s > _SILENT_WALL_S:
                self._set_up()
            self.pilot.reset()
        elif last is not None and t_fix - last < 1.0:
            self.pilot.flown(t_fix - last)
        self.last_fix_t = t_fix
        usable = self._position_usable()
        stamp = self._stamp(t_fix, arrived_wall_s)
        if stamp is None:
            return
        if usable:
            self._fly(stamp, t_fix)
        if stamp >= self.next_vehicle_status_t:      # also while it waits for a position
            self.next_vehicle_status_t = stamp + 1.0
            self.outbox.send(self.pubs["vehicle"],
                             self.pilot.status(stamp, self.silences, vehicle_t_s=t_fix))
        self.rx.log_faults()

    def _fly(self, stamp: float, t_fix: float) -> None:
        """The usable fix stamped ``stamp`` (swarm) / ``t_fix`` (vehicle) through the core;
        its command to the pilot."""
        tel = self.link.telemetry
        odom = odometry_from_telemetry(self.id, self.odom_seq, stamp, tel.position_enu_m,
                                       tel.velocity_enu_mps)
        if odom is None:
            self.bad_telemetry += 1
            if self.bad_telemetry in (1, 10, 100, 1000):
                log.warning("agent %d: unusable telemetry (%d so far)", self.id,
                            self.bad_telemetry)
            return
        # One number per usable fix: unusable ones are counted apart, and fixes the link
        # replaced between polls are not odometry missed.
        self.odom_seq += 1
        self.inbox.drain()              # the world clock and netem first, then
        self.rx.drain_beacons()         # the beacons, as in an agent process
        u = _act(self.core, odom, self.outbox, self.pubs, self.failed_steps)
        if u is not None:
            self.pilot.fly(u, t_fix)

    def _stamp(self, t_fix: float, arrived_wall_s: float) -> float | None:
        """The swarm's time at which the fix stamped ``t_fix`` by the vehicle was taken
        (None while the swarm's clock is not decided); never before the last stamp."""
        clock = self.swarm_clock
        source = clock.source
        if source is None:
            return None
        self.said_clock(source, "agent %d: stamping with %s", self.id,
                        "the world's clock" if source == "world" else
                        "its own clock (no world; UTC since 2015-01-01)")
        taken = self.link.clock.wall_of(t_fix, arrived_wall_s)
        stamp = clock.at(taken)
        if stamp is None:
            return None
        self.ages_s.append(arrived_wall_s - taken)
        self.offsets_s.append(stamp - t_fix)
        if self.last_stamp is not None and stamp <= self.last_stamp:
            if self.last_stamp - stamp > 1.0:      # a world that started over: follow it
                self.last_stamp = stamp
                return stamp
            stamp = self.last_stamp + 1e-6
        self.last_stamp = stamp
        return stamp

    def _position_usable(self) -> bool:
        """Whether the vehicle's position may be used now; says what it waits for."""
        from rdv.mavlink.readiness import position_waits

        waits = position_waits(self.link.telemetry,
                               ekf_reported=self.streams.accepted("EKF_STATUS_REPORT"))
        if not waits:
            self.said_position((), "agent %d: the vehicle's position is usable", self.id)
            return True
        had = self.said_position.last == ()
        self.said_position(waits, "agent %d: %s: %s; not using it until then", self.id,
                           "the vehicle's position is lost" if had else
                           "waiting for the vehicle's position", "; ".join(waits),
                           level=logging.WARNING if had else logging.INFO)
        return False

    def _final(self) -> None:
        pilot, core = self.pilot, self.core
        span, sent = pilot.guided_span_s, pilot.commands_sent
        log.info("agent %d stopping (%s); %d %s sent in %.1f s of vehicle time in "
                 "GUIDED (%.1f Hz), %d refused, %d bad telemetry, %d silences, %d clock "
                 "jumps, %d failsafe entries, %d hand-backs", self.id, self.inbox.stop_reason,
                 sent, pilot.command_name, span, sent / span if span > 0 else 0.0,
                 pilot.refused(), self.bad_telemetry, self.silences, self.clock_jumps,
                 pilot.failsafe_entries, pilot.hand_backs)
        if self.ages_s:
            vc = self.link.clock
            log.info("agent %d: the last %d fixes: age %.1f ms median (%.1f ms at most); "
                     "swarm time − vehicle time %.3f s median (%.3f..%.3f); the vehicle's "
                     "clock at %.3f× wall time (%d TIMESYNC answers)", self.id,
                     len(self.ages_s), 1e3 * statistics.median(self.ages_s),
                     1e3 * max(self.ages_s), statistics.median(self.offsets_s),
                     min(self.offsets_s), max(self.offsets_s), vc.rate, vc.answers)
        self.outbox.send(self.pubs["status"], core.status(final=True))
        self.outbox.send(self.pubs["vehicle"], pilot.status(
            self.last_stamp or 0.0, self.silences, final=True, vehicle_t_s=self.last_fix_t))
        self.rx.log_faults()


def _act(core: AgentCore, odom: Odometry, outbox: Outbox, pubs, failed_steps: CountLog):
    """One odometry through the core; publish its beacon, links and status (``pubs`` by
    name) through the outbox, which never raises; return the command's u (or None)."""
    try:
        out = core.on_odometry(odom)
    except (ValueError, FloatingPointError) as err:     # never fatal: skip this sample
        failed_steps(err)
        return None
    for name, msg in (("beacon", out.beacon), ("links", out.links), ("status", out.status)):
        if msg is not None:
            outbox.send(pubs[name], msg)
    cmd = out.command
    if cmd is None or len(cmd.u) != 5 or not all(math.isfinite(x) for x in cmd.u):
        return None
    return cmd.u
