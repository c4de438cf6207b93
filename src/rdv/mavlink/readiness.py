"""When a companion may use its vehicle's position, and when the vehicle is flying.

Both are read from what ArduPlane reports, never assumed; the sources cited are ArduPilot
4.6.2's (1ebd4d996e), and the behaviour was checked on ArduPlane 4.6.2 SITL
(``../shared/sitl``).

**No fix, no position** (:func:`position_waits`). Before its EKF has a position,
ArduPlane sends GLOBAL_POSITION_INT at lat 0, lon 0 (a companion that took it flew
towards the Gulf of Guinea: every DO_REPOSITION DENIED). A position is used only with

* a 3D fix: GPS_RAW_INT ``fix_type`` ≥ GPS_FIX_TYPE_3D_FIX (SITL: 0 for ~10 s of boot,
  then 6, RTK fixed);
* the EKF's position: EKF_STATUS_REPORT with attitude, horizontal velocity and absolute
  horizontal and vertical position, and neither ``EKF_CONST_POS_MODE`` nor
  ``EKF_UNINITIALIZED`` (SITL: 0x400, 0x0, 0xa7 with the constant-position mode, then
  0x33f about 20 s after boot). A vehicle that refuses to send EKF_STATUS_REPORT is
  judged without it (``ekf_reported=False``);
* the EKF origin: GPS_GLOBAL_ORIGIN, or HOME_POSITION (SITL: home at ~10 s, the origin
  at ~21 s);
* and a GLOBAL_POSITION_INT that is not 0/0.

**Flying** (:class:`AirborneWatch`). ArduPlane's own "flying" is ``Plane::is_flying()``
(``ArduPlane/is_flying.cpp: update_is_flying_5Hz``), which HEARTBEAT ``system_status``
(ACTIVE, ``ArduPlane/GCS_Mavlink.cpp: vehicle_system_status``) and EXTENDED_SYS_STATE
``landed_state`` (IN_AIR, else ON_GROUND, ``ArduPlane/GCS_Mavlink.cpp: landed_state``;
master adds TAKEOFF and LANDING) report. But armed, it "assumes flying and needs
overwhelming evidence that it is not" (``is_flying.cpp``): on SITL both said flying
0.3 s after arming on the runway in TAKEOFF mode, at 0 m and 0 m/s. So a vehicle counts
as airborne only when, all together and held for ``hold_s`` of the vehicle's time,

* it is armed and not in a failsafe;
* ArduPlane says it flies: landed_state IN_AIR (where EXTENDED_SYS_STATE is reported;
  TAKEOFF and LANDING, from a later ArduPlane, are not taken over), else system_status
  ACTIVE;
* it moves as a flying aircraft does, by ``is_flying.cpp``'s own evidence made stricter:
  VFR_HUD airspeed ≥ AIRSPEED_MIN (its default, 9 m/s, until the parameter is read;
  is_flying takes 0.75·AIRSPEED_MIN) and ground speed ≥ 5 m/s (is_flying takes 1.5 m/s,
  GPS_IS_FLYING_SPEED_CMS, which a taxiing plane exceeds);
* and, in mode TAKEOFF, its take-off is done: altitude above home ≥ TKOFF_ALT − 2 m, the
  end of the climb stage (``ArduPlane/mode_takeoff.cpp: ModeTakeoff::update``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.protocol import MODES
from rdv.mavlink.telemetry import Telemetry

__all__ = ["EKF_POSITION_FLAGS", "AirborneWatch", "ekf_position_ok", "position_waits"]

EKF_POSITION_FLAGS = (mv.EKF_ATTITUDE | mv.EKF_VELOCITY_HORIZ | mv.EKF_POS_HORIZ_ABS
                      | mv.EKF_POS_VERT_ABS)
_EKF_NOT_YET = mv.EKF_CONST_POS_MODE | mv.EKF_UNINITIALIZED
MIN_GROUNDSPEED_MPS = 5.0          # stricter than is_flying.cpp's 1.5 m/s (taxiing)
DEFAULT_AIRSPEED_MIN_MPS = 9.0     # AIRSPEED_MIN default (ArduPlane/config.h: AIRSPEED_FBW_MIN)
TAKEOFF_DONE_MARGIN_M = 2.0        # mode_takeoff.cpp: altitude ≥ TKOFF_ALT·100 − 200 cm
MODE_TAKEOFF = MODES["TAKEOFF"]


def ekf_position_ok(flags: int | None) -> bool:
    """Whether EKF_STATUS_REPORT ``flags`` say the EKF has an absolute position."""
    return (flags is not None and flags & EKF_POSITION_FLAGS == EKF_POSITION_FLAGS
            and not flags & _EKF_NOT_YET)


def position_waits(t: Telemetry, *, ekf_reported: bool = True) -> tuple[str, ...]:
    """What the vehicle's position still waits for, one phrase each; () when usable."""
    out = []
    if t.gps_fix_type is None or t.gps_fix_type < mv.GPS_FIX_TYPE_3D_FIX:
        out.append("a 3D GPS fix (GPS_RAW_INT fix type "
                   f"{'none yet' if t.gps_fix_type is None else t.gps_fix_type})")
    if ekf_reported and not ekf_position_ok(t.ekf_flags):
        out.append("the EKF's position (EKF_STATUS_REPORT flags "
                   f"{'none yet' if t.ekf_flags is None else hex(t.ekf_flags)})")
    if t.ekf_origin is None and t.home is None:
        out.append("the EKF origin (GPS_GLOBAL_ORIGIN or HOME_POSITION)")
    if not t.position_valid or t.position_enu_m is None:
        out.append("a position (GLOBAL_POSITION_INT at lat 0, lon 0)" if t.lat_rad is not None
                   else "a position (no GLOBAL_POSITION_INT yet)")
    return tuple(out)


@dataclass
class AirborneWatch:
    """Whether the vehicle is airborne (see the module docstring): :meth:`update` on each
    new telemetry, at the vehicle's time."""

    hold_s: float = 5.0
    extended_state: bool = True        # the vehicle sends EXTENDED_SYS_STATE
    _since_s: float | None = None

    def waits(self, t: Telemetry) -> tuple[str, ...]:
        """What the vehicle lacks right now to count as airborne; () when nothing."""
        out = []
        if not t.armed:
            out.append("arming (it is disarmed)")
        if t.failsafe:
            out.append("the end of its failsafe")
        if self.extended_state and t.landed_state is not None:
            if t.landed_state != mv.MAV_LANDED_STATE_IN_AIR:
                name = mv.enums["MAV_LANDED_STATE"].get(t.landed_state)
                out.append(f"ArduPlane to say it flies (landed state "
                           f"{name.name[17:] if name else t.landed_state})")
        elif self.extended_state or t.system_status != mv.MAV_STATE_ACTIVE:
            out.append("ArduPlane to say it flies (system status "
                       f"{t.system_status if t.system_status is not None else 'unknown'})")
        v_min = t.params.get("AIRSPEED_MIN", DEFAULT_AIRSPEED_MIN_MPS)
        if not math.isfinite(v_min):
            v_min = DEFAULT_AIRSPEED_MIN_MPS
        if t.airspeed_mps is None or t.airspeed_mps < v_min:
            out.append(f"flying speed (airspeed ≥ AIRSPEED_MIN, {v_min:g} m/s)")
        if t.groundspeed_mps is None or t.groundspeed_mps < MIN_GROUNDSPEED_MPS:
            out.append(f"ground speed ≥ {MIN_GROUNDSPEED_MPS:g} m/s")
        if t.mode == MODE_TAKEOFF:
            top = t.params.get("TKOFF_ALT")
            if (top is None or t.relative_alt_m is None
                    or t.relative_alt_m < top - TAKEOFF_DONE_MARGIN_M):
                out.append(f"the end of its take-off (TKOFF_ALT {_num(top)} m above home)")
        return tuple(out)

    def update(self, t: Telemetry, now_s: float) -> tuple[str, ...]:
        """What it still waits for at vehicle time ``now_s``: :meth:`waits`, then the
        hold; () once airborne."""
        missing = self.waits(t)
        if missing:
            self._since_s = None
            return missing
        if self._since_s is None or now_s < self._since_s:
            self._since_s = now_s
        if now_s - self._since_s < self.hold_s:
            return (f"{self.hold_s:g} s of steady flight",)
        return ()


def _num(x: float | None) -> str:
    return "unknown" if x is None else f"{x:.0f}"
