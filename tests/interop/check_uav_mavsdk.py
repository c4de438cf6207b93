"""Manual interoperability check: MAVSDK (PyPI ``mavsdk`` 4.x) against ``rdv uav-bridge``.

Not collected by pytest (MAVSDK is not a project dependency). Run it from a separate
virtual environment that has ``mavsdk`` installed, e.g.::

    python3 -m venv /tmp/interop && /tmp/interop/bin/pip install 'mavsdk>=4.1'
    /tmp/interop/bin/python tests/interop/check_uav_mavsdk.py [--rdv .venv/bin/rdv]

It starts a bridge (JSBSim, real time) that sends to MAVSDK's UDP port, then checks:
discovery as an ArduPilot fixed wing (component 1), telemetry (position, attitude,
armed, in air), AUTOPILOT_VERSION (Info plugin), Action.arm (accepted), Action.disarm
(denied in flight), Action.takeoff (unsupported), and Offboard attitude (MAVSDK switches
the mode and streams SET_ATTITUDE_TARGET; the aircraft banks to the requested 30°).
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.info import InfoAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.offboard import Attitude

REPO = Path(__file__).resolve().parents[2]
failures: list[str] = []


def check(ok: bool, what: str) -> None:
    print(("PASS " if ok else "FAIL ") + what)
    if not ok:
        failures.append(what)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def session(port: int) -> None:
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=15.0)
        check(system is not None, "MAVSDK discovers the autopilot")
        assert system is not None
        check(await system.get_system_id() == 17, "system id = --id")
        check(await system.component_ids() == [1], "one component, the autopilot (1)")
        check(int(await system.autopilot_type()) == 2, "MAVSDK sees an ArduPilot (2) ...")
        check(int(await system.vehicle_type()) == 2, "... fixed wing (2)")
        tel = TelemetryAsync(system)
        async for pos in tel.subscribe_position():
            if not math.isnan(pos.latitude_deg):
                break
        check(abs(pos.latitude_deg - 47.4) < 0.01 and abs(pos.absolute_altitude_m - 1000) < 20,
              f"position {pos.latitude_deg:.5f}, {pos.longitude_deg:.5f}, "
              f"{pos.absolute_altitude_m:.0f} m")
        await asyncio.sleep(1.0)
        check(await asyncio.wait_for(tel.armed(), 10), "armed (air start)")
        check(await asyncio.wait_for(tel.in_air(), 10), "in air")
        version = await asyncio.wait_for(InfoAsync(system).get_version(), 10)
        check(version.flight_sw_minor == 1, f"AUTOPILOT_VERSION: {version}")
        act = ActionAsync(system)
        try:
            await act.arm()
            check(True, "Action.arm accepted")
        except Exception as err:
            check(False, f"Action.arm: {err}")
        for name, call, expect in (("disarm", act.disarm, "DENIED"),
                                   ("takeoff", act.takeoff, "UNSUPPORTED")):
            try:
                await call()
                check(False, f"Action.{name} should be refused")
            except Exception as err:
                check(expect in str(err), f"Action.{name} refused: {err}")
        off = OffboardAsync(system)
        await off.set_attitude(Attitude(30.0, 3.0, 0.0, 0.6))
        await off.start()
        await asyncio.sleep(4.0)
        att = await asyncio.wait_for(tel.attitude_euler(), 10)
        check(abs(att.roll_deg - 30.0) < 3.0, f"Offboard attitude: roll {att.roll_deg:.1f}°")
        await off.stop()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rdv", default=str(REPO / ".venv" / "bin" / "rdv"))
    args = ap.parse_args()
    port = free_port()
    bridge = subprocess.Popen([args.rdv, "uav-bridge", "--swarm", "interop", "--id", "17",
                               "--mavlink", f"udpout:127.0.0.1:{port}", "--lat", "47.4",
                               "--lon", "8.5", "--alt-m", "1000"],
                              start_new_session=True, stderr=subprocess.PIPE, text=True)
    try:
        asyncio.run(session(port))
    finally:
        os.killpg(bridge.pid, signal.SIGTERM)
        _, err = bridge.communicate(timeout=10)
        print("     " + err.strip().splitlines()[-1])
    print(f"{len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
