"""What the agent's link and the vehicle agree on beyond MAVLink's common message set.

* ArduPlane's custom mode numbers (HEARTBEAT.custom_mode, MAV_CMD_DO_SET_MODE param2):
  FBWB (6) and GUIDED (15), and PX4's OFFBOARD packed as custom_mode, which the vehicle
  takes as GUIDED;
* the force-disarm magic of MAV_CMD_COMPONENT_ARM_DISARM param2 (ArduPilot and PX4);
* the SYS_STATUS health bit by which the vehicle reports its guidance failsafe;
* the type-mask groups of SET_POSITION_TARGET_LOCAL_NED and SET_ATTITUDE_TARGET, built
  from pymavlink's enums.
"""

from __future__ import annotations

from rdv.mavlink.io import mavlink as mv

__all__ = [
           "ACCELERATION_IGNORE",
           "ATTITUDE_IGNORE",
           "BODY_RATES_IGNORE",
           "FAILSAFE_HEALTH_BIT",
           "FORCE_DISARM_MAGIC",
           "MODES",
           "MODE_FBWB",
           "MODE_GUIDED",
           "MODE_NAMES",
           "POSITION_IGNORE",
           "PX4_OFFBOARD_PACKED",
           "THROTTLE_IGNORE",
           "VELOCITY_IGNORE",
           "YAW_IGNORE",
           "YAW_RATE_IGNORE",
]

MODE_FBWB = mv.PLANE_MODE_FLY_BY_WIRE_B
MODE_GUIDED = mv.PLANE_MODE_GUIDED
MODES = {"FBWB": MODE_FBWB, "GUIDED": MODE_GUIDED}
MODE_NAMES = {number: name for name, number in MODES.items()}
PX4_OFFBOARD_PACKED = 6 << 16          # PX4 custom_mode: main mode OFFBOARD, sub mode 0

FORCE_DISARM_MAGIC = 21196
FAILSAFE_HEALTH_BIT = mv.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL

# SET_POSITION_TARGET_* type_mask groups
POSITION_IGNORE = (mv.POSITION_TARGET_TYPEMASK_X_IGNORE | mv.POSITION_TARGET_TYPEMASK_Y_IGNORE
                   | mv.POSITION_TARGET_TYPEMASK_Z_IGNORE)
VELOCITY_IGNORE = (mv.POSITION_TARGET_TYPEMASK_VX_IGNORE
                   | mv.POSITION_TARGET_TYPEMASK_VY_IGNORE
                   | mv.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
ACCELERATION_IGNORE = (mv.POSITION_TARGET_TYPEMASK_AX_IGNORE
                       | mv.POSITION_TARGET_TYPEMASK_AY_IGNORE
                       | mv.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
YAW_IGNORE = mv.POSITION_TARGET_TYPEMASK_YAW_IGNORE
YAW_RATE_IGNORE = mv.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE

# SET_ATTITUDE_TARGET type_mask groups
BODY_RATES_IGNORE = (mv.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                     | mv.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                     | mv.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
THROTTLE_IGNORE = mv.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
ATTITUDE_IGNORE = mv.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
