"""ArduPlane's set-point messages: SET_ATTITUDE_TARGET, SET_POSITION_TARGET_GLOBAL_INT and
SET_POSITION_TARGET_LOCAL_NED (``GCS_Mavlink.cpp``: their handlers), GUIDED only."""

from __future__ import annotations

import math
from typing import Any

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink import wire
from rdv.mavlink.io import mavlink as mv
from rdv.uav_bridge.arduplane.modes import MODE_GUIDED, MODE_LOITER, MODE_RTL
from rdv.uav_bridge.inner_loops import clamp
from rdv.uav_bridge.state import AircraftState

__all__ = ["SetpointsMixin"]

# SET_POSITION_TARGET_* type_mask bits (common.xml POSITION_TARGET_TYPEMASK)
_PT_X, _PT_Y, _PT_Z = 1, 2, 4
_PT_VEL = 8 | 16 | 32
_PT_ACC = 64 | 128 | 256
_PT_YAW, _PT_YAW_RATE = 1024, 2048


class SetpointsMixin:
    """The set-point handlers (see the module docstring)."""

    # ------------------------------------------------------------------ attitude target

    def _on_set_attitude_target(self, m: Any, now_s: float, state: AircraftState) -> None:
        """``GCS_Mavlink.cpp: handle_set_attitude_target``: GUIDED only; with the
        type_mask inverted, roll is taken from q if the attitude bit or the roll-rate bit
        says "use" (likewise pitch, yaw); thrust (×100 %) unless THROTTLE_IGNORE. Body
        rates are never flown as rates. The yaw, which ArduPlane feeds to the rudder, is
        not used here (counted)."""
        if not self.for_us(m.target_system, m.target_component):
            return
        if self.mode != MODE_GUIDED:
            self.ignore("SET_ATTITUDE_TARGET")
            return
        use = (m.type_mask ^ 0xFF) & 0xFF
        take_roll = bool(use & 0b10000001)
        take_pitch = bool(use & 0b10000010)
        take_yaw = bool(use & 0b10000100)
        g = self.guided
        if take_roll or take_pitch or take_yaw:
            try:
                roll, pitch, _yaw = wire.euler_from_quaternion(*m.q)
            except ValueError:
                self.ignore("SET_ATTITUDE_TARGET.q")
                take_roll = take_pitch = take_yaw = False
            else:
                if take_roll:
                    g.forced_roll_rad, g.roll_t = roll, now_s
                if take_pitch:
                    g.forced_pitch_rad, g.pitch_t = pitch, now_s
                if take_yaw:
                    self.ignore("SET_ATTITUDE_TARGET.yaw")
        rates = (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)
        if any(use & bit and r != 0.0 for bit, r in zip((1, 2, 4), rates, strict=True)):
            self.ignore("SET_ATTITUDE_TARGET.body_rates")
        if use & 0b01000000:
            if math.isfinite(m.thrust):
                g.forced_throttle, g.throttle_t = clamp(m.thrust, 0.0, 1.0), now_s
            else:
                self.ignore("SET_ATTITUDE_TARGET.thrust")

    # ------------------------------------------------------------------ position targets

    def _change_alt_request(self, alt_abs_m: float) -> None:
        """``GCS_Mavlink.cpp: handle_change_alt_request``: next_WP_loc's altitude, in
        any mode (it shows where the mode navigates to next_WP_loc)."""
        self.next_wp = GeodeticPoint(self.next_wp.lat_rad, self.next_wp.lon_rad, alt_abs_m)
        if self.mode in (MODE_GUIDED, MODE_LOITER, MODE_RTL):
            self.target_alt_m = alt_abs_m

    def _on_set_position_target_global_int(self, m: Any, now_s: float, state: AircraftState
                                           ) -> None:
        """4.6.2 ``GCS_Mavlink.cpp: handle_set_position_target_global_int``: GUIDED only; a
        frame other than global / relative / terrain gets "Unknown mavlink coordinate
        frame N" and "Invalid coord frame in SET_POSTION_TARGET_GLOBAL_INT" (4.6.2's
        spelling) and the message is dropped; only the altitude is used, and only when
        ``type_mask & 0b1111111111111011`` (4.6.2's test: any bit but Z_IGNORE set; master
        tests Z_IGNORE itself). Position, velocity, acceleration, yaw and yaw rate are
        ignored (each counted when not masked out)."""
        if not self.for_us(m.target_system, m.target_component):
            return
        if self.mode != MODE_GUIDED:
            self.ignore("SET_POSITION_TARGET_GLOBAL_INT")
            return
        alt = self.alt_from_frame(m.coordinate_frame, m.alt)
        if alt is None:
            self.statustext(mv.MAV_SEVERITY_WARNING,
                            "Invalid coord frame in SET_POSTION_TARGET_GLOBAL_INT")
            self.ignore("SET_POSITION_TARGET_GLOBAL_INT.frame")
            return
        mask = m.type_mask
        if mask & ~_PT_Z & 0xFFFF:
            if math.isfinite(alt):
                self._change_alt_request(alt)
            else:
                self.ignore("SET_POSITION_TARGET_GLOBAL_INT.alt")
        self._ignore_unmasked("SET_POSITION_TARGET_GLOBAL_INT", mask, xy=(m.lat_int, m.lon_int),
                              v=(m.vx, m.vy, m.vz), a=(m.afx, m.afy, m.afz), yaw=m.yaw,
                              yaw_rate=m.yaw_rate)

    def _ignore_unmasked(self, name: str, mask: int, *, xy: tuple[float, float],
                         v: tuple[float, float, float], a: tuple[float, float, float],
                         yaw: float, yaw_rate: float) -> None:
        if (mask & (_PT_X | _PT_Y)) != (_PT_X | _PT_Y) and any(xy):
            self.ignore(f"{name}.position")
        if (mask & _PT_VEL) != _PT_VEL and any(v):
            self.ignore(f"{name}.velocity")
        if (mask & _PT_ACC) != _PT_ACC and any(a):
            self.ignore(f"{name}.acceleration")
        if not mask & _PT_YAW and yaw:
            self.ignore(f"{name}.yaw")
        if not mask & _PT_YAW_RATE and yaw_rate:
            self.ignore(f"{name}.yaw_rate")

    def _on_set_position_target_local_ned(self, m: Any, now_s: float, state: AircraftState
                                          ) -> None:
        """``GCS_Mavlink.cpp: handle_set_position_target_local_ned``: GUIDED and
        MAV_FRAME_LOCAL_OFFSET_NED only (else silently dropped); ``type_mask`` is not
        read at all; next_WP_loc.alt += −z (a relative climb per message, which
        accumulates) with STATUSTEXT "Change alt to %.1f" (above home). x, y, velocity,
        acceleration, yaw and yaw rate are never used (each counted when non-zero)."""
        if not self.for_us(m.target_system, m.target_component):
            return
        name = "SET_POSITION_TARGET_LOCAL_NED"
        if self.mode != MODE_GUIDED:
            self.ignore(name)
            return
        if m.coordinate_frame != mv.MAV_FRAME_LOCAL_OFFSET_NED:
            self.ignore(f"{name}.frame")
            return
        if math.isfinite(m.z):
            self._change_alt_request(self.next_wp.alt_m - m.z)
            home_alt = self._home.alt_m if self._home is not None else 0.0
            self.statustext(mv.MAV_SEVERITY_INFO,
                            f"Change alt to {self.next_wp.alt_m - home_alt:.1f}")
        if m.type_mask:
            self.ignore(f"{name}.type_mask")
        self._ignore_unmasked(name, 0, xy=(m.x, m.y), v=(m.vx, m.vy, m.vz),
                              a=(m.afx, m.afy, m.afz), yaw=m.yaw, yaw_rate=m.yaw_rate)

