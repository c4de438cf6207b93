"""``rdv uav-bridge``: parse flags → :class:`rdv.uav_bridge.bridge.BridgeConfig` → ``run``.

Bad flags raise :class:`rdv.comms.config.ConfigError` naming the flag, which ``rdv`` prints as
one line with exit status 2.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from rdv.comms.config import ConfigError, field_float, field_int, parse_origin
from rdv.comms.output import check_output_path
from rdv.comms.session import add_session_arguments, identity_of, options_from_args
from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink.io import parse_url, signing_key_option
from rdv.uav_bridge.autopilots import AUTOPILOTS, DEFAULT_AUTOPILOT
from rdv.uav_bridge.bridge import BACKENDS, BridgeConfig, run
from rdv.uav_bridge.inner_loops import Envelope, speed_limits_mps, wrap_pi
from rdv.uav_bridge.pointmass_backend import PRESETS, RHO0_KGPM3, isa_density_kgpm3
from rdv.uav_bridge.state import BackendError, InitialCondition
from rdv.uav_bridge.vehicle import ParamError

__all__ = ["LOG_LEVEL", "add_arguments", "config_from_args", "main"]

LOG_LEVEL = "INFO"

POINTMASS_AIRCRAFT = tuple(PRESETS)          # the point mass's aero presets


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--swarm", required=True, metavar="NAME", help="swarm name")
    p.add_argument("--id", type=int, required=True, metavar="ID",
                   help="agent id = MAVLink system id (1..254)")
    p.add_argument("--aircraft", default="c172x", metavar="MODEL",
                   help="JSBSim aircraft (tuned: c172x, c172p, J3Cub; default c172x)")
    p.add_argument("--mavlink", required=True, metavar="URL",
                   help="where the vehicle speaks MAVLink: udpout:HOST:PORT (send to a "
                        "GCS/companion there, as SITL), udpin:HOST:PORT (listen, answer "
                        "whoever spoke last), tcpin:HOST:PORT (listen for one TCP client "
                        "at a time, as SITL's SERIALn ports), tcp:HOST:PORT (connect, "
                        "reconnecting), or a serial device, as a flight controller's "
                        "TELEM port: /dev/ttyUSB0 (57600 baud), /dev/ttyUSB0,921600 or "
                        "serial:/dev/ttyUSB0:921600")
    p.add_argument("--start", choices=("air", "ground"), default="air",
                   help="air (default): flying, armed, in FBWB at --alt-m, as rdv up and "
                        "the fixed-wing agent expect; ground: as ArduPlane starts, disarmed "
                        "in MANUAL on the runway at --alt-m, home there (take off with "
                        "mode TAKEOFF and arm)")
    p.add_argument("--lat", type=float, default=0.0, metavar="DEG", help="start latitude")
    p.add_argument("--lon", type=float, default=0.0, metavar="DEG", help="start longitude")
    p.add_argument("--alt-m", type=float, default=1000.0, metavar="M",
                   help="start altitude above mean sea level (= WGS-84 ellipsoid)")
    p.add_argument("--heading-deg", type=float, default=0.0, metavar="D",
                   help="start true heading, clockwise from north")
    p.add_argument("--airspeed-mps", type=float, default=50.0, metavar="V",
                   help="start (and cruise) true airspeed")
    p.add_argument("--origin", default=None, metavar="LAT,LON[,ALT_M]",
                   help="geodetic origin of LOCAL_POSITION_NED and HOME_POSITION "
                        "(default: the start point at 0 m)")
    p.add_argument("--speed", type=float, default=1.0, metavar="K",
                   help="sim speed: 1 = real time, K = K× real time, 0 = as fast as possible")
    p.add_argument("--backend", choices=BACKENDS, default="jsbsim",
                   help="flight model: JSBSim, or the eq. 58 point mass (fast tests)")
    p.add_argument("--signing-key", default=None, metavar="HEX",
                   help="MAVLink 2 signing key, 64 hex digits; unsigned packets are rejected")
    p.add_argument("--signing-key-file", default=None, metavar="PATH",
                   help="MAVLink 2 signing key from a file (64 hex digits, mode 0600): "
                        "keeps the key out of the command line")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds of sim time (default: run until signalled)")
    p.add_argument("--autopilot", choices=sorted(AUTOPILOTS), default=DEFAULT_AUTOPILOT,
                   help="the autopilot it behaves as toward a companion and a ground "
                        "station (default arduplane: ArduPlane 4.6.2)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set an autopilot parameter at start (repeatable), e.g. "
                        "FS_GCS_ENABL=1")
    p.add_argument("--stats-json", type=Path, default=None, metavar="PATH",
                   help="write counters and the real-time factor as JSON at exit")
    p.add_argument("--clock", choices=("own", "world"), default="own",
                   help="own: pace at --speed; world: follow the world's sim clock "
                        "(rdv/<swarm>/clock over Zenoh; --speed is then ignored)")
    add_session_arguments(p)


def _origin(text: str | None, lat_deg: float, lon_deg: float) -> GeodeticPoint:
    """--origin, or the start point at 0 m."""
    if text is None:
        return GeodeticPoint.from_degrees(lat_deg, lon_deg, 0.0)
    return parse_origin(text)


def _params(items: list[str]) -> tuple[tuple[str, float], ...]:
    out = []
    for item in items:
        name, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not name or not math.isfinite(number):
            raise ConfigError("--param", f"expected NAME=VALUE with a finite number, got "
                              f"{item!r}")
        out.append((name.strip().upper(), number))
    return tuple(out)


def config_from_args(args: argparse.Namespace) -> BridgeConfig:
    swarm = str(args.swarm)
    if not swarm or any(c in swarm for c in "/*$?# "):
        raise ConfigError("--swarm", f"must be a non-empty name without / * $ ? # or spaces, "
                          f"got {swarm!r}")
    agent_id = field_int(args.id, "--id", min_value=1, max_value=254)
    try:
        url = parse_url(args.mavlink)
    except ValueError as err:
        raise ConfigError("--mavlink", str(err)) from None
    lat = field_float(args.lat, "--lat", min_value=-89.0, max_value=89.0)
    lon = field_float(args.lon, "--lon", min_value=-180.0, max_value=180.0)
    ground = args.start == "ground"
    alt = field_float(args.alt_m, "--alt-m", min_value=-400.0 if ground else 30.0,
                      max_value=4000.0)
    heading = field_float(args.heading_deg, "--heading-deg")
    speed = field_float(args.speed, "--speed", min_value=0.0)
    if args.backend not in BACKENDS:
        raise ConfigError("--backend", f"must be one of {', '.join(BACKENDS)}")
    aircraft = str(args.aircraft)
    envelope = Envelope()
    if args.backend == "pointmass":
        if aircraft not in POINTMASS_AIRCRAFT:
            raise ConfigError("--aircraft", f"the point-mass backend models "
                              f"{' or '.join(POINTMASS_AIRCRAFT)}, got {aircraft!r}")
        envelope = PRESETS[aircraft][1]
    else:
        from rdv.uav_bridge.jsbsim_backend import AIRFRAMES, available_aircraft

        if aircraft not in AIRFRAMES:
            raise ConfigError("--aircraft", f"no tuned inner loops for {aircraft!r}; "
                              f"supported: {', '.join(sorted(AIRFRAMES))}")
        if aircraft not in available_aircraft():
            raise ConfigError("--aircraft", f"JSBSim has no aircraft {aircraft!r}")
        envelope = AIRFRAMES[aircraft][0]
    # Airspeed: inside the airframe's envelope at the start altitude (true airspeed).
    eas_to_tas = math.sqrt(RHO0_KGPM3 / isa_density_kgpm3(alt))
    lo, hi = speed_limits_mps(envelope, eas_to_tas)
    airspeed = field_float(args.airspeed_mps, "--airspeed-mps", min_value=round(lo, 1),
                           max_value=round(hi, 1))
    key = signing_key_option(args.signing_key, path=args.signing_key_file)
    duration = None
    if args.duration is not None:
        duration = field_float(args.duration, "--duration", min_value=0.0, min_exclusive=True)
    params = _params(args.param)
    if args.stats_json is not None:                 # checked before the flight, not after
        check_output_path(args.stats_json, "--stats-json")
    session = (options_from_args(args, identity_of("monitor", args.swarm), reader=True)
               if args.clock == "world" else None)
    initial = InitialCondition(lat_rad=math.radians(lat), lon_rad=math.radians(lon),
                               alt_m=alt, heading_rad=wrap_pi(math.radians(heading)),
                               airspeed_mps=airspeed)
    return BridgeConfig(swarm=swarm, agent_id=agent_id, mavlink=url, initial=initial,
                        origin=_origin(args.origin, lat, lon), aircraft=aircraft,
                        backend=args.backend, speed=speed, signing_key=key,
                        autopilot=args.autopilot, duration_s=duration, params=params,
                        stats_path=args.stats_json,
                        clock=args.clock, session=session, start=args.start)


def main(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    try:
        return run(cfg)
    except ParamError as err:       # a --param the personality does not have or refuses
        raise ConfigError("--param", str(err)) from None
    except BackendError as err:     # e.g. JSBSim cannot trim at this airspeed and altitude
        raise ConfigError(err.field, str(err)) from None
    except OSError as err:          # e.g. the port is taken, the serial device missing
        raise ConfigError("--mavlink", f"{cfg.mavlink}: {err.strerror or err}") from None
