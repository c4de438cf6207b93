"""A ground station (pymavlink's own mavutil, as MAVProxy uses) against a real bridge.

The bridge is a real ``rdv uav-bridge`` process flying JSBSim at 2× real time and sending
SITL-style (``udpout``) to the ground station's port.
"""

from __future__ import annotations

import os
import time
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from uav_support import bridge, free_udp_port

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]

SYSID = 42
mav = mavutil.mavlink


def recv(gcs: Any, kind: str | list[str], timeout_s: float = 5.0, cond: Any = None) -> Any:
    msg = gcs.recv_match(type=kind, blocking=True, timeout=timeout_s,
                         condition=cond)
    assert msg is not None, f"no {kind} within {timeout_s} s"
    return msg


def command(gcs: Any, cmd: int, *params: float) -> int:
    p = list(params) + [0.0] * (7 - len(params))
    gcs.mav.command_long_send(SYSID, 1, cmd, 0, *p)
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if ack is not None and ack.command == cmd:
            return int(ack.result)
    raise AssertionError(f"no COMMAND_ACK for {cmd}")


def sim_rates(gcs: Any, sim_seconds: float, kinds: list[str]) -> dict[str, float]:
    """Messages per second of *sim* time, measured over ATTITUDE timestamps."""
    counts: Counter[str] = Counter()
    first = last = None
    stamps: dict[str, list[int]] = defaultdict(list)
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        m = gcs.recv_match(type=kinds, blocking=True, timeout=1.0)
        if m is None:
            continue
        t = m.get_type()
        if t == "ATTITUDE":
            first = m.time_boot_ms if first is None else first
            last = m.time_boot_ms
        if first is not None:
            counts[t] += 1
            if hasattr(m, "time_boot_ms"):
                stamps[t].append(m.time_boot_ms)
        if first is not None and last is not None and (last - first) >= sim_seconds * 1000:
            break
    assert first is not None and last is not None
    span = (last - first) / 1000.0
    return {k: counts[k] / span for k in kinds}


def test_ground_station_session(tmp_path: Path) -> None:
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                     source_component=190, dialect="ardupilotmega")
    try:
        with bridge(tmp_path, "--mavlink", f"udpout:127.0.0.1:{port}", "--speed", "2",
                    "--lat", "47.4", "--lon", "8.5", "--alt-m", "900", "--heading-deg", "90",
                    sysid=SYSID) as b:
            hb = gcs.wait_heartbeat(timeout=20)
            assert hb is not None, "no heartbeat"
            assert (hb.get_srcSystem(), hb.get_srcComponent()) == (SYSID, 1)
            assert hb.type == mav.MAV_TYPE_FIXED_WING
            assert hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA
            assert gcs.flightmode == "FBWB"          # mavutil decodes ArduPlane modes
            assert gcs.motors_armed()

            # --- ArduPlane's default streams are 1 Hz; REQUEST_DATA_STREAM (what mavutil
            # and MAVProxy use) sets a group's rate: all at 10 Hz of sim time
            kinds = ["SYS_STATUS", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE",
                     "VFR_HUD", "HEARTBEAT"]
            gcs.mav.request_data_stream_send(SYSID, 1, mav.MAV_DATA_STREAM_ALL, 10, 1)
            gcs.recv_match(type="ATTITUDE", blocking=True, timeout=5.0)
            rates = sim_rates(gcs, 2.0, kinds)
            for k in kinds[:-1]:
                assert rates[k] >= 9.0, (k, rates)
            assert 0.4 <= rates["HEARTBEAT"] <= 1.6, rates

            # --- the aircraft is where it was put, flying east, level
            gp = recv(gcs, "GLOBAL_POSITION_INT")
            assert gp.lat / 1e7 == pytest.approx(47.4, abs=0.01)
            assert gp.lon / 1e7 == pytest.approx(8.5, abs=0.01)
            assert gp.alt / 1000 == pytest.approx(900, abs=10)
            assert gp.vy / 100 == pytest.approx(50, abs=2) and abs(gp.vx) < 300
            att = recv(gcs, "ATTITUDE")
            assert abs(att.roll) < 0.05

            # --- commands: accepted, and NACKed
            assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
            assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mav.MAV_RESULT_FAILED
            assert command(gcs, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 100) == \
                mav.MAV_RESULT_FAILED                    # a plane: no quadplane (4.6.2 SITL)
            assert command(gcs, 31999) == mav.MAV_RESULT_UNSUPPORTED     # no such command
            assert command(gcs, mav.MAV_CMD_DO_SET_MODE, 1, 9) == mav.MAV_RESULT_FAILED
            for name, number in (("LOITER", 12), ("RTL", 11), ("CIRCLE", 1), ("CRUISE", 7),
                                 ("GUIDED", 15)):
                gcs.set_mode(name)                    # mavutil: DO_SET_MODE, ArduPlane number
                ack = recv(gcs, "COMMAND_ACK", cond="COMMAND_ACK.command==176")
                assert ack.result == mav.MAV_RESULT_ACCEPTED, name
                recv(gcs, "HEARTBEAT", cond=f"HEARTBEAT.custom_mode=={number}")
                assert gcs.flightmode == name
            # GUIDED with nothing from a companion: it loiters where it was entered, and
            # stays healthy (ArduPlane's guided targets never time out).
            hb = recv(gcs, "HEARTBEAT", cond="HEARTBEAT.custom_mode==15")
            assert hb.system_status == mav.MAV_STATE_ACTIVE

            # COMMAND_INT is answered too.
            gcs.mav.command_int_send(SYSID, 1, 0, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0,
                                     1, 0, 0, 0, 0, 0, 0)
            ack = recv(gcs, "COMMAND_ACK", cond="COMMAND_ACK.command==400")
            assert ack.result == mav.MAV_RESULT_ACCEPTED

            # --- SET_MESSAGE_INTERVAL honoured: ATTITUDE at 50 Hz, VFR_HUD off
            assert command(gcs, mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                           mav.MAVLINK_MSG_ID_ATTITUDE, 20_000) == mav.MAV_RESULT_ACCEPTED
            assert command(gcs, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_VFR_HUD,
                           -1) == mav.MAV_RESULT_ACCEPTED
            assert command(gcs, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 54321, 1000) == \
                mav.MAV_RESULT_DENIED
            rates = sim_rates(gcs, 1.0, ["ATTITUDE", "VFR_HUD"])
            assert 45.0 <= rates["ATTITUDE"] <= 55.0, rates
            assert rates["VFR_HUD"] == 0.0, rates

            # --- AUTOPILOT_VERSION on request, new and legacy forms
            assert command(gcs, mav.MAV_CMD_REQUEST_MESSAGE,
                           mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == mav.MAV_RESULT_ACCEPTED
            av = recv(gcs, "AUTOPILOT_VERSION")
            assert av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            assert command(gcs, mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == \
                mav.MAV_RESULT_ACCEPTED
            recv(gcs, "AUTOPILOT_VERSION")

            # --- parameters, as a ground station fetches them on connect
            gcs.mav.param_request_list_send(SYSID, 1)
            pv = recv(gcs, "PARAM_VALUE", cond="PARAM_VALUE.param_id=='SYSID_THISMAV'")
            assert pv.param_value == SYSID

            assert b.alive()
            code, err, stats = b.stop()
        assert code == 0, err
        assert stats is not None
        assert stats["vehicle"]["handler_errors"] == 0
        assert stats["vehicle"]["commands_unsupported"] >= 1
        assert stats["vehicle"]["commands_refused"] >= 3
        assert stats["vehicle"]["failsafe_entries"] == 0
        assert 1.5 <= stats["real_time_factor"] <= 2.1
    finally:
        gcs.close()
