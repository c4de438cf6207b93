"""The ArduPlane personality of ``rdv uav-bridge --autopilot arduplane``: ArduPlane 4.6.2
as a companion computer and a ground station see it (see :mod:`.personality`)."""

from rdv.uav_bridge.arduplane.flight import ATTITUDE_TIMEOUT_S
from rdv.uav_bridge.arduplane.personality import FIRMWARE_VERSION, ArduPlane

__all__ = ["ATTITUDE_TIMEOUT_S", "FIRMWARE_VERSION", "ArduPlane"]
