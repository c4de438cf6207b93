"""The SI data that flows between the bridge's layers (no I/O, no dependencies).

* :class:`AircraftState` — what a flight model reports after a step (backend → loops,
  vehicle).
* :class:`FlightTarget` — what the setpoint layer asks the inner loops to hold.
* :class:`SurfaceCommand` — normalised control-surface and throttle commands (JSBSim's
  inner loops → JSBSim).

Angles are radians, speeds m/s, positions geodetic (rad, rad, m above WGS-84). Body
angular rates are (p, q, r) about the body axes (x forward, y right, z down).
Euler angles are the aerospace z-y-x sequence: yaw ψ (true heading, clockwise from
north), pitch θ, roll φ (positive right wing down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["AircraftState", "BackendError", "FlightTarget", "InitialCondition", "SurfaceCommand"]


@dataclass(frozen=True, slots=True)
class AircraftState:
    """The aircraft after a step, in SI units."""

    time_s: float               # the flight model's own time since its start, s
    lat_rad: float
    lon_rad: float
    alt_m: float                # above the WGS-84 ellipsoid (= MSL, no geoid model)
    v_north_mps: float          # ground velocity, NED
    v_east_mps: float
    v_down_mps: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float              # true heading, (−π, π]
    roll_rate_rps: float        # body p
    pitch_rate_rps: float       # body q
    yaw_rate_rps: float         # body r
    airspeed_mps: float         # true airspeed
    eas_mps: float              # equivalent airspeed (≈ calibrated at these Mach numbers)
    alpha_rad: float            # angle of attack
    beta_rad: float             # sideslip
    throttle: float             # throttle position, 0..1
    air_density_kgpm3: float
    on_ground: bool = False     # standing or rolling on the runway (a ground start)

    @property
    def groundspeed_mps(self) -> float:
        return math.hypot(self.v_north_mps, self.v_east_mps)

    @property
    def course_rad(self) -> float:
        """Ground track, clockwise from north (the heading when the speed is ~0)."""
        if math.hypot(self.v_north_mps, self.v_east_mps) < 0.5:
            return self.yaw_rad
        return math.atan2(self.v_east_mps, self.v_north_mps)

    @property
    def flight_path_rad(self) -> float:
        """γ: climb angle of the ground velocity (positive up)."""
        return math.atan2(-self.v_down_mps, math.hypot(self.v_north_mps, self.v_east_mps))

    @property
    def climb_rate_mps(self) -> float:
        return -self.v_down_mps

    @property
    def eas_to_tas(self) -> float:
        """TAS / EAS = √(ρ0 / ρ)."""
        return self.airspeed_mps / self.eas_mps if self.eas_mps > 1e-3 else 1.0


@dataclass(frozen=True, slots=True)
class FlightTarget:
    """What the inner loops hold. Exactly one of each pair is set:

    * longitudinal attitude: ``pitch_rad`` (pitch attitude θ) or ``gamma_rad``
      (flight-path angle γ);
    * speed: ``airspeed_mps`` (true airspeed, held with the throttle) or ``throttle``
      (0..1, open loop).

    ``roll_rad`` is the bank angle φ. Targets are already inside the flight envelope
    (see :func:`rdv.uav_bridge.inner_loops.apply_envelope`).
    """

    roll_rad: float
    pitch_rad: float | None = None
    gamma_rad: float | None = None
    airspeed_mps: float | None = None
    throttle: float | None = None

    def __post_init__(self) -> None:
        if (self.pitch_rad is None) == (self.gamma_rad is None):
            raise ValueError("FlightTarget needs exactly one of pitch_rad, gamma_rad")
        if (self.airspeed_mps is None) == (self.throttle is None):
            raise ValueError("FlightTarget needs exactly one of airspeed_mps, throttle")


@dataclass(frozen=True, slots=True)
class SurfaceCommand:
    """Normalised commands: aileron, elevator, rudder in [−1, 1]; throttle in [0, 1].

    Signs follow JSBSim's ``fcs/*-cmd-norm``: +aileron rolls right, +elevator pitches
    nose *down*, +rudder yaws nose *left*.
    """

    aileron: float
    elevator: float
    rudder: float
    throttle: float


@dataclass(frozen=True, slots=True)
class InitialCondition:
    """Air start: geodetic position, altitude above WGS-84, true heading, true airspeed.

    The aircraft starts in level, wings-level flight on ``heading_rad``.
    """

    lat_rad: float
    lon_rad: float
    alt_m: float
    heading_rad: float
    airspeed_mps: float


class BackendError(RuntimeError):
    """A flight model could not start (unknown aircraft, trim failure, engine...).

    ``field`` names the command-line flag to blame, for a one-line config error.
    """

    def __init__(self, message: str, field: str = "--aircraft") -> None:
        super().__init__(message)
        self.field = field
