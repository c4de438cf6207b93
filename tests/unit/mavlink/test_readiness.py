"""The fix gate and the airborne gate (rdv.mavlink.readiness), on telemetry as ArduPlane
4.6.2 SITL reported it: 0/0 before a fix, EKF flags 0x400 → 0x0 → 0xa7 → 0x33f, and
"flying" (landed state IN_AIR, system status ACTIVE) from the moment it is armed."""

from __future__ import annotations

import pytest

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.protocol import MODES
from rdv.mavlink.readiness import AirborneWatch, ekf_position_ok, position_waits
from rdv.mavlink.telemetry import Telemetry

pytestmark = pytest.mark.unit

HOME = GeodeticPoint.from_degrees(47.397742, 8.545594, 488.0)


def ready() -> Telemetry:
    """A vehicle whose position is usable (as SITL about 20 s after boot)."""
    return Telemetry(gps_fix_type=6, ekf_flags=0x33F, ekf_origin=HOME, home=HOME,
                     lat_rad=HOME.lat_rad, lon_rad=HOME.lon_rad, alt_m=488.0,
                     position_valid=True, north_m=0.0, east_m=0.0, down_m=0.0)


def test_ekf_flags_as_sitl_reports_them_while_it_aligns():
    assert [ekf_position_ok(f) for f in (None, 0x400, 0x0, 0xA7, 0x33F)] == [
        False, False, False, False, True]
    assert not ekf_position_ok(0x33F | mv.EKF_CONST_POS_MODE)
    assert not ekf_position_ok(0x33F | mv.EKF_UNINITIALIZED)


def test_no_fix_no_position():
    assert position_waits(ready()) == ()
    boot = Telemetry(gps_fix_type=0, ekf_flags=0x400, lat_rad=0.0, lon_rad=0.0, alt_m=-0.05,
                     position_valid=False, north_m=0.0, east_m=0.0, down_m=0.0)
    waits = position_waits(boot)
    assert len(waits) == 4, waits
    assert "a 3D GPS fix (GPS_RAW_INT fix type 0)" in waits
    assert "the EKF's position (EKF_STATUS_REPORT flags 0x400)" in waits
    assert "a position (GLOBAL_POSITION_INT at lat 0, lon 0)" in waits
    for change, missing in (
            (dict(gps_fix_type=2), "a 3D GPS fix (GPS_RAW_INT fix type 2)"),   # 2D
            (dict(gps_fix_type=None), "a 3D GPS fix (GPS_RAW_INT fix type none yet)"),
            (dict(ekf_flags=0xA7), "the EKF's position (EKF_STATUS_REPORT flags 0xa7)"),
            (dict(ekf_origin=None, home=None),
             "the EKF origin (GPS_GLOBAL_ORIGIN or HOME_POSITION)"),
            (dict(position_valid=False), "a position (GLOBAL_POSITION_INT at lat 0, lon 0)")):
        t = ready()
        for k, v in change.items():
            setattr(t, k, v)
        assert position_waits(t) == (missing,), change
    t = ready()
    t.ekf_origin = None                       # HOME_POSITION is an origin too
    assert position_waits(t) == ()
    t = ready()
    t.ekf_flags = None                        # a vehicle that does not report its EKF
    assert position_waits(t, ekf_reported=False) == ()


def flying(**kw) -> Telemetry:
    t = Telemetry(armed=True, failsafe=False, mode=MODES["FBWA"],
                  system_status=mv.MAV_STATE_ACTIVE, landed_state=mv.MAV_LANDED_STATE_IN_AIR,
                  airspeed_mps=22.0, groundspeed_mps=21.0, relative_alt_m=80.0,
                  params={"AIRSPEED_MIN": 10.0})
    for k, v in kw.items():
        setattr(t, k, v)
    return t


def test_airborne_needs_armed_flying_at_speed_held_five_seconds():
    w = AirborneWatch(hold_s=5.0)
    assert w.update(flying(), 100.0) == ("5 s of steady flight",)
    assert w.update(flying(), 104.9) == ("5 s of steady flight",)
    assert w.update(flying(), 105.0) == ()
    # One sample short of it starts the hold again.
    assert w.update(flying(airspeed_mps=8.0), 106.0)
    assert w.update(flying(), 107.0) and w.update(flying(), 112.0) == ()


def test_armed_on_the_runway_is_not_airborne_though_arduplane_says_it_flies():
    # SITL 0.3 s after arming in TAKEOFF: landed state IN_AIR, status ACTIVE, at rest.
    w = AirborneWatch(hold_s=0.0)
    t = flying(airspeed_mps=0.4, groundspeed_mps=0.0, relative_alt_m=0.0)
    waits = w.waits(t)
    assert "flying speed (airspeed ≥ AIRSPEED_MIN, 10 m/s)" in waits
    assert "ground speed ≥ 5 m/s" in waits
    assert w.update(flying(armed=False), 0.0)[0] == "arming (it is disarmed)"
    assert "the end of its failsafe" in w.waits(flying(failsafe=True))
    assert any("landed state ON_GROUND" in x
               for x in w.waits(flying(landed_state=mv.MAV_LANDED_STATE_ON_GROUND)))
    assert any("landed state TAKEOFF" in x          # AUTO's take-off stage: not yet
               for x in w.waits(flying(landed_state=mv.MAV_LANDED_STATE_TAKEOFF)))
    # AIRSPEED_MIN not read yet: ArduPlane's default, 9 m/s.
    assert w.waits(flying(airspeed_mps=9.5, params={})) == ()
    assert w.waits(flying(airspeed_mps=8.5, params={}))


def test_a_take_off_in_takeoff_mode_is_waited_for_to_its_end():
    w = AirborneWatch(hold_s=0.0)
    climbing = flying(mode=MODES["TAKEOFF"], relative_alt_m=30.0,
                      params={"AIRSPEED_MIN": 10.0, "TKOFF_ALT": 60.0})
    assert w.waits(climbing) == ("the end of its take-off (TKOFF_ALT 60 m above home)",)
    climbing.relative_alt_m = 58.0             # mode_takeoff.cpp: TKOFF_ALT − 2 m
    assert w.waits(climbing) == ()
    unknown = flying(mode=MODES["TAKEOFF"], relative_alt_m=500.0)
    assert w.waits(unknown) == ("the end of its take-off (TKOFF_ALT unknown m above home)",)


def test_without_extended_sys_state_the_heartbeat_status_says_flying():
    w = AirborneWatch(hold_s=0.0, extended_state=False)
    assert w.waits(flying(landed_state=None)) == ()
    waits = w.waits(flying(landed_state=None, system_status=mv.MAV_STATE_STANDBY))
    assert waits == ("ArduPlane to say it flies (system status 3)",)
    # Before EXTENDED_SYS_STATE arrived on a vehicle that streams it: the status decides
    # nothing, so it waits.
    assert AirborneWatch(hold_s=0.0).waits(flying(landed_state=None))
