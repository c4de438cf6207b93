"""ArduPlane's modes: the mode change, each mode's entry, and the GCS failsafe.

Modes (``ArduPlane/mode.h: Mode::Number``; HEARTBEAT.custom_mode is the number), as the
4.6.2 SITL answers DO_SET_MODE (``tests/data/sitl/arduplane-4.6.2.json``, "modes"):

* flown as ArduPlane flies them: FBWB, CRUISE, LOITER, CIRCLE, RTL, AUTO (no mission:
  "Mission complete, changing mode to RTL"), GUIDED, TAKEOFF (:mod:`.flight`);
* accepted and flown with SITL's RC sticks (centred, throttle low): MANUAL, STABILIZE,
  TRAINING, ACRO, FBWA, AUTOTUNE (with "Started autotune", "Autotuning roll pitch yaw":
  ``control_modes.cpp: Plane::autotune_start``) glide wings level, engine at idle;
  AVOID_ADSB (``mode_avoidADSB.cpp: _enter`` enters guided: it loiters where it is) and
  LOITER_ALT_QLAND (a plane without Q_ENABLE loiters) loiter where they were entered;
* refused: the Q-modes with "Q_ENABLE 0" (``system.cpp: Plane::set_mode``: a VTOL mode
  without the quadplane), THERMAL with "Flight mode change failed" (its entry fails with
  soaring off: ``set_mode``), and a number this
  build lacks (AUTOLAND, 26, is not in 4.6.2) with "No such mode N"
  (``AP_Vehicle.cpp: notify_no_such_mode``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.protocol import (
    ARDUPLANE_MODES,
    MODE_AUTO,
    MODE_CIRCLE,
    MODE_CRUISE,
    MODE_FBWB,
    MODE_GUIDED,
    MODE_LOITER,
    MODE_RTL,
)
from rdv.uav_bridge.state import AircraftState

__all__ = ["GLIDE_MODES", "GUIDED_FAMILY", "MODE_AUTO", "MODE_CIRCLE", "MODE_CRUISE",
           "MODE_FBWB", "MODE_GUIDED", "MODE_LOITER", "MODE_MANUAL", "MODE_RTL",
           "MODE_TAKEOFF", "Guided", "ModesMixin", "Takeoff"]

M = mv
# ArduPlane/mode.h: Mode::Number, beyond the ones the agent uses (rdv.mavlink.protocol)
MODE_MANUAL, MODE_STABILIZE, MODE_TRAINING, MODE_ACRO, MODE_FBWA = 0, 2, 3, 4, 5
MODE_AUTOTUNE, MODE_TAKEOFF, MODE_AVOID_ADSB = 8, 13, 14
MODE_THERMAL, MODE_LOITER_ALT_QLAND = 24, 25
Q_MODES = frozenset({17, 18, 19, 20, 21, 22, 23})
GLIDE_MODES = frozenset({MODE_MANUAL, MODE_STABILIZE, MODE_TRAINING, MODE_ACRO, MODE_FBWA,
                         MODE_AUTOTUNE})
# GCS_Mavlink.cpp: base_mode: the modes that report MAV_MODE_FLAG_GUIDED_ENABLED
GUIDED_FAMILY = frozenset({MODE_AUTO, MODE_RTL, MODE_LOITER, MODE_THERMAL, MODE_AVOID_ADSB,
                           MODE_GUIDED, MODE_CIRCLE, MODE_TAKEOFF, 21, MODE_LOITER_ALT_QLAND})
LOITER_HERE_MODES = frozenset({MODE_LOITER, MODE_AVOID_ADSB, MODE_LOITER_ALT_QLAND})


@dataclass(slots=True)
class Guided:
    """ArduPlane's ``guided_state`` and ModeGuided's radius, reset on every mode entry."""

    radius_m: float = 0.0                      # ModeGuided::active_radius_m (0: WP_LOITER_RAD)
    forced_roll_rad: float = 0.0
    forced_pitch_rad: float = 0.0
    forced_throttle: float = 0.0               # 0..1
    roll_t: float = -math.inf
    pitch_t: float = -math.inf
    throttle_t: float = -math.inf
    speed_target_eas: float | None = None      # GUIDED_CHANGE_SPEED
    speed_accel_mps2: float = 0.0
    speed_eas: float | None = None             # the slewed airspeed target
    alt_target_m: float | None = None          # GUIDED_CHANGE_ALTITUDE (absolute)
    alt_rate_mps: float = 0.0
    alt_m: float | None = None                 # the slewed altitude target
    heading_rad: float | None = None           # GUIDED_CHANGE_HEADING
    heading_is_course: bool = False
    heading_accel_mps2: float = 0.0


@dataclass(slots=True)
class Takeoff:
    """TAKEOFF mode's state (``mode_takeoff.cpp``: takeoff_mode_setup, start_loc; the
    flight stage; ``takeoff.cpp: auto_takeoff_check``'s launch timer)."""

    setup: bool = False
    climbing: bool = False                     # FlightStage::TAKEOFF
    launch_t: float | None = None              # "Armed AUTO": the launch timer started
    triggered: bool = False                    # "Triggered AUTO": throttle up
    level_off: bool = False                    # "Takeoff level-off starting at"
    start: GeodeticPoint | None = None
    direction_rad: float = 0.0


class ModesMixin:
    """The mode change and each mode's entry (see the module docstring)."""

    def _on_set_mode(self, m: Any, now_s: float, state: AircraftState) -> None:
        """SET_MODE runs the same mode change, and its result is thrown away: no
        COMMAND_ACK (``GCS_Common.cpp: GCS_MAVLINK::handle_set_mode``)."""
        if self.for_us(m.target_system):
            self._mode_change(float(m.base_mode), float(m.custom_mode), now_s, state)

    def _cmd_set_mode(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``GCS_Common.cpp: handle_command_do_set_mode`` (param1 base mode, param2 custom)."""
        return self._mode_change(p[0], p[1], now_s, state)

    def _mode_change(self, base_mode: float, custom_mode: float, now_s: float,
                     state: AircraftState) -> int:
        """``GCS_Common.cpp: GCS_MAVLINK::_set_mode_common``: the custom flag must be set
        (else DENIED); an unknown number: FAILED + "No such mode N"; a mode whose entry
        fails: FAILED and its reason (see the module docstring)."""
        if not math.isfinite(base_mode) or not int(base_mode) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return M.MAV_RESULT_DENIED
        if not math.isfinite(custom_mode) or custom_mode != int(custom_mode):
            return M.MAV_RESULT_FAILED
        number = int(custom_mode)
        if number not in ARDUPLANE_MODES or number == 16:     # INITIALISING: not a choice
            self.statustext(M.MAV_SEVERITY_WARNING, f"No such mode {number}")
            return M.MAV_RESULT_FAILED
        if number in Q_MODES:
            self.statustext(M.MAV_SEVERITY_WARNING, "Q_ENABLE 0")
            return M.MAV_RESULT_FAILED
        if number == MODE_THERMAL:
            self.statustext(M.MAV_SEVERITY_WARNING, "Flight mode change failed")
            return M.MAV_RESULT_FAILED
        self.set_mode(number, now_s, state)
        return M.MAV_RESULT_ACCEPTED

    def set_mode(self, number: int, now_s: float, state: AircraftState) -> None:
        """``system.cpp: Plane::set_mode`` (the same mode: nothing) and ``mode.cpp:
        Mode::enter``: forced attitude, guided overrides and DO_CHANGE_SPEED cleared,
        then the new mode's entry."""
        if number == self.mode:
            return
        self.mode = number
        self._mode_entered_s = now_s
        self.guided = Guided()
        self.takeoff = Takeoff()
        self.new_airspeed_eas = None
        self._cruise_lock = None
        self._forced_was_fresh = False
        here = GeodeticPoint(state.lat_rad, state.lon_rad, state.alt_m)
        self.target_alt_m = state.alt_m
        self.prev_wp = here
        if number == MODE_GUIDED:              # mode_guided.cpp: ModeGuided::_enter
            self._set_guided_wp(here, False)
        elif number in LOITER_HERE_MODES:      # Plane::do_loiter_at_location
            self.next_wp, self.next_wp_ccw = here, self.param("WP_LOITER_RAD") < 0
        elif number == MODE_AUTO:              # no mission: complete → RTL
            self.statustext(M.MAV_SEVERITY_INFO, "Mission complete, changing mode to RTL")
            self.mode = MODE_RTL
            self._enter_rtl(state)
        elif number == MODE_RTL:
            self._enter_rtl(state)
        elif number == MODE_AUTOTUNE:          # control_modes.cpp: Plane::autotune_start
            self.statustext(M.MAV_SEVERITY_INFO, "Started autotune")
            self.statustext(M.MAV_SEVERITY_INFO, "Autotuning roll pitch yaw")
        # the HEARTBEAT is sent at once on a mode change (system.cpp: Plane::set_mode)
        self.reply(self.heartbeat())

    def _enter_rtl(self, state: AircraftState) -> None:
        """``commands_logic.cpp: Plane::do_RTL``: home at RTL_ALTITUDE above it."""
        home = self._home or GeodeticPoint(state.lat_rad, state.lon_rad, state.alt_m)
        rtl_alt = self.param("RTL_ALTITUDE")
        alt = state.alt_m if rtl_alt < 0 else home.alt_m + rtl_alt
        self.next_wp = GeodeticPoint(home.lat_rad, home.lon_rad, alt)
        self.next_wp_ccw = False
        self.target_alt_m = alt

    def _set_guided_wp(self, wp: GeodeticPoint, ccw: bool) -> None:
        """``commands.cpp: Plane::set_guided_WP``: the new next_WP_loc, flown directly;
        the loiter not yet reached (MISSION_ITEM_REACHED when it is)."""
        self.next_wp, self.next_wp_ccw = wp, ccw
        self.target_alt_m = wp.alt_m
        self.loiter_reached = False

    def _check_gcs_failsafe(self, now_s: float, state: AircraftState) -> None:
        """``system.cpp: Plane::check_long_failsafe``: once a GCS heartbeat was seen and
        none came for FS_LONG_TIMEOUT, with FS_GCS_ENABL 1/2 (any mode) or 3 (AUTO only):
        FS_LONG_ACTN 0 continues in GUIDED/AUTO and RTLs otherwise, 1 RTLs, then "GCS
        Failsafe On: MODE" names the mode it is now in (``events.cpp:
        Plane::failsafe_long_on_event``); a heartbeat again: "GCS Failsafe Off", the mode
        kept."""
        enabled = int(self.param("FS_GCS_ENABL"))
        if self._gcs_seen_s is None or enabled == 0:
            return
        silent = now_s - self._gcs_seen_s > self.param("FS_LONG_TIMEOUT")
        if silent and not self.failsafe and (enabled != 3 or self.mode == MODE_AUTO):
            self.failsafe = True
            self.counters.failsafe_entries += 1
            action = int(self.param("FS_LONG_ACTN"))
            if action == 1 or (action == 0 and self.mode not in (MODE_GUIDED, MODE_AUTO,
                                                                 MODE_RTL)):
                self.set_mode(MODE_RTL, now_s, state)
            self.statustext(M.MAV_SEVERITY_WARNING,
                            f"GCS Failsafe On: {ARDUPLANE_MODES[self.mode]}")
        elif not silent and self.failsafe:
            self.failsafe = False
            self.statustext(M.MAV_SEVERITY_INFO, "GCS Failsafe Off")
