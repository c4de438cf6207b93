"""The bridge process: flight model + inner loops + MAVLink vehicle, on a sim clock.

:func:`run` owns one loop, single-threaded::

    while running:
        if the clock allows the next step:
            take queued MAVLink input → vehicle
            vehicle → flight target (mode, setpoints, failsafe)
            backend.step(target)                    # inner loops + one model step
            vehicle → replies and due telemetry → endpoint
        else:
            block on the socket until the step is due (serving input meanwhile)

The bridge knows nothing of the rendezvous protocol; it is a vehicle. Its sim time starts
at 0 (or at the followed clock's time) and every timeout and telemetry interval is
measured in it.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rdv.comms.output import write_json
from rdv.comms.proc import ParentWatch, parent_pid_from_env
from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink.io import MavEndpoint, MavlinkUrl
from rdv.uav_bridge.autopilots import AUTOPILOTS, DEFAULT_AUTOPILOT
from rdv.uav_bridge.clock import PacedClock, SimClock
from rdv.uav_bridge.launch import GroundStart
from rdv.uav_bridge.state import InitialCondition
from rdv.uav_bridge.vehicle import Vehicle, VehicleConfig

__all__ = ["BACKENDS", "BridgeConfig", "BridgeStats", "make_backend", "run"]

BACKENDS = ("jsbsim", "pointmass")


@dataclass(frozen=True, slots=True)
class BridgeConfig:
    """Everything one bridge process needs (validated by :mod:`rdv.uav_bridge.cli`)."""

    swarm: str
    agent_id: int                       # MAVLink system id
    mavlink: MavlinkUrl
    initial: InitialCondition
    origin: GeodeticPoint               # local NED origin of LOCAL_POSITION_NED
    aircraft: str = "c172x"
    backend: str = "jsbsim"
    autopilot: str = DEFAULT_AUTOPILOT  # the personality (rdv.uav_bridge.autopilots)
    speed: float = 1.0                  # sim seconds per wall second; 0 = unpaced
    signing_key: bytes | None = field(default=None, repr=False)
    duration_s: float | None = None     # stop after this much sim time (None: run on)
    params: tuple[tuple[str, float], ...] = ()     # --param NAME=VALUE, set at start
    stats_path: Path | None = None
    clock: str = "own"                  # "own": PacedClock(speed); "world": follow Zenoh
    start: str = "air"                  # "air": flying; "ground": on the runway, disarmed
    session: Any = None                 # comms.session.SessionOptions, for clock="world"


@dataclass(slots=True)
class BridgeStats:
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    steps: int = 0

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf


def make_backend(cfg: BridgeConfig) -> Any:
    """The flight model named by ``cfg.backend`` (imports JSBSim only when used), in the
    air or, ``cfg.start == "ground"``, behind a runway (:mod:`rdv.uav_bridge.launch`)."""
    if cfg.backend == "jsbsim":
        from rdv.uav_bridge.jsbsim_backend import AIRFRAMES, DT_S, JSBSimBackend

        def model(ic: InitialCondition) -> Any:
            return JSBSimBackend(cfg.aircraft, ic)
        envelope, dt = AIRFRAMES[cfg.aircraft][0], DT_S
    elif cfg.backend == "pointmass":
        from rdv.uav_bridge.pointmass_backend import DT_S as PM_DT_S
        from rdv.uav_bridge.pointmass_backend import PRESETS, PointMassBackend

        aero, envelope = PRESETS[cfg.aircraft]

        def model(ic: InitialCondition) -> Any:
            return PointMassBackend(ic, aero=aero, envelope=envelope)
        dt = PM_DT_S
    else:
        raise ValueError(f"unknown backend {cfg.backend!r}")
    if cfg.start == "ground":
        return GroundStart(model, cfg.initial, envelope, dt)
    return model(cfg.initial)


def run(cfg: BridgeConfig, *, clock: SimClock | None = None, log: Any = sys.stderr) -> int:
    """Run the bridge until SIGINT/SIGTERM or ``cfg.duration_s``; returns an exit status.

    ``clock`` defaults to the bridge's own :class:`PacedClock` at ``cfg.speed``, or, with
    ``cfg.clock == "world"``, to the world's clock over Zenoh
    (:class:`rdv.uav_bridge.clock.WorldClockSubscriber`); any
    :class:`rdv.uav_bridge.clock.SimClock` may be passed instead.
    """
    backend = make_backend(cfg)
    endpoint = MavEndpoint(cfg.mavlink, source_system=cfg.agent_id, source_component=1,
                           signing_key=cfg.signing_key)
    state = backend.state
    vcfg = VehicleConfig(system_id=cfg.agent_id, origin=cfg.origin,
                         cruise_airspeed_mps=cfg.initial.airspeed_mps,
                         min_interval_s=backend.dt_s, params=cfg.params)
    vehicle = AUTOPILOTS[cfg.autopilot](vcfg, endpoint.mav, backend.envelope, state)
    vehicle.link_counters = endpoint.counters

    stop = {"flag": False}

    def _stop(signum: int, frame: Any) -> None:
        stop["flag"] = True

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    launcher = ParentWatch(parent_pid_from_env())       # rdv up (or a test) gone: stop
    follower = None
    if clock is None and cfg.clock == "world":
        from rdv.uav_bridge.clock import WorldClockSubscriber

        follower = clock = WorldClockSubscriber(cfg.swarm, cfg.session)
    clock = clock or PacedClock(cfg.speed)
    dt = backend.dt_s
    # The first step starts at the clock's start (0 for the own pacer; the first tick
    # received for a followed clock).
    start = clock.start_s()
    while start is None and not stop["flag"] and launcher.alive():
        endpoint.recv(0.01)
        start = clock.start_s()
    t0 = 0.0 if start is None else start
    t = t0
    k = 0
    _banner(cfg, endpoint, t0, log)
    wall0 = time.perf_counter()
    end_t = None if cfg.duration_s is None else t0 + cfg.duration_s
    for m in vehicle.outgoing(t, state):
        endpoint.send(m)
    try:
        while not stop["flag"] and launcher.alive():
            t_next = t0 + (k + 1) * dt
            if end_t is not None and t_next > end_t + 1e-9:
                break
            wait = clock.wait_hint_s(t_next)     # 0 when due (the pacer may slip here)
            if wait > 0.0:
                _serve(endpoint, vehicle, endpoint.recv(min(wait, 0.05)), t, state)
                continue
            _serve(endpoint, vehicle, endpoint.recv(0.0), t, state)
            target = vehicle.control_target(t, state)
            state = backend.step(target)
            k += 1
            t = t_next
            for m in vehicle.outgoing(t, state):
                endpoint.send(m)
    finally:
        # Our handlers stay until the report is written: a launcher may signal twice (its
        # group, then each child), and the default action would kill the write midway.
        wall = time.perf_counter() - wall0
        stats = BridgeStats(sim_time_s=t - t0, wall_time_s=wall, steps=k)
        endpoint.close()
        backend.close()
        _report(cfg, stats, endpoint, vehicle, clock, log)
        if follower is not None:
            follower.close()
        for s, h in old.items():
            signal.signal(s, h)
    return 0


def _banner(cfg: BridgeConfig, endpoint: MavEndpoint, t0: float, log: Any) -> None:
    print(f"rdv uav-bridge: system {cfg.agent_id} ({cfg.autopilot}, {cfg.backend} "
          f"{cfg.aircraft}) on {endpoint.describe()}"
          f"{', signed' if cfg.signing_key else ''}; "
          f"{cfg.start} start; {_clock_text(cfg)}; sim time starts at {t0:g} s", file=log,
          flush=True)


def _ignored_text(vc: Any) -> str:
    if not vc.ignored:
        return ""
    return " (" + ", ".join(f"{k} {n}" for k, n in sorted(vc.ignored.items())) + ")"


def _connections_text(cfg: BridgeConfig, lc: Any) -> str:
    if not cfg.mavlink.stream:
        return ""
    refused = f", {lc.clients_refused} clients refused" if lc.clients_refused else ""
    return f"; {lc.connections} connections, {lc.connection_losses} lost{refused}"


def _clock_text(cfg: BridgeConfig) -> str:
    if cfg.clock == "world":
        return f"following the world clock of swarm {cfg.swarm!r}"
    return "unpaced" if cfg.speed == 0 else f"speed {cfg.speed:g}x"


def _serve(endpoint: MavEndpoint, vehicle: Vehicle, msgs: list[Any], t: float,
           state: Any) -> None:
    """Hand each message to the vehicle and send its replies back to the sender."""
    for m in msgs:
        vehicle.handle(m, t, state)
        replies = vehicle.replies()
        if replies:
            to = endpoint.reply_address(m)
            for r in replies:
                endpoint.send(r, to)


def _report(cfg: BridgeConfig, stats: BridgeStats, endpoint: MavEndpoint, vehicle: Vehicle,
            clock: Any, log: Any) -> None:
    lc, vc = endpoint.counters, vehicle.counters
    print(f"rdv uav-bridge: system {cfg.agent_id}: {stats.sim_time_s:.1f} s sim in "
          f"{stats.wall_time_s:.2f} s wall ({stats.real_time_factor:.1f}x); "
          f"{lc.messages} messages in, {lc.dropped} dropped "
          f"({lc.bad_data} garbage, {lc.truncated} truncated, {lc.unsigned_rejected} unsigned, "
          f"{lc.bad_signature} bad signature){_connections_text(cfg, lc)}; "
          f"{vc.failsafe_entries} failsafe entries; "
          f"{vc.ignored_total} ignored{_ignored_text(vc)}", file=log, flush=True)
    if cfg.stats_path is None:
        return
    doc = {
        "system_id": cfg.agent_id,
        "autopilot": cfg.autopilot,
        "signed": cfg.signing_key is not None,
        "backend": cfg.backend,
        "aircraft": cfg.aircraft,
        "speed": cfg.speed,
        "sim_time_s": stats.sim_time_s,
        "wall_time_s": stats.wall_time_s,
        "steps": stats.steps,
        "real_time_factor": stats.real_time_factor,
        "clock_slips": getattr(clock, "slips", 0),
        "link": {k: getattr(lc, k) for k in lc.__dataclass_fields__},
        "vehicle": vc.as_dict(),
        "final": {"armed": vehicle.armed, "mode": getattr(vehicle, "mode", None),
                  "failsafe": vehicle.failsafe},
    }
    write_json(doc, cfg.stats_path)
