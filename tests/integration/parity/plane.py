"""ArduPlane's probe sequence (see :mod:`parity.probe`): on the ground, take off as
ArduPilot's autotest does, then every command, mode, stream and parameter of the
emulator's table (``src/rdv/uav_bridge/README.md``) and the differences issue 17 found,
in the air."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from parity.probe import (
    ProbeLink,
    Step,
    ack_answer,
    cmd_step,
    mav,
    mission_answer,
    param_answer,
    rate_class,
    rate_of,
    streams,
)

__all__ = ["PLANE_MODES", "PlaneOptions", "arduplane_sequence"]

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
    """SET_ATTITUDE_TARGET in GUIDED: a 20° left bank for 3 s (the guided loiter turns
    right: clockwise), then 8 s of nothing, past the 3 s timeout: does it bank, and is it
    released (away from −20° in the last 4 s)?"""
    link.set_mode(GUIDED)
    link.run_for(2.0)
    q = _quat(math.radians(-20.0), 0.0, 0.0)
    mark = link.mark()
    end = link.vt_s + 3.0
    while link.vt_s < end:
        link.mav.set_attitude_target_send(0, link.sysid, 1, 0b00000100 | 0b01000000, q,
                                          0, 0, 0, 0)
        link.run_for(0.1)
    rolls = [m.roll for m in link.since(mark, "ATTITUDE")]
    link.run_for(4.0)
    mark2 = link.mark()
    link.run_for(4.0)
    later = [m.roll for m in link.since(mark2, "ATTITUDE")]
    return {"banked": bool(rolls) and min(rolls) < math.radians(-12.0),
            "released": bool(later) and max(abs(r + math.radians(20.0)) for r in later)
            > math.radians(4.0),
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


