"""The registry of autopilot personalities: ``rdv uav-bridge --autopilot NAME``.

Each entry is a :class:`rdv.uav_bridge.vehicle.Vehicle` subclass that answers MAVLink as
that autopilot does. Only ArduPlane is modelled; PX4's fixed-wing offboard interface (its
packed custom modes, position set-points with loiter type masks, a 1 s offboard-loss
failsafe) is not, so ``px4`` is not offered.
"""

from __future__ import annotations

from rdv.uav_bridge.arduplane import ArduPlane
from rdv.uav_bridge.vehicle import Vehicle

__all__ = ["AUTOPILOTS", "DEFAULT_AUTOPILOT"]

AUTOPILOTS: dict[str, type[Vehicle]] = {ArduPlane.NAME: ArduPlane}
DEFAULT_AUTOPILOT = ArduPlane.NAME
