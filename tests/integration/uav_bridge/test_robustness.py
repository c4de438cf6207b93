"""Hostile input against a real bridge: malformed bytes crash nothing; signing holds."""

from __future__ import annotations

import math
import socket
from pathlib import Path

import numpy as np
import pytest
from uav_support import bridge, free_udp_port

from rdv.mavlink.io import MavEndpoint
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.link import CommandTimeout, VehicleLink

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]

KEY_HEX = "5f" * 16 + "a3" * 16
KEY = bytes.fromhex(KEY_HEX)


def hostile_datagrams(sender: MavEndpoint, sysid: int) -> list[bytes]:
    """Malformed MAVLink of every kind we can think of, plus well-formed nonsense."""
    rng = np.random.default_rng(1234)
    mav = sender.mav
    good = mav.command_long_encode(sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)
    out = [bytes(rng.integers(0, 256, size=int(n), dtype=np.uint8))
           for n in rng.integers(1, 400, size=150)]
    out += [good[:k] for k in range(1, len(good))]                 # every truncation
    flipped = bytearray(good)
    flipped[-2] ^= 0x5A
    out.append(bytes(flipped))                                     # bad CRC
    huge = bytearray(good)
    huge[1] = 255                                                  # length lies
    out.append(bytes(huge))
    incompat = bytearray(good)
    incompat[2] = 0x80                                             # unknown incompat flag
    out.append(bytes(incompat))
    unknown = bytearray(good)
    unknown[7:10] = (0x99, 0x99, 0x00)                             # unknown message id
    out.append(bytes(unknown))
    out.append(b"\xfd" * 1000)
    out.append(b"\xfe" * 1000)
    out.append(b"\x00" * 60000)                                    # near the UDP maximum
    out.append(good + b"\xff" * 5)                                 # good packet + tail
    # Well-formed messages with hostile values: NaN/inf parameters, absurd ids, text.
    nan, inf = math.nan, math.inf
    for m in (
        mav.command_long_encode(sysid, 1, 400, 0, nan, nan, nan, nan, nan, nan, nan),
        mav.command_long_encode(sysid, 1, 176, 0, 1, inf, 0, 0, 0, 0, 0),
        mav.command_long_encode(sysid, 1, 511, 0, 1e30, -1e30, 0, 0, 0, 0, 0),
        mav.command_long_encode(sysid, 1, 512, 0, -7, 0, 0, 0, 0, 0, 0),
        mav.command_long_encode(sysid, 1, 178, 0, 0, nan, 0, 0, 0, 0, 0),
        mav.command_int_encode(sysid, 1, 99, 400, 0, 0, 1, 0, 0, 0, 2**31 - 1, -2**31, nan),
        mav.set_mode_encode(sysid, 255, 2**32 - 1),
        mav.set_attitude_target_encode(0, sysid, 1, 0, (nan, nan, nan, nan), inf, inf, inf,
                                       nan),
        mav.set_position_target_local_ned_encode(0, sysid, 1, 255, 0xFFFF, nan, nan, nan, inf,
                                                 -inf, nan, nan, nan, nan, nan, nan),
        mav.param_request_read_encode(sysid, 1, b"\xff\xfe\x00junk", 30000),
        mav.param_set_encode(sysid, 1, b"NOPE", nan, 200),
        mav.mission_count_encode(sysid, 1, 65535, 255),
        mav.statustext_encode(6, b"\xff" * 50),
        mav.request_data_stream_encode(sysid, 1, 0, 65535, 1),
    ):
        out.append(m.pack(mav))
    return out


def test_malformed_input_crashes_nothing(tmp_path: Path) -> None:
    port = free_udp_port()
    sysid = 11
    with bridge(tmp_path, "--mavlink", f"udpin:127.0.0.1:{port}", "--speed", "5",
                sysid=sysid) as b:
        link = VehicleLink(f"udpout:127.0.0.1:{port}")
        try:
            assert link.wait_heartbeat(20) == sysid
            assert link.set_mode("GUIDED") == mv.MAV_RESULT_ACCEPTED   # setpoint handlers live
            hostile = hostile_datagrams(link.endpoint, sysid)
            raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                for _ in range(3):
                    for i in range(0, len(hostile), 25):
                        for data in hostile[i:i + 25]:
                            raw.sendto(data, ("127.0.0.1", port))
                        # Barrier: the ACK to this command, sent after the chunk, means the
                        # bridge has read everything queued before it (one socket, in
                        # order); small chunks keep the kernel's receive buffer from
                        # overflowing, so every datagram really reaches the bridge.
                        assert link.request_message("HEARTBEAT") == mv.MAV_RESULT_ACCEPTED
            finally:
                raw.close()
            # Still alive, still flying, still answering commands.
            assert b.alive()
            assert link.arm() == mv.MAV_RESULT_ACCEPTED
            assert link.command(mv.MAV_CMD_NAV_TAKEOFF) == mv.MAV_RESULT_FAILED   # no quadplane
            assert link.wait_for(lambda t: t.vehicle_time_s is not None, 5.0)
            # The vehicle reports the garbage it dropped (SYS_STATUS.errors_comm) and what
            # it ignored (errors_count3: the NaN set-points, among others).
            assert link.wait_for(lambda t: link.last_message["SYS_STATUS"].errors_comm > 100,
                                 5.0)
            assert link.last_message["SYS_STATUS"].errors_count3 >= 6
            alt = link.telemetry.alt_m
            assert alt is not None and abs(alt - 1000.0) < 50.0
        finally:
            link.close()
        code, err, stats = b.stop()
    assert code == 0, err
    assert "Traceback" not in err
    assert stats is not None
    lk, vc = stats["link"], stats["vehicle"]
    assert lk["bad_data"] + lk["truncated"] > 3 * 150
    assert lk["unknown_messages"] >= 3
    assert vc["handler_errors"] == 0
    assert vc["ignored_total"] >= 6           # the NaN/inf set-points, three times each


def test_signing_rejects_unsigned_and_wrong_key(tmp_path: Path) -> None:
    port = free_udp_port()
    sysid = 12
    with bridge(tmp_path, "--mavlink", f"udpin:127.0.0.1:{port}", "--speed", "5",
                "--signing-key", KEY_HEX, sysid=sysid) as b:
        signed = VehicleLink(f"udpout:127.0.0.1:{port}", signing_key=KEY)
        unsigned = VehicleLink(f"udpout:127.0.0.1:{port}", source_system=254)
        wrong = VehicleLink(f"udpout:127.0.0.1:{port}", source_system=253,
                            signing_key=bytes(32))
        try:
            assert signed.wait_heartbeat(20) == sysid
            hb = signed.last_message["HEARTBEAT"]
            assert hb._signed                             # the vehicle signs what it sends
            # Strangers are never answered: the vehicle learns its peer only from
            # packets that pass the signature check.
            for stranger in (unsigned, wrong):
                with pytest.raises(TimeoutError):
                    stranger.wait_heartbeat(1.0)
                stranger.target_system = sysid            # try anyway
                with pytest.raises(CommandTimeout):
                    stranger.command(mv.MAV_CMD_DO_SET_MODE, 1, 15, timeout_s=0.3, retries=2)
            # Nothing they sent took effect, and the vehicle counted it.
            assert signed.wait_for(lambda t: t.mode_name == "FBWB" and t.vehicle_time_s
                                   is not None, 5.0)
            assert signed.wait_for(
                lambda t: signed.last_message["SYS_STATUS"].errors_comm >= 4, 5.0)
            # The lock-out attack: the keyed link's own ids and link id, a time stamp of
            # 2^48 − 1 and a signature that does not verify. It changes nothing.
            ep = signed.endpoint
            saved = ep.mav.signing.timestamp
            ep.mav.signing.timestamp = 2**48 - 1
            forged = bytearray(ep.mav.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(ep.mav))
            ep.mav.signing.timestamp = saved
            forged[-1] ^= 0xFF
            raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                raw.sendto(bytes(forged), ("127.0.0.1", port))
            finally:
                raw.close()
            # The keyed link commands normally.
            assert signed.set_mode("GUIDED") == mv.MAV_RESULT_ACCEPTED
            assert signed.wait_for(lambda t: t.mode_name == "GUIDED", 5.0)
            assert signed.set_mode("LOITER") == mv.MAV_RESULT_ACCEPTED
        finally:
            for link in (signed, unsigned, wrong):
                link.close()
        code, err, stats = b.stop()
    assert code == 0, err
    assert stats is not None
    assert stats["link"]["unsigned_rejected"] >= 3
    assert stats["link"]["bad_signature"] >= 4           # the forged one too
    assert stats["vehicle"]["commands_accepted"] >= 2
    assert stats["final"]["mode"] == 12                   # LOITER: not locked out


def test_a_bridge_stops_when_its_launcher_dies(tmp_path: Path) -> None:
    """A bridge started by a launcher (``RDV_PARENT_PID``, as rdv up and the test suite
    set it) exits by itself, with its report, once the launcher is killed: no orphaned
    aircraft flying on."""
    import os
    import signal
    import subprocess
    import sys
    import time

    launcher = subprocess.Popen(
        [sys.executable, "-c",
         "import os, subprocess, sys, time\n"
         "env = dict(os.environ, RDV_PARENT_PID=str(os.getpid()))\n"
         "p = subprocess.Popen([sys.executable, '-m', 'rdv', 'uav-bridge', '--swarm', "
         "'orphan', '--id', '5', '--mavlink', 'udpin:127.0.0.1:0', '--speed', '1', "
         "'--backend', 'pointmass'], env=env, stderr=subprocess.PIPE, text=True)\n"
         "print(p.pid, flush=True)\n"
         "print(p.stderr.readline(), end='', flush=True)\n"
         "time.sleep(300)\n"],
        stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        pid = int(launcher.stdout.readline())
        assert "rdv uav-bridge: system 5" in launcher.stdout.readline()   # it is up
        launcher.kill()
        launcher.wait(timeout=10)
        deadline = time.monotonic() + 30
        while True:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            assert time.monotonic() < deadline, "the bridge outlived its launcher"
            time.sleep(0.1)   # polling for its exit, bounded by the deadline
    finally:
        launcher.kill()
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, UnboundLocalError):
            pass
