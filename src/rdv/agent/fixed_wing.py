"""The fixed-wing agent process: one agent flying one MAVLink vehicle.

``run(config)`` is an ordinary agent (:class:`rdv.agent.core.AgentCore`: beacons, neighbour
table, guidance, links and status over Zenoh, one liveliness token) whose body is a
MAVLink vehicle (the bridge, ``rdv uav-bridge``, or a real autopilot) reached through
:class:`rdv.mavlink.link.VehicleLink`, the companion-computer client:

1. connect, wait for the autopilot's HEARTBEAT, ask for GLOBAL_POSITION_INT at the
   control rate, SYS_STATUS/ATTITUDE/VFR_HUD at 2 Hz and nothing else (arm if needed);
   switch to GUIDED once the first setpoint streams;
2. every GLOBAL_POSITION_INT becomes the core's odometry: the geodetic fix converted to
   the swarm's local ENU frame at the scenario's one geodetic origin, the velocity in
   ENU, stamped with the vehicle's time (with ``--clock world`` on the bridge that is
   the swarm's sim time, the world's ``rdv/<swarm>/clock``);
3. when the core acts, its command u = (v_cmd, γ_cmd, ψ̇_cmd, η, ψ) (the eq. 61-64
   setpoints of :mod:`rdv.kinds.fixed_wing`) is streamed as
   SET_POSITION_TARGET_LOCAL_NED, velocity + yaw_rate: the velocity vector carries
   the course, flight-path angle and airspeed, and yaw_rate = −ψ̇_cmd (NED) the turn,
   which the vehicle flies as the coordinated bank atan(v·ψ̇/g) = η; the link re-sends
   it at ``setpoint_rate_hz`` of vehicle time.

Bad telemetry (NaN, out of range) and a silent vehicle are logged and counted, never
fatal. SIGINT/SIGTERM or the death of the launcher stop it.
"""

from __future__ import annotations

import logging
import math
import queue
import time
from dataclasses import dataclass, field, replace

from rdv.agent.core import AgentCore
from rdv.agent.node import FINAL_LINGER_S, on_beacon, put_message
from rdv.comms import codec, keys
from rdv.comms.config import ConfigError
from rdv.comms.messages import MAX_ABS_POSITION_M, Netem, Odometry
from rdv.comms.proc import CountLog, SourceLog, install_stop_signals, parent_alive
from rdv.comms.session import Bus, SessionOptions
from rdv.math.control import ned_velocity_setpoint
from rdv.math.geodesy import GeodeticPoint
from rdv.scenario import AgentParams

__all__ = ["FixedWingConfig", "odometry_from_telemetry", "run"]

log = logging.getLogger("rdv.agent.fixed_wing")

_BEACON, _ALIVE, _NETEM, _STOP = range(4)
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
    """The core's odometry from one telemetry sample, or None if it is unusable (missing,
    non-finite or absurd). Heading: the ENU course of the velocity (None when it is ~0)."""
    if position_enu_m is None or velocity_enu_mps is None or not math.isfinite(t_s):
        return None
    vals = (*position_enu_m, *velocity_enu_mps)
    if not all(math.isfinite(x) for x in vals):
        return None
    if any(abs(x) > MAX_ABS_POSITION_M for x in position_enu_m):
        return None
    if any(abs(x) > 1000.0 for x in velocity_enu_mps):
        return None
    ve, vn = velocity_enu_mps[0], velocity_enu_mps[1]
    heading = math.atan2(vn, ve) if math.hypot(ve, vn) > 1e-3 else None
    return Odometry(src=agent_id, seq=seq, t=float(t_s), body=agent_id, kind="fixed_wing",
                    position=tuple(float(x) for x in position_enu_m),
                    velocity=tuple(float(x) for x in velocity_enu_mps), heading=heading,
                    aux=())


def run(config: FixedWingConfig) -> int:
    """Fly until stopped. Returns the exit status (0; 1 if the vehicle never answered)."""
    from rdv.mavlink.link import CommandTimeout, VehicleLink
    from rdv.mavlink.protocol import MODES

    swarm, i = config.swarm, config.params.agent_id
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    install_stop_signals(inbox, _STOP)
    # Telemetry (GLOBAL_POSITION_INT) is asked for at the control rate, and the core acts
    # on the first fix at or after its next control time. The vehicle's fixes sit on its
    # own step grid (120 Hz for JSBSim, 50 Hz for the point mass: 20 Hz comes as 0.04 s
    # and 0.06 s gaps there), so one may come a step early; with the period exactly the
    # telemetry's, that fix would be skipped and the rate halved for a cycle. A control
    # period of 0.7 telemetry periods acts on every fix the agent reads (one that reads
    # two fixes in one batch, being slow, acts once).
    # The agent's clock is its vehicle's. Vehicles following one world clock agree, but
    # a bridge that cannot sustain the speed falls behind it, so a neighbour's beacon can
    # be stamped seconds "ahead": refuse only what is absurd (> 30 s ahead).
    telemetry_hz = max(config.params.control_rate_hz or config.params.rate_hz, 10.0)
    core = AgentCore(replace(config.params, control_rate_hz=telemetry_hz / 0.7,
                             max_future_s=max(config.params.max_future_s, 30.0)))
    ctl = core.control_params
    bad_beacon = SourceLog(log, "bad beacon")
    bad_netem = SourceLog(log, "bad netem")
    bad_telemetry = 0
    failed_steps = CountLog(log, "agent %d: control step failed (%d so far): %s", i)
    link = VehicleLink(config.mavlink, origin=config.origin,
                       setpoint_rate_hz=config.setpoint_rate_hz,
                       signing_key=config.signing_key)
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
                stop_reason = _stop_requested(inbox, config.parent_pid)
                if time.monotonic() > deadline:
                    log.error("agent %d: no vehicle heartbeat on %s in %g s", i,
                              config.mavlink, config.connect_timeout_wall_s)
                    return 1
        if stop_reason is not None:
            return 0
        # Only what the agent uses: the position fix at the control rate, the state a few
        # times a second, nothing else (every message costs decoding on a shared CPU).
        for message, hz in (("GLOBAL_POSITION_INT", telemetry_hz), ("SYS_STATUS", 2.0),
                            ("ATTITUDE", 2.0), ("VFR_HUD", 2.0), ("LOCAL_POSITION_NED", 0.0),
                            ("GPS_RAW_INT", 0.0), ("EXTENDED_SYS_STATE", 0.0)):
            try:
                result = link.set_message_interval(message, hz)
                if result != 0:
                    log.info("agent %d: the vehicle refused %s at %g Hz (MAV_RESULT %d)", i,
                             message, hz, result)
            except CommandTimeout as err:
                log.error("agent %d: vehicle set-up: %s", i, err)
        try:
            if not link.telemetry.armed:
                link.arm()
        except CommandTimeout as err:
            log.error("agent %d: vehicle set-up: %s", i, err)
        log.info("agent %d: vehicle system %s on %s, mode %s", i, link.target_system,
                 config.mavlink, link.telemetry.mode_name)
        guided = False          # GUIDED only once the first setpoint is streaming
        next_guided_try_t = -math.inf
        guided_mode = MODES["GUIDED"]
        guided_span_s = 0.0     # vehicle time flown in GUIDED (for the setpoint rate)

        # ------------------------------------------------------------ the swarm
        bus = Bus(config.session)
        put = inbox.put
        bus.subscribe(keys.beacons_all(swarm), lambda k, p: put((_BEACON, k, p)))
        bus.subscribe(keys.netem_all(swarm), lambda k, p: put((_NETEM, k, p)))
        bus.subscribe_liveliness(keys.alive_all(swarm), lambda k, a: put((_ALIVE, k, a)))
        pub_beacon = bus.publisher(keys.beacon(swarm, i))
        pub_links = bus.publisher(keys.links(swarm, i))
        pub_status = bus.publisher(keys.status(swarm, i))
        bus.declare_token(keys.alive(swarm, i))
        log.info("agent %d (fixed_wing) up in swarm %r; loiter radius %.0f m", i, swarm,
                 ctl.loiter_radius_m)

        last_fix_t: float | None = None
        odom_seq = 0
        faults_logged = 0
        last_rx_wall = time.monotonic()
        silent = False
        silences = clock_jumps = 0
        mode_seen = link.telemetry.mode
        next_parent_check = time.monotonic() + 1.0
        while stop_reason is None:
            tel = link.telemetry
            if link.poll(0.005):
                last_rx_wall = time.monotonic()
                if silent:
                    # A reconnect (maybe a restarted vehicle): hand-shake again, i.e. ask
                    # for GUIDED with the next setpoint (harmless if it still is).
                    silent, guided, mode_seen = False, False, None
                    log.info("agent %d: the vehicle is talking again", i)
                elif guided and tel.mode != mode_seen and mode_seen == guided_mode:
                    log.warning("agent %d: the vehicle left GUIDED for %s; not overriding",
                                i, tel.mode_name)
                mode_seen = tel.mode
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
                elif guided and last_fix_t is not None and t_fix - last_fix_t < 1.0:
                    guided_span_s += t_fix - last_fix_t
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
                    sent = _act(core, odom, link, pub_beacon, pub_links, pub_status,
                                failed_steps)
                    if sent and not guided and t_fix >= next_guided_try_t:
                        guided = _enter_guided(link, i)
                        if not guided:      # not ready yet, or no answer: ask again later
                            next_guided_try_t = t_fix + _GUIDED_RETRY_S
                    if len(core.faults) > faults_logged:
                        for f in core.faults[faults_logged:]:
                            log.error("agent %d: %s", i, f)
                        faults_logged = len(core.faults)
            # On the vehicle's clock; while it is silent that clock stands still, so keep
            # the heartbeat going on wall time: a vehicle that listens (udpin) and comes
            # back only answers a companion it hears from.
            link.tick(time.monotonic() if silent else None)
            stop_reason = _drain(inbox, core, bad_beacon, bad_netem)
            now = time.monotonic()
            if stop_reason is None and now >= next_parent_check:
                next_parent_check = now + 1.0
                if not parent_alive(config.parent_pid):
                    stop_reason = "parent exited"
        span = guided_span_s
        log.info("agent %d stopping (%s); %d setpoints sent in %.1f s of vehicle time in "
                 "GUIDED (%.1f Hz), %d bad telemetry, %d silences, %d clock jumps", i,
                 stop_reason, link.setpoints_sent, span,
                 link.setpoints_sent / span if span > 0 else 0.0, bad_telemetry, silences,
                 clock_jumps)
        put_message(pub_status, core.status(final=True), core.faults)
        return 0
    finally:
        link.close()
        if bus is not None:
            bus.close(linger_s=FINAL_LINGER_S)


def _enter_guided(link, agent_id: int) -> bool:
    """Ask the vehicle for GUIDED; True once it has accepted."""
    from rdv.mavlink.link import CommandTimeout

    try:
        result = link.set_mode("GUIDED")
    except CommandTimeout as err:
        log.error("agent %d: set mode GUIDED: %s (retrying in %g s)", agent_id, err,
                  _GUIDED_RETRY_S)
        return False
    if result != 0:
        log.error("agent %d: the vehicle refused GUIDED (MAV_RESULT %d; retrying in %g s)",
                  agent_id, result, _GUIDED_RETRY_S)
        return False
    log.info("agent %d: GUIDED, streaming setpoints", agent_id)
    return True


def _act(core: AgentCore, odom: Odometry, link, pub_beacon, pub_links, pub_status,
         failed_steps: CountLog) -> bool:
    """One odometry through the core; publish; stream the setpoint. True if one was set."""
    try:
        out = core.on_odometry(odom)
    except (ValueError, FloatingPointError) as err:     # never fatal: skip this sample
        failed_steps(err)
        return False
    for pub, msg in ((pub_beacon, out.beacon), (pub_links, out.links),
                     (pub_status, out.status)):
        if msg is not None:
            put_message(pub, msg, core.faults)
    cmd = out.command
    if cmd is None or len(cmd.u) != 5 or not all(math.isfinite(x) for x in cmd.u):
        return False
    ctl = core.control_params
    v_cmd, gamma_cmd, rate_cmd, _eta, psi = cmd.u
    v_cmd = min(max(v_cmd, ctl.gains.v_min_mps), ctl.gains.v_max_mps)
    gamma_cmd = min(max(gamma_cmd, -ctl.gains.climb_max_rad), ctl.gains.climb_max_rad)
    # The course the setpoint names is the present one, led by the commanded turn over
    # one setpoint period, so the vehicle's course loop adds ~nothing to the feed-forward.
    lead_s = 1.0 / 20.0
    vn, ve, vd = ned_velocity_setpoint(v_cmd, gamma_cmd, psi + rate_cmd * lead_s)
    link.set_velocity_ned(vn, ve, vd, turn_rate_rps=-rate_cmd)   # ENU left = NED negative
    return True


def _drain(inbox: queue.SimpleQueue, core: AgentCore, bad_beacon: SourceLog,
           bad_netem: SourceLog) -> str | None:
    while True:
        try:
            kind, key, payload = inbox.get_nowait()
        except queue.Empty:
            return None
        if kind == _BEACON:
            on_beacon(key, payload, [core], bad_beacon)   # the same receive path as node.py
        elif kind == _ALIVE:
            if not payload:
                j = keys.agent_id_from_key(key)
                if j is not None:
                    core.peer_departed(j)
        elif kind == _NETEM:
            try:
                core.apply_netem(codec.decode(payload, Netem))
            except codec.DecodeError as err:
                bad_netem(key, str(err))
        elif kind == _STOP:
            return str(key)


def _stop_requested(inbox: queue.SimpleQueue, parent_pid: int | None) -> str | None:
    while True:
        try:
            kind, key, _ = inbox.get_nowait()
        except queue.Empty:
            break
        if kind == _STOP:
            return str(key)
    return None if parent_alive(parent_pid) else "parent exited"
