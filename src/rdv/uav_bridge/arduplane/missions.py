"""ArduPlane's mission protocol, with no mission store, and MISSION_ITEM guided requests
(``GCS_Common.cpp: handle_mission_item``, ``MissionItemProtocol.cpp``), as the 4.6.2 SITL
answers with no mission: MISSION_COUNT 0 for every type; item 0 (home) on request all the
same; another item: MISSION_COUNT 0 then MISSION_ACK ERROR; MISSION_CLEAR_ALL accepted; an
item with no upload under way: MISSION_ACK ERROR."""

from __future__ import annotations

import math
from typing import Any

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink import wire
from rdv.mavlink.io import mavlink as mv
from rdv.uav_bridge.arduplane.modes import MODE_GUIDED
from rdv.uav_bridge.state import AircraftState

__all__ = ["MissionsMixin"]


class MissionsMixin:
    """The mission handlers (see the module docstring)."""

    def mission_handlers(self) -> dict[str, Any]:
        return {"MISSION_ITEM_INT": self._on_mission_item,
                "MISSION_ITEM": self._on_mission_item,
                "MISSION_REQUEST_LIST": self._on_mission_request_list,
                "MISSION_REQUEST_INT": self._on_mission_request,
                "MISSION_REQUEST": self._on_mission_request,
                "MISSION_COUNT": self._on_mission_count,
                "MISSION_CLEAR_ALL": self._on_mission_clear_all,
                "MISSION_ACK": self._on_mission_ack}

    # ------------------------------------------------------------------ missions

    def _mission_ack(self, m: Any, result: int, mission_type: int = 0) -> None:
        self.reply(self._mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                result, mission_type))

    def _on_mission_item(self, m: Any, now_s: float, state: AircraftState) -> None:
        """``GCS_Common.cpp: GCS_MAVLINK::handle_mission_item``: current = 2 is a guided
        fly-to (``ModeGuided::handle_guided_request``: MISSION_ACCEPTED in GUIDED,
        MISSION_ERROR in any other mode, never a mode change, the guided radius kept);
        current = 3 changes the altitude only, in any mode (MISSION_ACCEPTED). Frames:
        global, relative, terrain, else MAV_MISSION_UNSUPPORTED_FRAME. Any other item
        while no upload is under way: MAV_MISSION_ERROR."""
        if not self.for_us(m.target_system, m.target_component):
            return
        mission_type = getattr(m, "mission_type", 0)
        if mission_type != mv.MAV_MISSION_TYPE_MISSION or m.current not in (2, 3):
            self._mission_ack(m, mv.MAV_MISSION_ERROR, mission_type)
            return
        alt = self.alt_from_frame(m.frame, m.z, say=False)
        if alt is None:
            self._mission_ack(m, mv.MAV_MISSION_UNSUPPORTED_FRAME)
            return
        if m.get_type() == "MISSION_ITEM_INT":
            lat, lon = wire.from_deg_e7(m.x), wire.from_deg_e7(m.y)
        else:
            lat, lon = math.radians(m.x), math.radians(m.y)
        if not (math.isfinite(alt) and math.isfinite(lat) and math.isfinite(lon)
                and abs(lat) <= math.pi / 2 and abs(lon) <= math.pi):
            self._mission_ack(m, mv.MAV_MISSION_INVALID)
            return
        if m.current == 3:
            self._change_alt_request(alt)
            self._mission_ack(m, mv.MAV_MISSION_ACCEPTED)
            return
        if self.mode != MODE_GUIDED:
            self._mission_ack(m, mv.MAV_MISSION_ERROR)
            return
        # NAV_LOITER_* with param3 < 0 loiters counter-clockwise (AP_Mission.cpp:
        # mavlink_int_to_mission_cmd).
        ccw = m.command in (mv.MAV_CMD_NAV_LOITER_UNLIM, mv.MAV_CMD_NAV_LOITER_TIME,
                            mv.MAV_CMD_NAV_LOITER_TURNS) and m.param3 < 0
        self._set_guided_wp(GeodeticPoint(lat, lon, alt), ccw)
        self._mission_ack(m, mv.MAV_MISSION_ACCEPTED)

    def _home_item(self, m: Any, seq: int, as_int: bool) -> Any:
        h = self._home
        assert h is not None
        args = (m.get_srcSystem(), m.get_srcComponent(), seq, mv.MAV_FRAME_GLOBAL,
                mv.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0)
        if as_int:
            return self._mav.mission_item_int_encode(*args, wire.deg_e7(h.lat_rad),
                                                     wire.deg_e7(h.lon_rad), h.alt_m, 0)
        return self._mav.mission_item_encode(*args, math.degrees(h.lat_rad),
                                             math.degrees(h.lon_rad), h.alt_m, 0)

    def _on_mission_request_list(self, m: Any, now_s: float, state: AircraftState) -> None:
        """MISSION_COUNT 0 for every type with no mission (4.6.2 SITL; item 0, home, is
        not counted while nothing else is stored: ``AP_Mission.cpp: num_commands``)."""
        if not self.for_us(m.target_system, m.target_component):
            return
        mission_type = getattr(m, "mission_type", 0)
        count = 0
        self.reply(self._mav.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                  count, mission_type))

    def _on_mission_request(self, m: Any, now_s: float, state: AircraftState) -> None:
        if not self.for_us(m.target_system, m.target_component):
            return
        mission_type = getattr(m, "mission_type", 0)
        if mission_type != mv.MAV_MISSION_TYPE_MISSION or m.seq != 0 or self._home is None:
            # no download under way: the (empty) count again, then an error (4.6.2 SITL)
            self.reply(self._mav.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                      0, mission_type))
            self._mission_ack(m, mv.MAV_MISSION_ERROR, mission_type)
            return
        self.reply(self._home_item(m, 0, m.get_type() == "MISSION_REQUEST_INT"))

    def _on_mission_count(self, m: Any, now_s: float, state: AircraftState) -> None:
        """An upload: ArduPlane stores missions; the bridge has no mission store and
        refuses with MAV_MISSION_DENIED (see the README's table)."""
        if self.for_us(m.target_system, m.target_component):
            self._mission_ack(m, mv.MAV_MISSION_DENIED, getattr(m, "mission_type", 0))

    def _on_mission_clear_all(self, m: Any, now_s: float, state: AircraftState) -> None:
        if self.for_us(m.target_system, m.target_component):
            self._mission_ack(m, mv.MAV_MISSION_ACCEPTED, getattr(m, "mission_type", 0))

    def _on_mission_ack(self, m: Any, now_s: float, state: AircraftState) -> None:
        """The end of a download: nothing to do."""

