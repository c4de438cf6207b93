"""ArduPlane flying: each mode's flight target for the inner loops.

* **FBWB / CRUISE** (``mode_fbwb.cpp``, ``mode_cruise.cpp: navigate``): centred sticks,
  wings level at the entry altitude and AIRSPEED_CRUISE; CRUISE locks the ground course
  0.5 s after entry and tracks that line.
* **LOITER / AVOID_ADSB / LOITER_ALT_QLAND / RTL / GUIDED**: a loiter about next_WP_loc
  (``navigation.cpp: Plane::update_loiter``); reaching it in GUIDED sends
  MISSION_ITEM_REACHED 0 ("starting a loiter in GUIDED means we just reached the target
  point").
* **CIRCLE**: a fixed bank of ROLL_LIMIT_DEG/3 (``mode_circle.cpp: update``).
* **TAKEOFF** (``mode_takeoff.cpp: ModeTakeoff::update``, ``takeoff.cpp:
  auto_takeoff_check``): armed on the ground, the launch timer starts ("Armed AUTO,
  xaccel = 0.0 m/s/s, waiting 0.2 sec", TKOFF_THR_DELAY 2) and, its delay over,
  "Triggered AUTO. GPS speed = 0.0": full throttle (TKOFF_THR_MAX, 0 = 100 %), wings
  level, 5° of pitch; past AIRSPEED_MIN·0.3 of ground speed "Takeoff to Am for Dm
  heading H deg": the loiter point TKOFF_DIST ahead and TKOFF_ALT up. It climbs at full
  throttle, its pitch flying the airspeed as TECS does in a take-off (at most
  TKOFF_LVL_PITCH; wings level below TKOFF_LVL_ALT), says "Takeoff level-off starting
  at Nm" 2 s before TKOFF_ALT (TKOFF_PLIM_SEC), and 2 m below it the take-off is over:
  it stays in TAKEOFF and loiters that point at WP_LOITER_RAD (``navigate``:
  update_loiter(0)). Entered in flight (flying > 10 s): "Above TKOFF alt - loitering"
  (it loiters where it is) or "Climbing to TKOFF alt then loitering".
* **MANUAL, STABILIZE, TRAINING, ACRO, FBWA, AUTOTUNE**: SITL's sticks, centred with
  the throttle low: wings level, the engine at idle, a glide.

The ground roll (a ground start) is the flight model's (:mod:`rdv.uav_bridge.launch`).
"""

from __future__ import annotations

import math
from typing import Any

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink.io import mavlink as mv
from rdv.uav_bridge.arduplane.modes import (
    GLIDE_MODES,
    MODE_AUTO,
    MODE_CIRCLE,
    MODE_CRUISE,
    MODE_FBWB,
    MODE_GUIDED,
    MODE_RTL,
    MODE_TAKEOFF,
    Takeoff,
)
from rdv.uav_bridge.inner_loops import altitude_hold_gamma, clamp, speed_limits_mps
from rdv.uav_bridge.navigation import (
    EARTH_RADIUS_M,
    course_hold_bank,
    flat_ne_m,
    heading_bank,
    line_bank,
    orbit_bank,
)
from rdv.uav_bridge.state import AircraftState, FlightTarget

__all__ = ["ATTITUDE_TIMEOUT_S", "FlightMixin"]

ATTITUDE_TIMEOUT_S = 3.0            # mode_guided.cpp: ModeGuided::update, 3000 ms
CRUISE_LOCK_DELAY_S = 0.5           # mode_cruise.cpp: ModeCruise::navigate
GPS_GND_CRS_MIN_SPD_MPS = 1.0       # config.h (ArduPlane): GPS_GND_CRS_MIN_SPD
DEFAULT_LOITER_RADIUS_M = 60        # config.h: LOITER_RADIUS_DEFAULT (|WP_LOITER_RAD| ≤ 1)
TKOFF_THR_DELAY_S = 0.2             # TKOFF_THR_DELAY default 2 (tenths of a second)
TKOFF_PLIM_SEC = 2.0                # TKOFF_PLIM_SEC default
TKOFF_GND_PITCH_RAD = math.radians(5.0)   # takeoff_calc_pitch before rotate speed
LOITER_REACHED_MARGIN = 1.1         # on the circle (AP_L1_Control: reached_loiter_target)


def offset_bearing(p: GeodeticPoint, bearing_rad: float, dist_m: float) -> GeodeticPoint:
    """``Location::offset_bearing`` on the flat earth of :mod:`rdv.uav_bridge.navigation`."""
    dn, de = dist_m * math.cos(bearing_rad), dist_m * math.sin(bearing_rad)
    return GeodeticPoint(p.lat_rad + dn / EARTH_RADIUS_M,
                         p.lon_rad + de / (EARTH_RADIUS_M * math.cos(p.lat_rad)), p.alt_m)


class FlightMixin:
    """Each mode's flight target (see the module docstring)."""

    def _airspeed_target_eas(self) -> float:
        """The guided slew (GUIDED_CHANGE_SPEED), else DO_CHANGE_SPEED's, else
        AIRSPEED_CRUISE (``navigation.cpp: Plane::calc_airspeed_errors``)."""
        g = self.guided
        if self.mode == MODE_GUIDED and g.speed_eas is not None:
            return g.speed_eas
        if self.new_airspeed_eas is not None and self.mode in (MODE_GUIDED, MODE_AUTO):
            return self.new_airspeed_eas
        return self.param("AIRSPEED_CRUISE")

    def _loiter(self) -> tuple[float, bool]:
        """(radius m, counter-clockwise) of the current loiter (``Plane::update_loiter``)."""
        wp_rad = self.param("WP_LOITER_RAD")
        default = abs(wp_rad) if abs(wp_rad) > 1 else DEFAULT_LOITER_RADIUS_M
        if self.mode == MODE_RTL:
            rtl = self.param("RTL_RADIUS")
            if rtl != 0:
                return abs(rtl), rtl < 0
            return default, self.next_wp_ccw or wp_rad < 0
        if self.mode == MODE_GUIDED and self.guided.radius_m > 1:
            return self.guided.radius_m, self.loiter_dir_ccw
        return default, self.next_wp_ccw or wp_rad < 0

    def _slew(self, now_s: float) -> None:
        dt = max(0.0, now_s - self._last_t)
        self._last_t = now_s
        g = self.guided
        if g.speed_target_eas is not None and g.speed_eas is not None:
            step = g.speed_accel_mps2 * dt
            g.speed_eas += clamp(g.speed_target_eas - g.speed_eas, -step, step)
        if g.alt_target_m is not None and g.alt_m is not None:
            step = g.alt_rate_mps * dt
            g.alt_m += clamp(g.alt_target_m - g.alt_m, -step, step)

    def control_target(self, now_s: float, state: AircraftState) -> FlightTarget:
        """The flight target for the next step (see the module docstring)."""
        self._check_gcs_failsafe(now_s, state)
        self._slew(now_s)
        if self.flying_since_s is None and not state.on_ground:
            self.flying_since_s = now_s
        lo, hi = speed_limits_mps(self.envelope, state.eas_to_tas)
        if not self.armed or self.mode in GLIDE_MODES:
            return self._glide(state, lo)
        if self.mode == MODE_TAKEOFF:
            return self._takeoff_target(now_s, state, lo, hi)
        tas = clamp(self._airspeed_target_eas() * state.eas_to_tas, lo, hi)
        if self.mode == MODE_GUIDED:
            return self._guided_target(now_s, state, tas)
        if self.mode == MODE_CIRCLE:
            roll = math.radians(self.param("ROLL_LIMIT_DEG")) / 3.0
        elif self.mode == MODE_CRUISE:
            roll = self._cruise_roll(now_s, state)
        elif self.mode == MODE_FBWB:
            roll = 0.0
        else:                                    # the loiters and RTL
            roll = self._orbit_roll(state)
        return self._target(roll, altitude_hold_gamma(self.target_alt_m, state), tas, state)

    def _target(self, roll: float, gamma: float, tas: float, state: AircraftState
                ) -> FlightTarget:
        """A target, noted for NAV_CONTROLLER_OUTPUT (nav roll, pitch, bearing to and
        distance from next_WP_loc, altitude error)."""
        wp = self.next_wp
        n, e = flat_ne_m(wp.lat_rad, wp.lon_rad, state.lat_rad, state.lon_rad)
        self.nav_out = (roll, gamma, math.atan2(e, n) % (2 * math.pi), math.hypot(n, e),
                        self.target_alt_m - state.alt_m)
        return FlightTarget(roll_rad=roll, gamma_rad=gamma, airspeed_mps=tas)

    def _glide(self, state: AircraftState, lo_tas: float) -> FlightTarget:
        """Engine at idle: wings level, trade height for the cruise airspeed (on the
        ground: stand still)."""
        err = state.airspeed_mps - max(self.param("AIRSPEED_CRUISE") * state.eas_to_tas, lo_tas)
        gamma = clamp(math.radians(-6.0) + 0.02 * err, self.envelope.gamma_min_rad, 0.0)
        return FlightTarget(roll_rad=0.0, gamma_rad=gamma, throttle=0.0)

    def _orbit_roll(self, state: AircraftState) -> float:
        radius, ccw = self._loiter()
        wp = self.next_wp
        n, e = flat_ne_m(state.lat_rad, state.lon_rad, wp.lat_rad, wp.lon_rad)
        if not self.loiter_reached and math.hypot(n, e) <= radius * LOITER_REACHED_MARGIN:
            self.loiter_reached = True
            if self.mode == MODE_GUIDED:         # navigation.cpp: Plane::update_loiter
                self.reply(self._mav.mission_item_reached_encode(0))
        return orbit_bank(n, e, radius, not ccw, state, self.nav)

    def _cruise_roll(self, now_s: float, state: AircraftState) -> float:
        if self._cruise_lock is None:
            forwards = abs(math.remainder(state.course_rad - state.yaw_rad, 2 * math.pi)) < \
                math.pi / 2
            if (now_s - self._mode_entered_s > CRUISE_LOCK_DELAY_S and forwards
                    and state.groundspeed_mps >= GPS_GND_CRS_MIN_SPD_MPS):
                self._cruise_lock = (state.lat_rad, state.lon_rad, state.course_rad)
            return 0.0
        lat0, lon0, course = self._cruise_lock
        n, e = flat_ne_m(state.lat_rad, state.lon_rad, lat0, lon0)
        return line_bank(n, e, course, state, self.nav)

    # ------------------------------------------------------------------ TAKEOFF

    def _takeoff_setup(self, now_s: float, state: AircraftState) -> None:
        """``ModeTakeoff::update``'s set-up (see the module docstring)."""
        t = self.takeoff
        alt, dist = self.param("TKOFF_ALT"), self.param("TKOFF_DIST")
        here = GeodeticPoint(state.lat_rad, state.lon_rad, state.alt_m)
        home_alt = self._home.alt_m if self._home is not None else state.alt_m
        rel = state.alt_m - home_alt
        flying = (self.flying_since_s is not None and now_s - self.flying_since_s > 10.0
                  and state.groundspeed_mps > 3.0)
        if flying:
            t.setup = True
            if rel >= alt:
                self.statustext(mv.MAV_SEVERITY_INFO, "Above TKOFF alt - loitering")
                self.next_wp, self.target_alt_m = here, state.alt_m
            else:
                self.statustext(mv.MAV_SEVERITY_INFO, "Climbing to TKOFF alt then loitering")
                t.start, t.climbing, t.direction_rad = here, True, state.course_rad
                wp = offset_bearing(here, state.course_rad, dist)
                self.next_wp = GeodeticPoint(wp.lat_rad, wp.lon_rad, state.alt_m + alt - rel)
            self.loiter_reached = True
            return
        if t.launch_t is None:                  # takeoff.cpp: auto_takeoff_check
            t.launch_t = now_s
            self.statustext(mv.MAV_SEVERITY_INFO, "Armed AUTO, xaccel = 0.0 m/s/s, "
                            f"waiting {TKOFF_THR_DELAY_S:.1f} sec")
        if not t.triggered and now_s - t.launch_t >= TKOFF_THR_DELAY_S:
            t.triggered = True
            self.statustext(mv.MAV_SEVERITY_INFO,
                            f"Triggered AUTO. GPS speed = {state.groundspeed_mps:.1f}")
        if t.triggered and state.groundspeed_mps > self.param("AIRSPEED_MIN") * 0.3:
            direction = state.course_rad % (2 * math.pi)
            t.setup, t.climbing, t.start, t.direction_rad = True, True, here, direction
            wp = offset_bearing(here, direction, dist)
            self.next_wp = GeodeticPoint(wp.lat_rad, wp.lon_rad, state.alt_m + alt)
            self.loiter_reached = True
            self.statustext(mv.MAV_SEVERITY_INFO, f"Takeoff to {alt:.0f}m for {dist:.1f}m "
                            f"heading {math.degrees(direction):.1f} deg")

    def _takeoff_target(self, now_s: float, state: AircraftState, lo: float, hi: float
                        ) -> FlightTarget:
        t = self.takeoff
        if not t.setup:
            self._takeoff_setup(now_s, state)
        throttle = (self.param("TKOFF_THR_MAX") or 100.0) / 100.0
        if not t.setup:                         # on the runway, before the set-up
            return FlightTarget(roll_rad=0.0, pitch_rad=TKOFF_GND_PITCH_RAD,
                                throttle=throttle if t.triggered else 0.0)
        if t.climbing and t.start is not None:
            return self._takeoff_climb(now_s, state, t, throttle)
        self.target_alt_m = self.next_wp.alt_m
        tas = clamp(self.param("AIRSPEED_CRUISE") * state.eas_to_tas, lo, hi)
        return self._target(self._orbit_roll(state),
                            altitude_hold_gamma(self.target_alt_m, state), tas, state)

    def _takeoff_climb(self, now_s: float, state: AircraftState, t: Takeoff,
                       throttle: float) -> FlightTarget:
        """FlightStage::TAKEOFF: full throttle at TKOFF_LVL_PITCH, wings level below
        TKOFF_LVL_ALT, then towards the loiter point; over 2 m below TKOFF_ALT or
        TKOFF_DIST away: NORMAL."""
        assert t.start is not None
        climbed = state.alt_m - t.start.alt_m
        remaining = self.next_wp.alt_m - state.alt_m
        n, e = flat_ne_m(state.lat_rad, state.lon_rad, t.start.lat_rad, t.start.lon_rad)
        if remaining <= 2.0 or math.hypot(n, e) >= self.param("TKOFF_DIST"):
            t.climbing = False
            return self._takeoff_target(now_s, state, 0.0, math.inf)
        climb = state.climb_rate_mps
        if not t.level_off and climbed >= 10.0 and climb > 0.1 and \
                remaining / climb <= TKOFF_PLIM_SEC:
            t.level_off = True
            self.statustext(mv.MAV_SEVERITY_INFO,
                            f"Takeoff level-off starting at {remaining:.0f}m")
        if climbed < self.param("TKOFF_LVL_ALT"):
            roll = 0.0
        else:
            wp = self.next_wp
            dn, de = flat_ne_m(wp.lat_rad, wp.lon_rad, state.lat_rad, state.lon_rad)
            roll = course_hold_bank(math.atan2(de, dn), state)
        # TECS in the take-off flies the airspeed with the pitch at full throttle: the
        # climb angle (at most TKOFF_LVL_PITCH, and the envelope's) grows from level at
        # the slowest airspeed to all of it at AIRSPEED_CRUISE; levelling off, the
        # altitude hold takes over.
        env = self.envelope
        margin = max(self.param("AIRSPEED_CRUISE") - env.min_eas_mps, 1.0)
        share = clamp((state.eas_mps - env.min_eas_mps) / margin, 0.0, 1.0)
        gamma = share * min(math.radians(self.param("TKOFF_LVL_PITCH")), env.gamma_max_rad)
        if t.level_off:
            gamma = min(gamma, altitude_hold_gamma(self.next_wp.alt_m, state))
        self.nav_out = (roll, gamma, t.direction_rad, 0.0, remaining)
        return FlightTarget(roll_rad=roll, gamma_rad=gamma, throttle=throttle)

    # ------------------------------------------------------------------ GUIDED

    def _guided_target(self, now_s: float, state: AircraftState, tas: float) -> FlightTarget:
        """``mode_guided.cpp: ModeGuided::update``: roll from SET_ATTITUDE_TARGET while
        fresh (< 3 s), else GUIDED_CHANGE_HEADING, else the loiter; pitch likewise, else
        the altitude (GUIDED_CHANGE_ALTITUDE's slew, else the waypoint's); throttle
        forced while fresh and TRIM_THROTTLE > 1, else the autothrottle."""
        g = self.guided
        fresh_roll = now_s - g.roll_t < ATTITUDE_TIMEOUT_S
        fresh_pitch = now_s - g.pitch_t < ATTITUDE_TIMEOUT_S
        fresh_thr = (now_s - g.throttle_t < ATTITUDE_TIMEOUT_S
                     and self.param("TRIM_THROTTLE") > 1)
        fresh = fresh_roll or fresh_pitch or fresh_thr
        if self._forced_was_fresh and not fresh:
            self.guided_timeouts += 1           # quietly back to the loiter: no STATUSTEXT
        self._forced_was_fresh = fresh
        loiter_roll = self._orbit_roll(state)
        if fresh_roll:
            roll = g.forced_roll_rad
        elif g.heading_rad is not None:
            roll = heading_bank(g.heading_rad, state, use_course=g.heading_is_course,
                                accel_limit_mps2=g.heading_accel_mps2,
                                gain_per_s=self.nav.course_gain_per_s)
        else:
            roll = loiter_roll
        alt = g.alt_m if g.alt_m is not None else self.target_alt_m
        target = self._target(roll, altitude_hold_gamma(alt, state), tas, state)
        if not (fresh_pitch or fresh_thr):
            return target
        vertical: dict[str, Any] = ({"pitch_rad": g.forced_pitch_rad} if fresh_pitch
                                    else {"gamma_rad": target.gamma_rad})
        speed: dict[str, Any] = ({"throttle": g.forced_throttle} if fresh_thr
                                 else {"airspeed_mps": tas})
        return FlightTarget(roll_rad=roll, **vertical, **speed)
