"""One probe sequence, run over one MAVLink link against a vehicle: the real firmware (SITL)
or the emulator (``rdv uav-bridge``), giving a normalised table of its answers.

The table is what a companion computer or a ground station sees of the vehicle's
protocol, with what depends on the airframe, the build or the clock left out:

* a command's COMMAND_ACK result (by name), the STATUSTEXTs it caused (numbers replaced by
  ``#``) and the replies it was asked for, with their key fields;
* the set of messages a link gets by default and their rates in *vehicle* time (each
  message's ``time_boot_ms`` clock), rounded to 0.5 Hz ("sporadic" below 0.75 Hz);
* each parameter's existence and MAVLink type (never its value, which is the airframe's).

:class:`ProbeLink` is the link (pymavlink's own ``mavutil``, as a ground station has);
:class:`Probe` runs a sequence: a list of :class:`Step`, each a name and a function of the
link returning one answer (a JSON-able dict). A vehicle's sequence is a function of its
options returning its steps: :func:`arduplane_sequence` here; ArduCopter and ArduRover add
theirs beside it and reuse the link, the steps' helpers and :func:`compare`.

Every sequence first brings the vehicle to the same state, as ArduPilot's autotest does:
for ArduPlane, on the ground with a 3D fix and home, then ``ARMING_CHECK 0``, mode TAKEOFF
with ``TKOFF_ALT``, arm, and climb until it is within 5 m of ``TKOFF_ALT``. The probe then
asks its questions in the air. All waits are in vehicle time with a wall deadline.

Run as a script it regenerates the recording (``--sitl DIR --out FILE``) or probes a
running vehicle (``--url URL``); see :func:`main`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

mav = mavutil.mavlink
__all__ = ["Probe", "ProbeLink", "Step", "arduplane_sequence", "compare", "load", "main"]

GCS_SYSID, GCS_COMPID = 255, 190
RESULTS = {getattr(mav, n): n.removeprefix("MAV_RESULT_") for n in dir(mav)
    if n.startswith("MAV_RESULT_") and n != "MAV_RESULT_ENUM_END"}
MISSION_RESULTS = {getattr(mav, n): n.removeprefix("MAV_MISSION_") for n in dir(mav)
                   if n.startswith("MAV_MISSION_") and n[12:13].isupper()
                   and "TYPE" not in n and n != "MAV_MISSION_RESULT_ENUM_END"}
PARAM_TYPES = {getattr(mav, n): n.removeprefix("MAV_PARAM_TYPE_") for n in dir(mav)
               if n.startswith("MAV_PARAM_TYPE_") and n != "MAV_PARAM_TYPE_ENUM_END"}
_NUMBER = re.compile(r"-?\d+(\.\d+)?")


def text_of(msg: Any) -> str:
    """A STATUSTEXT with its numbers as ``#`` (altitudes, headings, ids vary by airframe)."""
    return _NUMBER.sub("#", str(msg.text).rstrip("\x00"))


def rate_class(hz: float) -> float | str:
    """A rate rounded to 0.5 Hz below 2 Hz and to 2.5 Hz above (over a few seconds of
    vehicle time a faster stream's count jitters by a message or two), or "sporadic"
    below 0.75 Hz."""
    if hz < 0.75:
        return "sporadic"
    return round(hz * 2.0) / 2.0 if hz < 2.0 else round(hz / 2.5) * 2.5


# ============================================================================ the link


class ProbeLink:
    """One MAVLink link to the vehicle under probe, as a ground station (system 255).

    It keeps the vehicle's clock (the newest ``time_boot_ms`` it has seen: vehicle time,
    whatever the speed-up), sends a GCS HEARTBEAT every second of it, and keeps every
    message it read with the vehicle time it arrived at, so a step can look at what came
    after its request.
    """

    def __init__(self, url: str, *, wall_timeout_s: float = 60.0,
                 alive: Callable[[], bool] | None = None) -> None:
        self.conn = mavutil.mavlink_connection(url, source_system=GCS_SYSID,
                                               source_component=GCS_COMPID,
                                               dialect="ardupilotmega", autoreconnect=False)
        self.mav = self.conn.mav
        self.wall_timeout_s = wall_timeout_s
        self.alive = alive or (lambda: True)
        self.vt_s = 0.0                     # vehicle time, s
        self.log: list[tuple[float, Any]] = []
        self.sysid = 0
        self.heartbeats = True
        self._hb_due_s = -math.inf
        self._wall_hb = 0.0

    def close(self) -> None:
        self.conn.close()

    # ------------------------------------------------------------------ reading

    def _heartbeat(self) -> None:
        now = time.monotonic()
        if self.heartbeats and (self.vt_s >= self._hb_due_s or now - self._wall_hb > 1.0):
            self.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._hb_due_s, self._wall_hb = self.vt_s + 1.0, now

    def pump(self, timeout_s: float = 0.05) -> Any | None:
        """Read one message (or None), keep it, advance the vehicle clock."""
        self._heartbeat()
        m = self.conn.recv_match(blocking=True, timeout=timeout_s)
        if m is None or m.get_type() == "BAD_DATA":
            return None
        if self.sysid and m.get_srcSystem() != self.sysid:
            return None
        t = getattr(m, "time_boot_ms", None)
        if isinstance(t, int) and m.get_type() != "TIMESYNC":
            self.vt_s = max(self.vt_s, t / 1000.0)
        self.log.append((self.vt_s, m))
        return m

    def mark(self) -> int:
        return len(self.log)

    def since(self, mark: int, kinds: str | Iterable[str] | None = None) -> list[Any]:
        want = {kinds} if isinstance(kinds, str) else None if kinds is None else set(kinds)
        return [m for _, m in self.log[mark:] if want is None or m.get_type() in want]

    def wait(self, pred: Callable[[Any], bool], vehicle_s: float, *,
             wall_s: float | None = None) -> Any | None:
        """The first message read from now on for which ``pred`` holds, within
        ``vehicle_s`` of vehicle time (and a wall deadline); None if none came."""
        end_vt = self.vt_s + vehicle_s
        deadline = time.monotonic() + (wall_s or self.wall_timeout_s)
        while self.vt_s <= end_vt and time.monotonic() < deadline:
            if not self.alive():
                raise RuntimeError("the vehicle is gone")
            m = self.pump()
            if m is not None and pred(m):
                return m
        return None

    def wait_type(self, kind: str, vehicle_s: float, cond: Callable[[Any], bool] | None = None
                  ) -> Any | None:
        return self.wait(lambda m: m.get_type() == kind and (cond is None or cond(m)),
                         vehicle_s)

    def run_for(self, vehicle_s: float) -> None:
        """Read for ``vehicle_s`` of vehicle time."""
        self.wait(lambda m: False, vehicle_s)

    def connect(self, timeout_s: float = 120.0) -> Any:
        """Wait for the vehicle's HEARTBEAT (autopilot component 1) and take its system id."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = self.pump(0.2)
            if (m is not None and m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                    and m.type != mav.MAV_TYPE_GCS):
                self.sysid = m.get_srcSystem()
                return m
        raise TimeoutError(f"no HEARTBEAT in {timeout_s} s")

    # ------------------------------------------------------------------ asking

    def command(self, cmd: int, *params: float, frame: int | None = None,
                x: float = 0.0, y: float = 0.0, z: float = 0.0, vehicle_s: float = 3.0
                ) -> tuple[str | None, int]:
        """Send a command (COMMAND_INT when ``frame`` is given, else COMMAND_LONG with
        ``params`` 1-7), again if no ACK came; (the ACK's result name or None, the log
        mark before sending)."""
        p = list(params) + [0.0] * (7 - len(params))
        mark = self.mark()
        ack = None
        for _ in range(2):                  # once more if no ACK came (a lost datagram)
            if frame is None:
                self.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
            else:
                self.mav.command_int_send(self.sysid, 1, frame, cmd, 0, 0, *p[:4],
                                          int(x), int(y), z)
            ack = self.wait_type("COMMAND_ACK", vehicle_s, lambda a: a.command == cmd)
            if ack is not None:
                break
        return (None if ack is None else RESULTS.get(ack.result, str(ack.result))), mark

    def texts(self, mark: int) -> list[str]:
        return [text_of(m) for m in self.since(mark, "STATUSTEXT")]

    def param(self, name: str, vehicle_s: float = 3.0) -> Any | None:
        self.mav.param_request_read_send(self.sysid, 1, name.encode(), -1)
        return self.wait_type("PARAM_VALUE", vehicle_s,
                              lambda m: str(m.param_id).rstrip("\x00") == name)

    def set_param(self, name: str, value: float, kind: int = mav.MAV_PARAM_TYPE_REAL32,
                  vehicle_s: float = 3.0) -> Any | None:
        self.mav.param_set_send(self.sysid, 1, name.encode(), value, kind)
        return self.wait_type("PARAM_VALUE", vehicle_s,
                              lambda m: str(m.param_id).rstrip("\x00") == name)

    def set_mode(self, number: int) -> tuple[str | None, int]:
        return self.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                            number)

    def mode(self, vehicle_s: float = 2.0) -> int | None:
        hb = self.wait_type("HEARTBEAT", vehicle_s, lambda m: m.get_srcComponent() == 1)
        return None if hb is None else int(hb.custom_mode)

    def position(self, vehicle_s: float = 3.0) -> Any | None:
        return self.wait_type("GLOBAL_POSITION_INT", vehicle_s)

    def interval(self, msg_id: int, interval_us: float) -> str | None:
        return self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)[0]


# ============================================================================ the probe


@dataclass(frozen=True)
class Step:
    """One question: its name (the table's key) and what asks it."""

    name: str
    ask: Callable[[ProbeLink], dict[str, Any]]


@dataclass
class Probe:
    """A sequence of steps run in order over one link (see the module docstring)."""

    steps: list[Step]
    progress: Callable[[str], None] | None = None
    answers: dict[str, Any] = field(default_factory=dict)

    def run(self, link: ProbeLink) -> dict[str, Any]:
        for step in self.steps:
            if self.progress is not None:
                self.progress(step.name)
            try:
                self.answers[step.name] = step.ask(link)
            except Exception as err:  # one failed question must not hide the others
                self.answers[step.name] = {"error": f"{type(err).__name__}: {err}"}
        return self.answers


def compare(expected: dict[str, Any], got: dict[str, Any]) -> list[str]:
    """One line per answer that differs (or is missing on either side)."""
    out = []
    for name in list(expected) + [n for n in got if n not in expected]:
        a, b = expected.get(name), got.get(name)
        if a != b:
            out.append(f"{name}: expected {json.dumps(a, sort_keys=True)}, "
                       f"got {json.dumps(b, sort_keys=True)}")
    return out


def load(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())["answers"]


# ---------------------------------------------------------------- answers common to vehicles


def ack_answer(link: ProbeLink, result: str | None, mark: int, *, settle_s: float = 1.0,
               follow: Iterable[str] = ()) -> dict[str, Any]:
    """The ACK, the STATUSTEXTs within ``settle_s`` of vehicle time, and which of the
    ``follow`` message types came."""
    link.run_for(settle_s)
    out: dict[str, Any] = {"ack": result, "text": link.texts(mark)}
    follow = list(follow)
    if follow:
        got = {m.get_type() for m in link.since(mark, follow)}
        out["follow"] = sorted(got)
    return out


def cmd_step(name: str, cmd: int, *params: float, frame: int | None = None, x: float = 0,
             y: float = 0, z: float = 0, follow: Iterable[str] = (), settle_s: float = 1.0,
             then: Callable[[ProbeLink, dict[str, Any]], None] | None = None) -> Step:
    """A command and its answer (:func:`ack_answer`); ``then`` may add to the answer."""

    def ask(link: ProbeLink) -> dict[str, Any]:
        result, mark = link.command(cmd, *params, frame=frame, x=x, y=y, z=z)
        out = ack_answer(link, result, mark, settle_s=settle_s, follow=follow)
        if then is not None:
            then(link, out)
        return out

    return Step(name, ask)


def streams(link: ProbeLink, vehicle_s: float = 20.0) -> dict[str, Any]:
    """The message types the link gets in ``vehicle_s`` and their rates (vehicle time)."""
    mark = link.mark()
    t0 = link.vt_s
    link.run_for(vehicle_s)
    span = max(link.vt_s - t0, 1e-3)
    counts = Counter(m.get_type() for m in link.since(mark)
                     if m.get_srcComponent() == 1)
    for reply in ("STATUSTEXT", "COMMAND_ACK", "PARAM_VALUE"):
        counts.pop(reply, None)
    return {k: rate_class(n / span) for k, n in sorted(counts.items())}


def rate_of(link: ProbeLink, kind: str, vehicle_s: float = 6.0) -> float | str:
    mark = link.mark()
    t0 = link.vt_s
    link.run_for(vehicle_s)
    n = len(link.since(mark, kind))
    return rate_class(n / max(link.vt_s - t0, 1e-3))


def param_answer(pv: Any | None, *, value: bool = False) -> dict[str, Any] | None:
    """A PARAM_VALUE: its type, whether the reply's index is −1, and (``value``) its value
    (only for parameters that are not the airframe's)."""
    if pv is None:
        return None
    out: dict[str, Any] = {"type": PARAM_TYPES.get(pv.param_type, str(pv.param_type)),
                           "index_none": pv.param_index == 65535}
    if value:
        out["value"] = pv.param_value
    return out


def mission_answer(m: Any | None) -> Any:
    if m is None:
        return None
    t = m.get_type()
    if t == "MISSION_ACK":
        return {"MISSION_ACK": MISSION_RESULTS.get(m.type, str(m.type))}
    if t == "MISSION_COUNT":
        return {"MISSION_COUNT": m.count}
    if t in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
        return {t: m.seq}
    if t in ("MISSION_ITEM", "MISSION_ITEM_INT"):
        return {t: {"seq": m.seq, "command": m.command, "frame": m.frame}}
    return {t: True}


# ============================================================================ ArduPlane

PLANE_MODES = {0: "MANUAL", 1: "CIRCLE", 2: "STABILIZE", 3: "TRAINING", 4: "ACRO",
               5: "FBWA", 6: "FBWB", 7: "CRUISE", 8: "AUTOTUNE", 10: "AUTO", 11: "RTL",
               12: "LOITER", 13: "TAKEOFF", 14: "AVOID_ADSB", 15: "GUIDED", 17: "QSTABILIZE",
               18: "QHOVER", 19: "QLOITER", 20: "QLAND", 21: "QRTL", 22: "QAUTOTUNE",
               23: "QACRO", 24: "THERMAL", 25: "LOITER_ALT_QLAND", 26: "AUTOLAND", 99: "99"}
TAKEOFF, LOITER, GUIDED, FBWB = 13, 12, 15, 6
# EKF_STATUS_REPORT flags of an EKF that flies: attitude, horizontal and vertical
# velocity, absolute horizontal and vertical position (common.xml ESTIMATOR_STATUS_FLAGS)
_EKF_READY = 1 | 2 | 4 | 16 | 32

# Parameters the probe reads (existence and type): the emulator's table and the ones the
# launch and the streams use.
PLANE_PARAMS = ("SYSID_THISMAV", "SYSID_MYGCS", "AIRSPEED_CRUISE", "AIRSPEED_MIN",
                "AIRSPEED_MAX", "WP_LOITER_RAD", "RTL_RADIUS", "RTL_ALTITUDE",
                "ROLL_LIMIT_DEG", "PTCH_LIM_MAX_DEG", "PTCH_LIM_MIN_DEG", "TRIM_THROTTLE",
                "STICK_MIXING", "FS_GCS_ENABL", "FS_LONG_ACTN", "FS_LONG_TIMEOUT",
                "ARMING_CHECK", "TKOFF_ALT", "TKOFF_DIST", "TKOFF_LVL_ALT",
                "TKOFF_LVL_PITCH", "TKOFF_THR_MAX", "SR0_RAW_SENS", "SR0_EXT_STAT",
                "SR0_RC_CHAN", "SR0_RAW_CTRL", "SR0_POSITION", "SR0_EXTRA1", "SR0_EXTRA2",
                "SR0_EXTRA3", "SR0_PARAMS", "SR0_ADSB", "SR1_POSITION", "ARSPD_FBW_MIN",
                "NO_SUCH_PARAM")


# Parameters whose values are the protocol's, not the airframe's: the link's stream rates,
# the failsafe, the GCS's id.
_VALUED_PARAMS = ("SR0_", "SR1_", "FS_", "SYSID_MYGCS", "STICK_MIXING")


@dataclass(frozen=True)
class PlaneOptions:
    """Where the plane probe flies: take-off altitude (m above home) and how far ahead
    (m, along its heading) the guided points lie."""

    takeoff_alt_m: float = 60.0
    guided_ahead_m: float = 400.0
    guided_radius_m: float = 150.0


def _ground(link: ProbeLink) -> dict[str, Any]:
    """On the ground before arming: fix, home, what the HEARTBEAT and
    EXTENDED_SYS_STATE say, and where home is against the vehicle."""
    gps = link.wait_type("GPS_RAW_INT", 120.0, lambda m: m.fix_type >= 3)
    ekf = link.wait_type("EKF_STATUS_REPORT", 120.0, lambda m: m.flags & _EKF_READY
                         == _EKF_READY)
    link.run_for(5.0)                  # the EKFs' own messages settle
    link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HOME_POSITION, 1e6)
    home = link.wait_type("HOME_POSITION", 120.0)
    pos = link.position()
    link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                 1e6)
    ess = link.wait_type("EXTENDED_SYS_STATE", 5.0)
    hb = link.wait_type("HEARTBEAT", 3.0, lambda m: m.get_srcComponent() == 1)
    link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HOME_POSITION, 0)
    link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 0)
    return {
        "fix": gps is not None,
        "ekf_ready": ekf is not None,
        "home": home is not None,
        "home_at_vehicle": (home is not None and pos is not None
                            and abs(home.altitude - pos.alt) < 5000),
        "relative_alt_small": pos is not None and abs(pos.relative_alt) < 5000,
        "heartbeat": None if hb is None else {
            "type": hb.type, "autopilot": hb.autopilot, "base_mode": hb.base_mode,
            "custom_mode": PLANE_MODES.get(hb.custom_mode, hb.custom_mode),
            "system_status": hb.system_status},
        "landed_state": None if ess is None else ess.landed_state,
    }


def _takeoff(opts: PlaneOptions) -> Callable[[ProbeLink], dict[str, Any]]:
    def ask(link: ProbeLink) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name, value in (("ARMING_CHECK", 0.0), ("TKOFF_ALT", opts.takeoff_alt_m)):
            out[f"set {name}"] = param_answer(link.set_param(name, value))
        out["mode TAKEOFF"] = link.set_mode(TAKEOFF)[0]
        result, mark = link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        out["arm"] = result
        hb = link.wait_type("HEARTBEAT", 5.0, lambda m: m.base_mode
                            & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        out["armed heartbeat"] = None if hb is None else {
            "base_mode": hb.base_mode, "system_status": hb.system_status}
        top = link.wait_type("GLOBAL_POSITION_INT", 240.0,
                             lambda m: m.relative_alt >= (opts.takeoff_alt_m - 5.0) * 1000)
        out["climbed"] = top is not None
        link.run_for(10.0)                 # what it does once there
        # "Takeoff level-off starting at" comes only if it nears TKOFF_ALT before it is
        # TKOFF_DIST away: the airframe's climb rate decides (mode_takeoff.cpp, takeoff.cpp)
        out["text"] = sorted({t for t in link.texts(mark) if "level-off" not in t})
        out["mode after"] = PLANE_MODES.get(link.mode() or -1)
        return out
    return ask


def _home_in_air(link: ProbeLink) -> dict[str, Any]:
    """Home against the vehicle once airborne (the ground below its start, or not)."""
    result, mark = link.command(mav.MAV_CMD_GET_HOME_POSITION)
    link.run_for(1.0)
    home = next(iter(link.since(mark, "HOME_POSITION")), None)
    pos = link.position()
    if home is None or pos is None:
        return {"ack": result, "home": None}
    below = (pos.alt - home.altitude) / 1000.0
    return {"ack": result, "home_below_vehicle": below > 20.0,
            "relative_alt_is_above_home": abs(pos.relative_alt / 1000.0 - below) < 2.0,
            "follow": sorted({m.get_type() for m in link.since(
                mark, ("HOME_POSITION", "GPS_GLOBAL_ORIGIN"))})}


def _modes(link: ProbeLink) -> dict[str, Any]:
    """DO_SET_MODE to every ArduPlane mode number (and 99), each followed by LOITER:
    the ACK, the STATUSTEXTs and the mode the HEARTBEAT then reports. TKOFF_ALT is
    lowered to 10 m for TAKEOFF, so that it is above it whatever the airframe climbed."""
    out = {}
    for number, name in PLANE_MODES.items():
        if number == LOITER:
            continue
        if number == TAKEOFF:
            link.set_param("TKOFF_ALT", 10, mav.MAV_PARAM_TYPE_INT16)
        result, mark = link.set_mode(number)
        link.run_for(0.5)
        hb = link.wait_type("HEARTBEAT", 2.0, lambda m: m.get_srcComponent() == 1)
        out[name] = {"ack": result, "text": link.texts(mark),
                     "now": None if hb is None else PLANE_MODES.get(hb.custom_mode,
                                                                    hb.custom_mode)}
        link.set_mode(LOITER)
        link.run_for(1.0)
    return out


def _set_mode_message(link: ProbeLink) -> dict[str, Any]:
    """SET_MODE (the message): no ACK, the mode changes."""
    mark = link.mark()
    link.mav.set_mode_send(link.sysid, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, FBWB)
    link.run_for(1.5)
    acks = link.since(mark, "COMMAND_ACK")
    now = link.mode()
    link.set_mode(LOITER)
    return {"acks": len(acks), "now": PLANE_MODES.get(now or -1)}


def _guided_point(link: ProbeLink, opts: PlaneOptions, ahead_m: float | None = None
                  ) -> tuple[int, int, float]:
    """(lat e7, lon e7, alt m AMSL) ``ahead_m`` along the current heading, at the current
    altitude."""
    pos = link.position()
    assert pos is not None
    hdg = math.radians(pos.hdg / 100.0)
    d = opts.guided_ahead_m if ahead_m is None else ahead_m
    dlat = d * math.cos(hdg) / 6_371_000.0
    dlon = d * math.sin(hdg) / (6_371_000.0 * math.cos(math.radians(pos.lat / 1e7)))
    return (round(pos.lat + math.degrees(dlat) * 1e7), round(pos.lon + math.degrees(dlon) * 1e7),
            pos.alt / 1000.0)


def _reposition(opts: PlaneOptions, *, radius: float, ccw: float = 0.0,
                flags: float = mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE,
                frame: int = mav.MAV_FRAME_GLOBAL, zero: bool = False, long: bool = False,
                watch_s: float = 1.0, follow: Iterable[str] = ()
                ) -> Callable[[ProbeLink], dict[str, Any]]:
    def ask(link: ProbeLink) -> dict[str, Any]:
        lat, lon, alt = (0, 0, 100.0) if zero else _guided_point(link, opts)
        if long:
            result, mark = link.command(mav.MAV_CMD_DO_REPOSITION, -1, flags, radius, ccw,
                                        lat / 1e7, lon / 1e7, alt)
        else:
            result, mark = link.command(mav.MAV_CMD_DO_REPOSITION, -1, flags, radius, ccw,
                                        frame=frame, x=lat, y=lon, z=alt)
        out = ack_answer(link, result, mark, settle_s=watch_s, follow=follow)
        out["now"] = PLANE_MODES.get(link.mode() or -1)
        return out
    return ask


def _guided_target(opts: PlaneOptions) -> Callable[[ProbeLink], dict[str, Any]]:
    """In GUIDED after a reposition: POSITION_TARGET_GLOBAL_INT (its rate and whether it
    is the point), NAV_CONTROLLER_OUTPUT, and MISSION_ITEM_REACHED on arrival."""
    def ask(link: ProbeLink) -> dict[str, Any]:
        lat, lon, alt = _guided_point(link, opts, ahead_m=opts.guided_ahead_m)
        result, mark = link.command(mav.MAV_CMD_DO_REPOSITION, -1,
                                    mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE,
                                    opts.guided_radius_m, 0, frame=mav.MAV_FRAME_GLOBAL,
                                    x=lat, y=lon, z=alt)
        t0 = link.vt_s
        reached = link.wait_type("MISSION_ITEM_REACHED", 90.0)
        span = max(link.vt_s - t0, 1e-3)
        targets = link.since(mark, "POSITION_TARGET_GLOBAL_INT")
        last = targets[-1] if targets else None
        return {
            "ack": result,
            "reached": None if reached is None else reached.seq,
            "position_target_rate": rate_class(len(targets) / span),
            "position_target_is_point": last is not None and abs(last.lat_int - lat) < 20
            and abs(last.lon_int - lon) < 20,
            "position_target_frame": None if last is None else last.coordinate_frame,
            "nav_controller_output": bool(link.since(mark, "NAV_CONTROLLER_OUTPUT")),
            "text": link.texts(mark),
        }
    return ask


def _request_messages(link: ProbeLink) -> dict[str, Any]:
    """REQUEST_MESSAGE for each id, with its stream off first: the ACK and whether it came."""
    ids = {"HEARTBEAT": 0, "SYS_STATUS": 1, "GPS_RAW_INT": 24, "ATTITUDE": 30,
           "GLOBAL_POSITION_INT": 33, "VFR_HUD": 74, "HOME_POSITION": 242,
           "AUTOPILOT_VERSION": 148, "WIND": 168, "BATTERY_STATUS": 147,
           "EKF_STATUS_REPORT": 193, "AHRS": 163, "EXTENDED_SYS_STATE": 245,
           "GPS_GLOBAL_ORIGIN": 49, "NAV_CONTROLLER_OUTPUT": 62, "MISSION_CURRENT": 42,
           "SYSTEM_TIME": 2, "POSITION_TARGET_GLOBAL_INT": 87, "PARAM_VALUE": 22,
           "ATTITUDE_QUATERNION": 31, "LOCAL_POSITION_NED": 32, "UNKNOWN_9999": 9999}
    out = {}
    for name, msg_id in ids.items():
        link.interval(msg_id, -1)
        link.run_for(1.5)
        result, mark = link.command(mav.MAV_CMD_REQUEST_MESSAGE, msg_id)
        link.run_for(1.0)
        got = [m for m in link.since(mark) if m.get_msgId() == msg_id]
        out[name] = {"ack": result, "came": len(got) > 0}
        link.interval(msg_id, 0)
    return out


def _intervals(link: ProbeLink) -> dict[str, Any]:
    """SET_MESSAGE_INTERVAL: off, 5 Hz, default, a bad interval, an unknown id;
    GET_MESSAGE_INTERVAL's reply."""
    out: dict[str, Any] = {}
    for name, msg_id in (("ATTITUDE", 30), ("WIND", 168), ("BATTERY_STATUS", 147),
                         ("EKF_STATUS_REPORT", 193), ("AHRS", 163),
                         ("POSITION_TARGET_GLOBAL_INT", 87), ("HOME_POSITION", 242),
                         ("EXTENDED_SYS_STATE", 245)):
        row: dict[str, Any] = {"off": link.interval(msg_id, -1)}
        link.run_for(1.0)
        row["off_rate"] = rate_of(link, name, 4.0)
        row["5hz"] = link.interval(msg_id, 200_000)
        row["5hz_rate"] = rate_of(link, name, 4.0)
        row["default"] = link.interval(msg_id, 0)
        out[name] = row
    out["negative"] = link.interval(30, -2)
    out["unknown id"] = link.interval(9999, 1e6)
    for name, msg_id in (("ATTITUDE", 30), ("UNKNOWN_9999", 9999)):
        result, mark = link.command(mav.MAV_CMD_GET_MESSAGE_INTERVAL, msg_id)
        link.run_for(0.5)
        rep = [m for m in link.since(mark, "MESSAGE_INTERVAL") if m.message_id == msg_id]
        out[f"get {name}"] = {"ack": result, "interval_us": rep[0].interval_us if rep else None}
    return out


def _params(link: ProbeLink) -> dict[str, Any]:
    """Each parameter by name (type only); by index 0; an unknown index."""
    out: dict[str, Any] = {name: param_answer(link.param(name, 2.0),
                                              value=name.startswith(_VALUED_PARAMS))
                           for name in PLANE_PARAMS}
    link.mav.param_request_read_send(link.sysid, 1, b"", 0)
    pv = link.wait_type("PARAM_VALUE", 2.0, lambda m: m.param_index == 0)
    out["index 0"] = pv is not None
    link.mav.param_request_read_send(link.sysid, 1, b"", 30000)
    out["index 30000"] = link.wait_type("PARAM_VALUE", 2.0) is not None
    return out


def _param_set(link: ProbeLink) -> dict[str, Any]:
    """PARAM_SET: a writable one, an unknown one, NaN, and SR0_EXTRA1 (ATTITUDE's group),
    which sets the link's stream rate."""
    out: dict[str, Any] = {}
    pv = link.param("WP_LOITER_RAD")
    if pv is not None:
        mark = link.mark()
        out["WP_LOITER_RAD"] = param_answer(link.set_param("WP_LOITER_RAD", pv.param_value,
                                                           pv.param_type))
        out["WP_LOITER_RAD text"] = link.texts(mark)
    out["unknown"] = param_answer(link.set_param("NO_SUCH_PARAM", 1.0))
    out["nan"] = param_answer(link.set_param("RTL_RADIUS", math.nan, mav.MAV_PARAM_TYPE_INT16))
    out["SR0_EXTRA1 4"] = param_answer(link.set_param("SR0_EXTRA1", 4.0,
                                                      mav.MAV_PARAM_TYPE_INT16))
    link.run_for(2.0)
    out["ATTITUDE rate at SR0_EXTRA1 4"] = rate_of(link, "ATTITUDE", 4.0)
    link.set_param("SR0_EXTRA1", 1.0, mav.MAV_PARAM_TYPE_INT16)
    link.run_for(2.0)
    out["ATTITUDE rate at SR0_EXTRA1 1"] = rate_of(link, "ATTITUDE", 4.0)
    return out


def _data_streams(link: ProbeLink) -> dict[str, Any]:
    """REQUEST_DATA_STREAM: POSITION at 4 Hz, then EXTRA1 off, then back to 1 Hz."""
    out: dict[str, Any] = {}
    link.mav.request_data_stream_send(link.sysid, 1, mav.MAV_DATA_STREAM_POSITION, 4, 1)
    link.run_for(2.0)
    out["POSITION 4: GLOBAL_POSITION_INT"] = rate_of(link, "GLOBAL_POSITION_INT", 4.0)
    link.mav.request_data_stream_send(link.sysid, 1, mav.MAV_DATA_STREAM_EXTRA1, 1, 0)
    link.run_for(2.0)
    out["EXTRA1 stop: ATTITUDE"] = rate_of(link, "ATTITUDE", 4.0)
    for group in (mav.MAV_DATA_STREAM_POSITION, mav.MAV_DATA_STREAM_EXTRA1):
        link.mav.request_data_stream_send(link.sysid, 1, group, 1, 1)
    link.run_for(2.0)
    out["back: ATTITUDE"] = rate_of(link, "ATTITUDE", 4.0)
    return out


def _missions(link: ProbeLink) -> dict[str, Any]:
    """The mission protocol with no mission stored."""
    out: dict[str, Any] = {}
    kinds = ("MISSION_ACK", "MISSION_COUNT", "MISSION_REQUEST", "MISSION_REQUEST_INT",
             "MISSION_ITEM", "MISSION_ITEM_INT")

    def reply(vehicle_s: float = 1.5) -> Any:
        mark = link.mark()
        link.run_for(vehicle_s)
        return [mission_answer(m) for m in link.since(mark, kinds)]

    def ask(send: Callable[[], None]) -> Any:
        """Every query here has an answer: asked again once if none came (a datagram
        lost on a loaded machine)."""
        send()
        got = reply()
        if not got:
            send()
            got = reply()
        return got

    link.run_for(1.0)
    tgt = (link.sysid, 1)
    out["request list"] = ask(lambda: link.mav.mission_request_list_send(
        *tgt, mav.MAV_MISSION_TYPE_MISSION))
    for kind in (mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_RALLY):
        out[f"request list type {kind}"] = ask(
            lambda kind=kind: link.mav.mission_request_list_send(*tgt, kind))
    out["request int 0"] = ask(lambda: link.mav.mission_request_int_send(
        *tgt, 0, mav.MAV_MISSION_TYPE_MISSION))
    out["request int 5"] = ask(lambda: link.mav.mission_request_int_send(
        *tgt, 5, mav.MAV_MISSION_TYPE_MISSION))
    out["clear all"] = ask(lambda: link.mav.mission_clear_all_send(
        *tgt, mav.MAV_MISSION_TYPE_MISSION))
    out["item, no upload"] = ask(lambda: link.mav.mission_item_int_send(
        *tgt, 0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 0, 0, 100))
    return out


def _mission_items(opts: PlaneOptions) -> Callable[[ProbeLink], dict[str, Any]]:
    """MISSION_ITEM_INT current = 2 (guided fly-to) outside and in GUIDED; current = 3
    (altitude); a bad frame."""
    def ask(link: ProbeLink) -> dict[str, Any]:
        out: dict[str, Any] = {}
        kinds = ("MISSION_ACK",)

        def item(current: int, frame: int = mav.MAV_FRAME_GLOBAL) -> Any:
            lat, lon, alt = _guided_point(link, opts)
            mark = link.mark()
            link.mav.mission_item_int_send(link.sysid, 1, 0, frame, mav.MAV_CMD_NAV_WAYPOINT,
                                           current, 1, 0, 0, 0, 0, lat, lon, alt)
            m = link.wait(lambda m: m.get_type() in kinds, 2.0)
            return {"reply": mission_answer(m), "text": link.texts(mark)}

        link.set_mode(LOITER)
        out["current 2, LOITER"] = item(2)
        out["current 3, LOITER"] = item(3)
        link.set_mode(GUIDED)
        out["current 2, GUIDED"] = item(2)
        out["current 2, frame 8"] = item(2, mav.MAV_FRAME_BODY_NED)
        out["now"] = PLANE_MODES.get(link.mode() or -1)
        return out
    return ask


def _position_targets(link: ProbeLink) -> dict[str, Any]:
    """SET_POSITION_TARGET_GLOBAL_INT and _LOCAL_NED in GUIDED: what each says back, and
    which type masks make the altitude the target's (POSITION_TARGET_GLOBAL_INT.alt)."""
    out: dict[str, Any] = {}
    pos = link.position()
    assert pos is not None
    link.set_mode(GUIDED)
    for frame in (mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_BODY_NED):
        mark = link.mark()
        link.mav.set_position_target_global_int_send(
            0, link.sysid, 1, frame, 0b110111111000, pos.lat, pos.lon, pos.alt / 1000.0,
            0, 0, 0, 0, 0, 0, 0, 0)
        link.run_for(1.0)
        out[f"global_int frame {frame}"] = link.texts(mark)
    for mask in (0, 0b110111111000, 0b110111111100):
        target = link.wait_type("POSITION_TARGET_GLOBAL_INT", 3.0)
        before = None if target is None else target.alt
        link.mav.set_position_target_global_int_send(
            0, link.sysid, 1, mav.MAV_FRAME_GLOBAL_INT, mask, pos.lat, pos.lon,
            (before or 0.0) + 30.0, 0, 0, 0, 0, 0, 0, 0, 0)
        link.run_for(1.5)
        after = link.wait_type("POSITION_TARGET_GLOBAL_INT", 3.0)
        out[f"global_int mask {mask:#x}: altitude used"] = (
            None if before is None or after is None else abs(after.alt - before - 30.0) < 1.0)
    mark = link.mark()
    link.mav.set_position_target_local_ned_send(0, link.sysid, 1, mav.MAV_FRAME_LOCAL_OFFSET_NED,
                                                0, 0, 0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0)
    link.run_for(1.0)
    out["local_ned offset -5"] = link.texts(mark)
    link.set_mode(LOITER)
    mark = link.mark()
    link.mav.set_position_target_local_ned_send(0, link.sysid, 1, mav.MAV_FRAME_LOCAL_OFFSET_NED,
                                                0, 0, 0, 5.0, 0, 0, 0, 0, 0, 0, 0, 0)
    link.run_for(1.0)
    out["local_ned outside GUIDED"] = link.texts(mark)
    return out


def _attitude_target(link: ProbeLink) -> dict[str, Any]:
    """SET_ATTITUDE_TARGET in GUIDED: a 20° right bank for 2 s, then 5 s of nothing (the
    3 s timeout): does it bank, and does it come back?"""
    link.set_mode(GUIDED)
    link.run_for(2.0)
    q = _quat(math.radians(20.0), 0.0, 0.0)
    mark = link.mark()
    end = link.vt_s + 3.0
    while link.vt_s < end:
        link.mav.set_attitude_target_send(0, link.sysid, 1, 0b00000100 | 0b01000000, q,
                                          0, 0, 0, 0)
        link.run_for(0.1)
    rolls = [m.roll for m in link.since(mark, "ATTITUDE")]
    mark2 = link.mark()
    link.run_for(8.0)
    later = [m.roll for m in link.since(mark2, "ATTITUDE")]
    return {"banked": bool(rolls) and max(rolls) > math.radians(12.0),
            "released": bool(later) and abs(later[-1] - math.radians(20.0)) > math.radians(4),
            "text": link.texts(mark)}


def _quat(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def _timesync(link: ProbeLink) -> dict[str, Any]:
    mark = link.mark()
    link.mav.timesync_send(0, 123456789)
    rep = link.wait_type("TIMESYNC", 2.0, lambda m: m.ts1 == 123456789 and m.tc1 != 0)
    link.mav.timesync_send(5, 987654321)
    link.run_for(1.0)
    echo = [m for m in link.since(mark, "TIMESYNC") if m.ts1 == 987654321]
    return {"reply": rep is not None, "reply to a reply": bool(echo)}


def _capabilities(link: ProbeLink) -> dict[str, Any]:
    result, mark = link.command(mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    link.run_for(1.0)
    av = next(iter(link.since(mark, "AUTOPILOT_VERSION")), None)
    bad, _ = link.command(mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0)
    caps = {n.removeprefix("MAV_PROTOCOL_CAPABILITY_") for n in dir(mav)
            if n.startswith("MAV_PROTOCOL_CAPABILITY_") and n != "MAV_PROTOCOL_CAPABILITY_ENUM_END"
            and av is not None and av.capabilities & getattr(mav, n)}
    protocol = {"MISSION_FLOAT", "PARAM_FLOAT", "MISSION_INT", "COMMAND_INT",
                "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_GLOBAL_INT", "MAVLINK2",
                "PARAM_ENCODE_C_CAST", "PARAM_ENCODE_BYTEWISE"}
    return {"ack": result, "p1 0": bad,
            "protocol capabilities": sorted(caps & protocol),
            "version_type": None if av is None else av.flight_sw_version & 0xFF}


def _gcs_failsafe(link: ProbeLink) -> dict[str, Any]:
    """FS_GCS_ENABL 1 and no GCS heartbeat for FS_LONG_TIMEOUT: the failsafe, then back."""
    link.set_mode(LOITER)
    link.set_param("FS_GCS_ENABL", 1, mav.MAV_PARAM_TYPE_INT8)
    link.run_for(2.0)
    mark = link.mark()
    link.heartbeats = False
    link.run_for(8.0)
    on = link.texts(mark)
    hb = link.wait_type("HEARTBEAT", 2.0, lambda m: m.get_srcComponent() == 1)
    link.heartbeats = True
    mark2 = link.mark()
    link.run_for(3.0)
    off = link.texts(mark2)
    link.set_param("FS_GCS_ENABL", 0, mav.MAV_PARAM_TYPE_INT8)
    link.set_mode(LOITER)
    return {"on": on, "mode": None if hb is None else PLANE_MODES.get(hb.custom_mode),
            "system_status": None if hb is None else hb.system_status, "off": off}


def arduplane_sequence(opts: PlaneOptions | None = None) -> list[Step]:
    """ArduPlane's probe: on the ground, take off, then every command, mode, stream and
    parameter of the emulator's table (src/rdv/uav_bridge/README.md), in the air."""
    o = opts or PlaneOptions()
    cmd, f_global = mav, mav.MAV_FRAME_GLOBAL
    return [
        Step("ground", _ground),
        Step("takeoff", _takeoff(o)),
        Step("streams, default", streams),
        Step("home in the air", _home_in_air),
        Step("modes", _modes),
        Step("SET_MODE message", _set_mode_message),
        cmd_step("DO_SET_MODE, custom flag clear", cmd.MAV_CMD_DO_SET_MODE, 0, GUIDED),
        cmd_step("NAV_TAKEOFF in flight", cmd.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 50),
        cmd_step("COMPONENT_ARM_DISARM arm, armed", cmd.MAV_CMD_COMPONENT_ARM_DISARM, 1),
        cmd_step("COMPONENT_ARM_DISARM disarm in flight", cmd.MAV_CMD_COMPONENT_ARM_DISARM, 0),
        cmd_step("COMPONENT_ARM_DISARM p1 2", cmd.MAV_CMD_COMPONENT_ARM_DISARM, 2),
        cmd_step("unknown command 31999", 31999),
        Step("DO_REPOSITION, not GUIDED, no flag", _reposition(o, radius=0, flags=0)),
        Step("DO_REPOSITION as COMMAND_LONG", _reposition(o, radius=0, long=True)),
        Step("DO_REPOSITION lat lon 0", _reposition(o, radius=0, zero=True)),
        Step("DO_REPOSITION frame BODY_NED", _reposition(o, radius=0,
                                                         frame=mav.MAV_FRAME_BODY_NED)),
        # Not 1e30: ArduPlane 4.6.2 converts the radius to an integer unchecked
        # (mode_guided.cpp: set_radius_and_direction), and SITL aborts on the FPE.
        Step("DO_REPOSITION radius 1e6", _reposition(o, radius=1e6)),
        Step("DO_REPOSITION radius -150 ccw", _reposition(o, radius=-150, ccw=1)),
        Step("DO_REPOSITION, guided target", _guided_target(o)),
        Step("streams, GUIDED", streams),
        cmd_step("GUIDED_CHANGE_SPEED type 1", cmd.MAV_CMD_GUIDED_CHANGE_SPEED, 1, 20, 0),
        cmd_step("GUIDED_CHANGE_SPEED 9999", cmd.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 9999, 0),
        cmd_step("GUIDED_CHANGE_ALTITUDE 0", cmd.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0,
                 frame=f_global, z=0),
        cmd_step("GUIDED_CHANGE_ALTITUDE frame BODY_NED", cmd.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                 0, 0, 0, frame=mav.MAV_FRAME_BODY_NED, z=600),
        cmd_step("GUIDED_CHANGE_HEADING 400", cmd.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 400, 1),
        cmd_step("GUIDED_CHANGE_HEADING type 5", cmd.MAV_CMD_GUIDED_CHANGE_HEADING, 5, 90, 1),
        cmd_step("GUIDED_CHANGE_HEADING 90", cmd.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 90, 1),
        cmd_step("DO_CHANGE_SPEED airspeed 9999", cmd.MAV_CMD_DO_CHANGE_SPEED, 0, 9999, -1),
        cmd_step("DO_CHANGE_SPEED airspeed -2", cmd.MAV_CMD_DO_CHANGE_SPEED, 0, -2, -1),
        cmd_step("DO_CHANGE_SPEED throttle 60", cmd.MAV_CMD_DO_CHANGE_SPEED, 0, -1, 60),
        cmd_step("DO_CHANGE_SPEED nothing", cmd.MAV_CMD_DO_CHANGE_SPEED, 0, -1, -1),
        cmd_step("DO_CHANGE_ALTITUDE", cmd.MAV_CMD_DO_CHANGE_ALTITUDE, 600, 0),
        Step("mission items", _mission_items(o)),
        Step("position targets", _position_targets),
        Step("attitude target", _attitude_target),
        cmd_step("NAV_LOITER_UNLIM", cmd.MAV_CMD_NAV_LOITER_UNLIM),
        cmd_step("GUIDED_CHANGE_SPEED not GUIDED", cmd.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 20, 0),
        cmd_step("GUIDED_CHANGE_ALTITUDE not GUIDED", cmd.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0,
                 0, 0, frame=f_global, z=600),
        cmd_step("GUIDED_CHANGE_HEADING not GUIDED", cmd.MAV_CMD_GUIDED_CHANGE_HEADING, 1,
                 90, 1),
        cmd_step("DO_CHANGE_SPEED not GUIDED", cmd.MAV_CMD_DO_CHANGE_SPEED, 0, 20, -1),
        cmd_step("MISSION_START p1 1", cmd.MAV_CMD_MISSION_START, 1, 0),
        cmd_step("MISSION_START, no mission", cmd.MAV_CMD_MISSION_START, 0, 0, settle_s=3.0,
                 then=lambda link, out: out.update(now=PLANE_MODES.get(link.mode() or -1))),
        cmd_step("NAV_RETURN_TO_LAUNCH", cmd.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                 then=lambda link, out: out.update(now=PLANE_MODES.get(link.mode() or -1))),
        Step("request messages", _request_messages),
        Step("message intervals", _intervals),
        Step("data streams", _data_streams),
        Step("capabilities", _capabilities),
        Step("timesync", _timesync),
        Step("parameters", _params),
        Step("parameter set", _param_set),
        Step("missions", _missions),
        Step("GCS failsafe", _gcs_failsafe),
        cmd_step("GET_HOME_POSITION", cmd.MAV_CMD_GET_HOME_POSITION,
                 follow=("HOME_POSITION", "GPS_GLOBAL_ORIGIN")),
        cmd_step("DO_SET_HOME current", cmd.MAV_CMD_DO_SET_HOME, 1,
                 follow=("HOME_POSITION",)),
        cmd_step("NAV_LOITER_UNLIM, end", cmd.MAV_CMD_NAV_LOITER_UNLIM),
    ]


# ============================================================================ the script


def probe_url(url: str, steps: list[Step], *, progress: bool = True,
              alive: Callable[[], bool] | None = None) -> dict[str, Any]:
    link = ProbeLink(url, alive=alive)
    try:
        link.connect()
        say = (lambda s: print(f"probe: {s}", file=sys.stderr, flush=True)) if progress \
            else None
        return Probe(steps, progress=say).run(link)
    finally:
        link.close()


def write_table(answers: dict[str, Any], path: Path, about: dict[str, Any]) -> None:
    doc = {"about": about, "answers": answers}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=False) + "\n")
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    """``probe.py --sitl DIR --out FILE``: start ArduPlane SITL from DIR (laid out as
    ../shared/sitl), probe it and write the table; ``--url URL``: probe a running vehicle
    and print the table (or compare it with ``--compare FILE``)."""
    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--sitl", type=Path, help="ArduPilot SITL directory (bin/, params/)")
    ap.add_argument("--url", help="probe a running vehicle at this pymavlink URL")
    ap.add_argument("--out", type=Path, help="write the table here")
    ap.add_argument("--compare", type=Path, help="compare with this recorded table")
    ap.add_argument("--speedup", type=float, default=5.0)
    args = ap.parse_args(argv)
    steps = arduplane_sequence()
    if args.sitl is not None:
        os.environ["RDV_ARDUPILOT_SITL"] = str(args.sitl.resolve())
        import tempfile

        import sitl_support  # reads RDV_ARDUPILOT_SITL when imported
        with tempfile.TemporaryDirectory() as d, \
                sitl_support.Sitl(Path(d), speedup=args.speedup) as s:
            answers = probe_url(s.url(0), steps, alive=lambda: s.proc.poll() is None)
        commit = (args.sitl / "COMMIT").read_text().split()[0] if (
            args.sitl / "COMMIT").is_file() else "?"
        about = {"vehicle": "ArduPlane 4.6.2 SITL", "commit": commit,
                 "made_by": "tests/integration/parity/probe.py --sitl"}
    elif args.url:
        answers = probe_url(args.url, steps)
        about = {"vehicle": args.url}
    else:
        ap.error("give --sitl DIR or --url URL")
    if args.out is not None:
        write_table(answers, args.out, about)
    if args.compare is not None:
        diff = compare(load(args.compare), answers)
        print("\n".join(diff) or "no differences")
        return 1 if diff else 0
    if args.out is None:
        print(json.dumps(answers, indent=1))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
