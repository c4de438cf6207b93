"""MAVSDK (PyPI ``mavsdk`` 4.x, the C library itself, no server) against ``rdv uav-bridge``
in its ArduPlane personality, on both flight models.

MAVSDK sees an ArduPilot fixed wing and uses it as it would a real ArduPlane: discovery,
telemetry, home, AUTOPILOT_VERSION, integer and float parameters, arming, Hold (LOITER),
Return (RTL), Go-to (GUIDED + DO_REPOSITION), the refusals ArduPlane gives (disarm in
flight, takeoff on a plane), the mission download (home only), and Offboard attitude,
whose stop (LOITER) used to be refused. The bridge sends to MAVSDK's port (udpout), at
2× real time: MAVSDK's 3 s heartbeat timeout is wall time.
"""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import pytest
from uav_support import bridge, free_udp_port

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk is not installed (pip install -e '.[dev]')")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.info import InfoAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.offboard import Attitude  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.timeout(150)]

SYSID = 17
LAT, LON, ALT = 47.4, 8.5, 1000.0


async def first(agen, pred=lambda v: True, timeout_s: float = 15.0):  # type: ignore[no-untyped-def]
    async def run():  # type: ignore[no-untyped-def]
        async for v in agen:
            if pred(v):
                return v
    return await asyncio.wait_for(run(), timeout_s)


def metres(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    dn = (lat2 - lat1) * 111_195.0
    de = (lon2 - lon1) * 111_195.0 * math.cos(math.radians(lat1))
    return math.hypot(dn, de)


async def session(port: int) -> dict:
    seen: dict = {}
    mavsdk.log_subscribe(lambda level, msg, file, line: True)    # keep stderr quiet
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=20.0)
        assert system is not None, "MAVSDK did not discover the autopilot"
        assert await system.get_system_id() == SYSID
        assert await system.component_ids() == [1]
        seen["autopilot"], seen["vehicle"] = (int(await system.autopilot_type()),
                                              int(await system.vehicle_type()))
        tel, act, par = TelemetryAsync(system), ActionAsync(system), ParamAsync(system)
        pos = await first(tel.subscribe_position(), lambda p: not math.isnan(p.latitude_deg))
        seen["position"] = (pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m)
        # HOME_POSITION is not streamed (MAVSDK asks for it every 2 s until one comes), so
        # it may have come before a subscription would start: poll the plugin's cache.
        deadline = asyncio.get_running_loop().time() + 15.0
        home = await tel.home()
        while math.isnan(home.latitude_deg) and asyncio.get_running_loop().time() < deadline:
            await asyncio.sleep(0.1)
            home = await tel.home()
        seen["home"] = (home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        seen["armed"] = await first(tel.subscribe_armed())
        seen["in_air"] = await first(tel.subscribe_in_air())
        version = await asyncio.wait_for(InfoAsync(system).get_version(), 15)
        seen["version"] = (version.flight_sw_major, version.flight_sw_minor)
        seen["sysid_param"] = await asyncio.wait_for(par.get_param_int("SYSID_THISMAV"), 15)
        seen["loiter_rad"] = await asyncio.wait_for(par.get_param_int("WP_LOITER_RAD"), 15)
        seen["cruise"] = await asyncio.wait_for(par.get_param_float("AIRSPEED_CRUISE"), 15)
        await asyncio.wait_for(act.arm(), 15)

        await asyncio.wait_for(act.hold(), 15)                         # LOITER
        seen["hold"] = await first(tel.subscribe_flight_mode(), lambda f: f == FlightMode.HOLD)
        await asyncio.wait_for(act.return_to_launch(), 15)             # RTL
        seen["rtl"] = await first(tel.subscribe_flight_mode(),
                                  lambda f: f == FlightMode.RETURN_TO_LAUNCH)
        refused = {}
        for name, call in (("disarm", act.disarm), ("takeoff", act.takeoff)):
            try:
                await asyncio.wait_for(call(), 15)
                refused[name] = None
            except Exception as err:            # ActionError
                refused[name] = str(err)
        seen["refused"] = refused
        items = await asyncio.wait_for(MissionRawAsync(system).download_mission(), 15)
        seen["mission"] = [(i.seq, i.command) for i in items]

        # Go to a point 2 km north: GUIDED + DO_REPOSITION, flown.
        goal = (LAT + 2000.0 / 111_195.0, LON)
        here = await first(tel.subscribe_position())
        d0 = metres(here.latitude_deg, here.longitude_deg, *goal)
        await asyncio.wait_for(act.goto_location(goal[0], goal[1], ALT + 30.0, math.nan), 15)
        later = await first(tel.subscribe_position(),
                            lambda p: metres(p.latitude_deg, p.longitude_deg, *goal) < d0 - 500,
                            timeout_s=60.0)
        seen["goto"] = (d0, metres(later.latitude_deg, later.longitude_deg, *goal))

        # Offboard attitude (GUIDED + SET_ATTITUDE_TARGET), then stop (LOITER).
        off = OffboardAsync(system)
        await off.set_attitude(Attitude(30.0, 3.0, 0.0, 0.6))
        await asyncio.wait_for(off.start(), 15)
        att = await first(tel.subscribe_attitude_euler(), lambda a: abs(a.roll_deg - 30) < 4,
                          timeout_s=10.0)
        seen["offboard_roll"] = att.roll_deg
        await asyncio.wait_for(off.stop(), 15)
        seen["after_stop"] = await first(tel.subscribe_flight_mode(),
                                         lambda f: f == FlightMode.HOLD)
    return seen


@pytest.mark.parametrize("backend", ["pointmass", "jsbsim"])
def test_mavsdk_flies_the_arduplane_bridge(tmp_path: Path, backend: str) -> None:
    port = free_udp_port()
    with bridge(tmp_path, "--mavlink", f"udpout:127.0.0.1:{port}", "--speed", "2",
                "--backend", backend, "--lat", str(LAT), "--lon", str(LON), "--alt-m", str(ALT),
                sysid=SYSID) as b:
        seen = asyncio.run(asyncio.wait_for(session(port), 140))
        assert b.alive()
        code, err, stats = b.stop()
    assert code == 0, err
    assert seen["autopilot"] == 2 and seen["vehicle"] == 2      # ArduPilot, fixed wing
    lat, lon, alt = seen["position"]
    assert abs(lat - LAT) < 0.01 and abs(lon - LON) < 0.01 and abs(alt - ALT) < 30
    assert seen["home"][0] == pytest.approx(LAT, abs=1e-5)       # home: the start
    assert seen["armed"] and seen["in_air"]
    assert seen["version"] == (4, 6)
    assert seen["sysid_param"] == SYSID and seen["loiter_rad"] == 400
    assert 40.0 < seen["cruise"] < 50.0                           # 50 m/s TAS as EAS
    assert seen["hold"] == FlightMode.HOLD and seen["rtl"] == FlightMode.RETURN_TO_LAUNCH
    assert seen["refused"]["disarm"] and seen["refused"]["takeoff"], seen["refused"]
    assert [seq for seq, _ in seen["mission"]] in ([], [0])      # home only, at most
    d0, d1 = seen["goto"]
    assert d1 < d0 - 500.0
    assert seen["offboard_roll"] == pytest.approx(30.0, abs=4.0)
    assert seen["after_stop"] == FlightMode.HOLD                  # Offboard.stop: LOITER
    v = stats["vehicle"]
    assert v["handler_errors"] == 0
    assert v["commands_accepted"] >= 8
    assert stats["final"]["mode"] == 12
