"""A ground start: the aircraft stands on the runway until the autopilot opens the throttle,
rolls, and lifts off into its flight model. Pure Python, no I/O.

ArduPlane starts on the ground, disarmed; so does ``rdv uav-bridge --start ground``. The
ground roll is **simplified**, and said so here: neither flight model has wheels, so on
the runway the aircraft is a point on a flat field at its start altitude, pointing along
its start heading, that accelerates at ``ROLL_ACCEL_MPS2`` × throttle (less a rolling
drag of ``ROLL_DRAG_MPS2`` while it moves), steers nothing and cannot leave its heading.
At the flight model's slowest airspeed (the envelope's 1.3 Vs, its rotate speed) the
flight model starts there, ``LIFTOFF_HEIGHT_M`` up, wings level at that airspeed, and
flies from then on (JSBSim trims it as it does an air start). Until then
:attr:`AircraftState.on_ground` is true: the autopilot is not flying.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from rdv.math.geodesy import GeodeticPoint, ned_to_geodetic
from rdv.uav_bridge.inner_loops import Envelope
from rdv.uav_bridge.pointmass_backend import RHO0_KGPM3, isa_density_kgpm3
from rdv.uav_bridge.state import AircraftState, FlightTarget, InitialCondition

__all__ = ["LIFTOFF_HEIGHT_M", "ROLL_ACCEL_MPS2", "GroundStart"]

ROLL_ACCEL_MPS2 = 2.5       # full-throttle acceleration on the runway (a light aircraft)
ROLL_DRAG_MPS2 = 0.3        # rolling resistance while it moves
LIFTOFF_HEIGHT_M = 2.0      # where the flight model takes over


class GroundStart:
    """A flight model (made by ``make_model(InitialCondition)`` at lift-off) behind a
    runway (see the module docstring); the same interface as the flight models."""

    def __init__(self, make_model: Callable[[InitialCondition], Any], ic: InitialCondition,
                 envelope: Envelope, dt_s: float) -> None:
        self._make = make_model
        self._ic = ic
        self.envelope = envelope
        self.dt_s = dt_s
        self._origin = GeodeticPoint(ic.lat_rad, ic.lon_rad, ic.alt_m)
        self._rho = isa_density_kgpm3(ic.alt_m)
        self._eas_to_tas = math.sqrt(RHO0_KGPM3 / self._rho)
        self._rolled_m = 0.0
        self._v_mps = 0.0
        self._throttle = 0.0
        self._t = 0.0
        self.model: Any = None
        self.state = self._ground_state()

    @property
    def rotate_speed_mps(self) -> float:
        """True airspeed at which it lifts off: the envelope's slowest."""
        return self.envelope.min_eas_mps * self._eas_to_tas

    def _ground_state(self) -> AircraftState:
        h = self._ic.heading_rad
        lat, lon, alt = ned_to_geodetic(self._rolled_m * math.cos(h),
                                        self._rolled_m * math.sin(h), 0.0, self._origin)
        v = self._v_mps
        return AircraftState(
            time_s=self._t, lat_rad=lat, lon_rad=lon, alt_m=alt,
            v_north_mps=v * math.cos(h), v_east_mps=v * math.sin(h), v_down_mps=0.0,
            roll_rad=0.0, pitch_rad=0.0, yaw_rad=h, roll_rate_rps=0.0, pitch_rate_rps=0.0,
            yaw_rate_rps=0.0, airspeed_mps=v, eas_mps=v / self._eas_to_tas, alpha_rad=0.0,
            beta_rad=0.0, throttle=self._throttle, air_density_kgpm3=self._rho, on_ground=True)

    def step(self, target: FlightTarget) -> AircraftState:
        if self.model is not None:
            self.state = self.model.step(target)
            return self.state
        throttle = target.throttle if target.throttle is not None else 1.0
        self._throttle = min(max(throttle, 0.0), 1.0)
        drag = ROLL_DRAG_MPS2 if self._v_mps > 0.0 else 0.0
        self._v_mps = max(0.0, self._v_mps + (ROLL_ACCEL_MPS2 * self._throttle - drag)
                          * self.dt_s)
        self._rolled_m += self._v_mps * self.dt_s
        self._t += self.dt_s
        self.state = self._ground_state()
        if self._v_mps >= self.rotate_speed_mps:
            s = self.state
            self.model = self._make(InitialCondition(
                lat_rad=s.lat_rad, lon_rad=s.lon_rad, alt_m=s.alt_m + LIFTOFF_HEIGHT_M,
                heading_rad=self._ic.heading_rad, airspeed_mps=self._v_mps))
            self.state = self.model.state
        return self.state

    def close(self) -> None:
        if self.model is not None:
            self.model.close()
