"""The companion link (rdv.mavlink.link.VehicleLink) on real ArduPlane 4.6.2 SITL, over
the transports a companion computer uses: TCP (SITL's SERIALn ports) and a serial line.

Each test has its own SITL instance (``sitl_support.Sitl``: a free instance number, its
own working directory, stopped by its process group).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import pytest
from pty_support import NullModem
from sitl_support import Sitl, requires_sitl

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink.io import MavEndpoint
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.link import VehicleLink, flies_arduplane

pytestmark = [pytest.mark.integration, requires_sitl]

HOME = (47.397742, 8.545594, 488.0, 90.0)


def poll_until(link: VehicleLink, pred: Callable[[], Any], timeout_s: float,
               *others: MavEndpoint) -> Any:
    """Poll ``link`` (and drain ``others``) until ``pred()`` is true or the wall deadline."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        link.poll(0.05)
        link.tick()
        for ep in others:
            ep.recv(0.0)
        got = pred()
        if got:
            return got
    return None


def version(msg: Any) -> tuple[int, int, int]:
    """AUTOPILOT_VERSION.flight_sw_version: major << 24 | minor << 16 | patch << 8 | type."""
    v = int(msg.flight_sw_version)
    return v >> 24 & 0xFF, v >> 16 & 0xFF, v >> 8 & 0xFF


def check_link(link: VehicleLink, sitl: Sitl, *others: MavEndpoint) -> None:
    """The HEARTBEAT of an ArduPlane with SITL's system id, AUTOPILOT_VERSION 4.6.2 on
    request, and GLOBAL_POSITION_INT at the rate asked, at home once it has its fix."""
    assert poll_until(link, lambda: link.target_system is not None
                      and link.telemetry.mode is not None, 60, *others), "no heartbeat"
    assert link.target_system == sitl.sysid and flies_arduplane(link.telemetry)
    assert link.request_message("AUTOPILOT_VERSION") == mv.MAV_RESULT_ACCEPTED
    assert poll_until(link, lambda: link.autopilot_version is not None, 10, *others)
    assert version(link.autopilot_version) == (4, 6, 2)
    assert link.set_message_interval("GLOBAL_POSITION_INT", 5.0) == mv.MAV_RESULT_ACCEPTED
    home = GeodeticPoint.from_degrees(*HOME[:3])
    fixed = poll_until(link, lambda: link.telemetry.lat_rad is not None and abs(
        link.telemetry.lat_rad - home.lat_rad) < 1e-5 and abs(
        link.telemetry.lon_rad - home.lon_rad) < 1e-5, 90, *others)
    assert fixed, f"no fix at home: {link.last_message.get('GLOBAL_POSITION_INT')}"


@pytest.mark.timeout(240)
def test_vehicle_link_over_tcp_to_sitl_and_back_after_its_reboot(tmp_path) -> None:
    """``tcp:`` to SERIAL0: the link's first answers; then the autopilot reboots (as
    MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN asks; SITL re-executes itself and closes every
    connection) and the link reconnects by itself and hears it again, booted anew."""
    with Sitl(tmp_path / "sitl", home=HOME) as sitl:
        link = VehicleLink(sitl.url(0))
        try:
            check_link(link, sitl)
            counters = link.endpoint.counters
            assert counters.connections == 1 and counters.dropped == 0
            booted_s = link.telemetry.vehicle_time_s
            assert link.command(mv.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1.0) == \
                mv.MAV_RESULT_ACCEPTED
            assert poll_until(link, lambda: counters.connection_losses >= 1, 30), \
                sitl.log[-2000:]
            again = poll_until(link, lambda: counters.connections >= 2 and (
                link.telemetry.vehicle_time_s or 1e9) < booted_s, 60)
            assert again, (counters, sitl.log[-2000:])
            assert poll_until(link, lambda: link.message_counts["HEARTBEAT"] >= 3, 20)
            assert sitl.proc is not None and sitl.proc.poll() is None
        finally:
            link.close()


@pytest.mark.timeout(240)
def test_vehicle_link_over_a_serial_line_to_sitl(tmp_path) -> None:
    """SITL's SERIAL1 on one end of a serial cable (``--serial1 uart:DEVICE:BAUD``, as a
    flight controller's TELEM port), the link on the other end at the same baud rate. A
    ground station takes SERIAL0 (SITL waits for it before its clock runs)."""
    with NullModem() as cable:
        fc_end, companion_end = cable.paths
        sitl = Sitl(tmp_path / "sitl", home=HOME,
                    extra_args=("--serial1", f"uart:{fc_end}:115200"))
        with sitl:
            gcs = MavEndpoint(sitl.url(0), source_system=255, source_component=190)
            link = VehicleLink(f"{companion_end},115200", source_system=254)
            try:
                check_link(link, sitl, gcs)
                counters = link.endpoint.counters
                assert counters.connections == 1 and counters.connection_losses == 0
                assert counters.messages > 20 and counters.dropped == 0, counters
                assert f"UART connection {fc_end}:115200" in sitl.log
            finally:
                link.close()
                gcs.close()
