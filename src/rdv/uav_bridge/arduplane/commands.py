"""ArduPlane's commands (COMMAND_LONG / COMMAND_INT): arming, reposition, speed, altitude,
heading, home, take-off (``GCS_Mavlink.cpp: handle_command_int_packet`` and the
handlers it calls; what the 4.6.2 SITL answers is in ``tests/data/sitl/arduplane-4.6.2.json``)."""

from __future__ import annotations

import math
from typing import Any

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.protocol import FORCE_DISARM_MAGIC
from rdv.uav_bridge.arduplane.modes import MODE_AUTO, MODE_GUIDED, MODE_LOITER, MODE_RTL
from rdv.uav_bridge.gcs_common import RELATIVE_FRAMES

__all__ = ["CommandsMixin"]


class CommandsMixin:
    """ArduPlane's commands (see the module docstring)."""

    def plane_commands(self) -> dict[int, Any]:
        return {
            mv.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            mv.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            mv.MAV_CMD_DO_CHANGE_SPEED: self._cmd_do_change_speed,
            mv.MAV_CMD_DO_REPOSITION: self._cmd_do_reposition,
            mv.MAV_CMD_GUIDED_CHANGE_SPEED: self._cmd_guided_change_speed,
            mv.MAV_CMD_GUIDED_CHANGE_ALTITUDE: self._cmd_guided_change_altitude,
            mv.MAV_CMD_GUIDED_CHANGE_HEADING: self._cmd_guided_change_heading,
            mv.MAV_CMD_NAV_LOITER_UNLIM: self._cmd_nav_loiter_unlim,
            mv.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._cmd_nav_return_to_launch,
            mv.MAV_CMD_NAV_TAKEOFF: self._cmd_nav_takeoff,
            mv.MAV_CMD_MISSION_START: self._cmd_mission_start,
            mv.MAV_CMD_DO_SET_HOME: self._cmd_do_set_home,
        }

    def _cmd_arm_disarm(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``GCS_Common.cpp: handle_command_component_arm_disarm``, ``AP_Arming_Plane.cpp``:
        param1 1 arms ("Throttle armed"; with ARMING_CHECK 0 also "Warning: Arming Checks
        Disabled"; on the ground home is reset to here); 0 disarms, refused (FAILED) while
        flying unless param2 = 21196; anything else UNSUPPORTED."""
        if p[0] == 1.0:
            if not self.armed:
                self.armed = True
                if self.param("ARMING_CHECK") == 0:
                    self.statustext(mv.MAV_SEVERITY_WARNING, "Warning: Arming Checks Disabled")
                if not self.is_flying(state):
                    self._home = GeodeticPoint(state.lat_rad, state.lon_rad, state.alt_m)
                    self.announce_home(now_s)
                self.statustext(mv.MAV_SEVERITY_INFO, "Throttle armed")
            return mv.MAV_RESULT_ACCEPTED
        if p[0] == 0.0:
            if not self.armed:
                return mv.MAV_RESULT_ACCEPTED
            if self.is_flying(state) and int(p[1]) != FORCE_DISARM_MAGIC:
                return mv.MAV_RESULT_FAILED          # is_flying(): no GCS disarm
            self.armed = False
            self.statustext(mv.MAV_SEVERITY_INFO, "Throttle disarmed")
            return mv.MAV_RESULT_ACCEPTED
        return mv.MAV_RESULT_UNSUPPORTED

    def _cmd_nav_loiter_unlim(self, p, x, y, z, frame, m, now_s, state) -> int:
        """LOITER, always ACCEPTED at this commit (``GCS_Mavlink.cpp:
        handle_command_int_packet``)."""
        self.set_mode(MODE_LOITER, now_s, state)
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_nav_return_to_launch(self, p, x, y, z, frame, m, now_s, state) -> int:
        self.set_mode(MODE_RTL, now_s, state)
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_nav_takeoff(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``GCS_Mavlink.cpp: handle_command_MAV_CMD_NAV_TAKEOFF`` (built with
        quadplane support, as SITL is): a COMMAND_LONG becomes LOCAL_OFFSET_NED; another
        frame is DENIED; without a quadplane (Q_ENABLE 0) FAILED."""
        if m.get_type() == "COMMAND_INT" and frame != mv.MAV_FRAME_LOCAL_OFFSET_NED:
            return mv.MAV_RESULT_DENIED
        return mv.MAV_RESULT_FAILED

    def _cmd_mission_start(self, p, x, y, z, frame, m, now_s, state) -> int:
        """AUTO (here: straight to RTL, no mission); param1 or param2 ≠ 0: DENIED."""
        if p[0] != 0.0 or p[1] != 0.0:
            return mv.MAV_RESULT_DENIED
        self.set_mode(MODE_AUTO, now_s, state)
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_do_reposition(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``GCS_Mavlink.cpp: handle_command_int_do_reposition`` (COMMAND_INT only):
        a bad location is DENIED; param4 NaN or 0 means clockwise, any other value
        counter-clockwise (the sign of param3 is **not** used); with
        MAV_DO_REPOSITION_FLAGS_CHANGE_MODE in param2, or already in GUIDED: GUIDED, the
        heading override cleared, the point loaded, and a radius param3 > 0 (NaN or ≤ 0
        keeps the current one); ACCEPTED. Otherwise FAILED. param1 (ground speed) is
        never read (counted when set)."""
        loc = self.location(x, y, z, frame, integer=True)
        if loc is None:
            return mv.MAV_RESULT_DENIED
        ccw = not (math.isnan(p[3]) or p[3] == 0.0)
        change_mode = math.isfinite(p[1]) and int(p[1]) & mv.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if not (change_mode or self.mode == MODE_GUIDED):
            return mv.MAV_RESULT_FAILED
        if math.isfinite(p[0]) and p[0] not in (0.0, -1.0):
            self.ignore("DO_REPOSITION.param1")
        self.set_mode(MODE_GUIDED, now_s, state)
        self.guided.heading_rad = None
        self._set_guided_wp(loc, ccw)
        if not math.isnan(p[2]) and p[2] > 0.0:   # ModeGuided::set_radius_and_direction
            self.guided.radius_m = min(abs(p[2]), 65535.0)
            self.loiter_dir_ccw = ccw
        return mv.MAV_RESULT_ACCEPTED

    def _airspeed_bounds(self) -> tuple[float, float]:
        return self.param("AIRSPEED_MIN"), self.param("AIRSPEED_MAX")

    def _cmd_do_change_speed(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``GCS_Mavlink.cpp: handle_command_DO_CHANGE_SPEED`` → ``commands_logic.cpp:
        Plane::do_change_speed``: FAILED unless GUIDED or AUTO; airspeed (type 0): −2 the
        default, within AIRSPEED_MIN..MAX the new target ("Set airspeed %u m/s");
        ground speed (type 1): sets MIN_GROUNDSPEED (ACCEPTED; the bridge does not model a
        minimum ground speed: counted); otherwise param3 0 < % ≤ 100 sets TRIM_THROTTLE;
        else FAILED."""
        if self.mode not in (MODE_GUIDED, MODE_AUTO):
            return mv.MAV_RESULT_FAILED
        kind, speed, throttle = p[0], p[1], p[2]
        lo, hi = self._airspeed_bounds()
        if kind == mv.SPEED_TYPE_AIRSPEED:
            if speed == -2.0:
                self.new_airspeed_eas = None
                return mv.MAV_RESULT_ACCEPTED
            if lo <= speed <= hi:
                self.new_airspeed_eas = speed
                self.statustext(mv.MAV_SEVERITY_INFO, f"Set airspeed {int(speed)} m/s")
                return mv.MAV_RESULT_ACCEPTED
        elif kind == mv.SPEED_TYPE_GROUNDSPEED and math.isfinite(speed):
            self.statustext(mv.MAV_SEVERITY_INFO, f"Set groundspeed {int(speed)}")
            self.ignore("DO_CHANGE_SPEED.groundspeed")
            return mv.MAV_RESULT_ACCEPTED
        if 0.0 < throttle <= 100.0:
            self.statustext(mv.MAV_SEVERITY_INFO, f"Set throttle {int(throttle)}")
            self.params[self._param_by_name["TRIM_THROTTLE"]].value = float(int(throttle))
            return mv.MAV_RESULT_ACCEPTED
        return mv.MAV_RESULT_FAILED

    def _cmd_guided_change_speed(self, p, x, y, z, frame, m, now_s, state) -> int:
        """4.6.2 ``GCS_Mavlink.cpp: handle_command_int_guided_slew_commands``: FAILED
        unless GUIDED; speed type ≠ airspeed, or an airspeed outside AIRSPEED_MIN..MAX:
        DENIED (4.7-dev: FAILED for the range); param3 the acceleration (0: at once)."""
        if self.mode != MODE_GUIDED:
            return mv.MAV_RESULT_FAILED
        if not math.isfinite(p[0]) or int(p[0]) != mv.SPEED_TYPE_AIRSPEED:
            return mv.MAV_RESULT_DENIED
        lo, hi = self._airspeed_bounds()
        if not lo <= p[1] <= hi:
            return mv.MAV_RESULT_DENIED
        g = self.guided
        if g.speed_eas is None:
            g.speed_eas = self._airspeed_target_eas()
        g.speed_target_eas = p[1]
        g.speed_accel_mps2 = 1000.0 if p[2] == 0.0 or not math.isfinite(p[2]) else abs(p[2])
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_guided_change_altitude(self, p, x, y, z, frame, m, now_s, state) -> int:
        """4.6.2: FAILED unless GUIDED; z = 0 or −1: DENIED; frame global / relative /
        terrain else DENIED; param3 the climb rate (0: at once). While it holds,
        reposition and position-target altitudes are not flown (mode_guided.cpp:
        ModeGuided::update_target_altitude)."""
        if self.mode != MODE_GUIDED:
            return mv.MAV_RESULT_FAILED
        if z in (-1.0, 0.0) or not math.isfinite(z):
            return mv.MAV_RESULT_DENIED
        alt = self.alt_from_frame(frame, z)
        if alt is None:
            return mv.MAV_RESULT_DENIED
        g = self.guided
        if g.alt_m is None:
            g.alt_m = state.alt_m
        g.alt_target_m = alt
        g.alt_rate_mps = 1000.0 if p[2] == 0.0 or not math.isfinite(p[2]) else abs(p[2])
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_guided_change_heading(self, p, x, y, z, frame, m, now_s, state) -> int:
        """4.6.2: FAILED unless GUIDED; heading (param2) outside [0, 360): DENIED; param1
        0 course over ground, 1 heading, else DENIED (4.7-dev: 2 cancels); param3 the
        lateral acceleration limit (≥ 0.05 m/s²)."""
        if self.mode != MODE_GUIDED:
            return mv.MAV_RESULT_FAILED
        if not (math.isfinite(p[1]) and 0.0 <= p[1] < 360.0) or not math.isfinite(p[0]):
            return mv.MAV_RESULT_DENIED
        if int(p[0]) not in (mv.HEADING_TYPE_COURSE_OVER_GROUND, mv.HEADING_TYPE_HEADING):
            return mv.MAV_RESULT_DENIED
        g = self.guided
        g.heading_rad = math.radians(((p[1] + 180.0) % 360.0) - 180.0)
        g.heading_is_course = int(p[0]) == mv.HEADING_TYPE_COURSE_OVER_GROUND
        g.heading_accel_mps2 = max(p[2] if math.isfinite(p[2]) else 0.0, 0.05)
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_do_set_home(self, p, x, y, z, frame, m, now_s, state) -> int:
        """param1 = 1: here; else the given location (a bad one DENIED). In RTL the mode
        is re-entered for the new home (``GCS_Mavlink.cpp:
        handle_command_int_do_set_home``)."""
        if p[0] == 1.0:
            self._home = GeodeticPoint(state.lat_rad, state.lon_rad, state.alt_m)
        else:
            loc = self.location(x, y, z, mv.MAV_FRAME_GLOBAL if frame in RELATIVE_FRAMES
                                 and self._home is None else frame,
                                 integer=m.get_type() == "COMMAND_INT")
            if loc is None:
                return mv.MAV_RESULT_DENIED
            self._home = loc
        self.announce_home(now_s)
        if self.mode == MODE_RTL:
            self._enter_rtl(state)
        return mv.MAV_RESULT_ACCEPTED

