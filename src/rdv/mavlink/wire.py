"""SI ↔ MAVLink field units, and attitude conversions. Pure math, no pymavlink.

MAVLink carries positions as scaled integers (degE7, mm), velocities in cm/s (int16),
headings in centidegrees, throttle in percent, and attitude as Euler angles or a
quaternion (w, x, y, z, Hamilton, body FRD relative to NED). These helpers are the only
place those scalings live; the vehicle and the companion link both use them.
"""

from __future__ import annotations

import math

__all__ = [
    "INT16_MAX",
    "UINT16_MAX",
    "cdeg_heading",
    "cm_s_int16",
    "deg_e7",
    "euler_from_quaternion",
    "from_deg_e7",
    "heading_deg_int",
    "mm_int32",
    "quaternion_from_euler",
]

INT16_MAX = 32767
UINT16_MAX = 65535
_INT32_MAX = 2**31 - 1


def _clamp_int(x: float, lo: int, hi: int) -> int:
    if not math.isfinite(x):
        return 0
    return max(lo, min(hi, round(x)))


def deg_e7(angle_rad: float) -> int:
    """Radians → degrees × 10⁷ (int32), as in GLOBAL_POSITION_INT.lat/lon."""
    return _clamp_int(math.degrees(angle_rad) * 1e7, -_INT32_MAX, _INT32_MAX)


def from_deg_e7(value: int) -> float:
    """Degrees × 10⁷ → radians."""
    return math.radians(value * 1e-7)


def mm_int32(length_m: float) -> int:
    """Metres → millimetres (int32)."""
    return _clamp_int(length_m * 1000.0, -_INT32_MAX, _INT32_MAX)


def cm_s_int16(speed_mps: float) -> int:
    """m/s → cm/s, saturated to int16 (±327 m/s)."""
    return _clamp_int(speed_mps * 100.0, -INT16_MAX, INT16_MAX)


def cdeg_heading(yaw_rad: float) -> int:
    """Heading (rad, any range) → centidegrees in 0..35999."""
    c = round(math.degrees(yaw_rad) * 100.0) % 36000
    return int(c)


def heading_deg_int(yaw_rad: float) -> int:
    """Heading → whole degrees 0..359 (VFR_HUD.heading)."""
    return round(math.degrees(yaw_rad)) % 360


def quaternion_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float
                          ) -> tuple[float, float, float, float]:
    """z-y-x Euler angles → unit quaternion (w, x, y, z)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def euler_from_quaternion(w: float, x: float, y: float, z: float
                          ) -> tuple[float, float, float]:
    """Quaternion (w, x, y, z), normalised here → (roll, pitch, yaw) rad, z-y-x.

    Raises ValueError for a non-finite or (near-)zero quaternion.
    """
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(n) or n < 1e-6:
        raise ValueError("quaternion must be finite and non-zero")
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sp = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(sp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw
