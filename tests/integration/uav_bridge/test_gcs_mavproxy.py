"""A scripted MAVProxy session (PyPI ``MAVProxy``, headless, driven through its stdin)
against ``rdv uav-bridge`` in its ArduPlane personality, on both flight models.

The session does what an operator does: connect, the parameter download, mode changes
(LOITER, RTL, CRUISE), arm, ``guided`` to a point (DO_REPOSITION: GUIDED, flown), a
parameter fetch, the position shown. Every wait is on MAVProxy's output with a deadline.
MAVProxy prints prompts without a newline, so the driver matches the raw stream.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from uav_support import bridge, free_udp_port

pytestmark = [pytest.mark.integration, pytest.mark.timeout(150)]

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
SYSID = 21
LAT, LON, ALT = 47.4, 8.5, 1000.0


class MavProxy:
    """``mavproxy.py --master=... --no-state`` with stdin and stdout as pipes."""

    def __init__(self, master: str, home: Path) -> None:
        env = {**os.environ, "HOME": str(home), "PYTHONUNBUFFERED": "1"}
        env.pop("DISPLAY", None)
        self.proc = subprocess.Popen(
            [sys.executable, str(MAVPROXY), f"--master={master}", "--no-state",
             "--default-modules=link,param,arm,mode,cmdlong,misc,wp"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=home,
            env=env, start_new_session=True)
        self.text = ""
        self._pos = 0
        self._eof = False
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        while chunk := os.read(self.proc.stdout.fileno(), 65536):
            with self._cond:
                self.text += chunk.decode(errors="replace")
                self._cond.notify_all()
        with self._cond:
            self._eof = True
            self._cond.notify_all()

    def expect(self, pattern: str, timeout_s: float = 10.0) -> re.Match[str]:
        """The first match of ``pattern`` after the previous match."""
        rx, deadline = re.compile(pattern), time.monotonic() + timeout_s
        with self._cond:
            while not (m := rx.search(self.text, self._pos)):
                left = deadline - time.monotonic()
                if left <= 0 or self._eof:
                    raise AssertionError(f"no /{pattern}/ in MAVProxy's output; its last "
                                         f"words: {self.text[self._pos:][-600:]!r}")
                self._cond.wait(left)
            self._pos = m.end()
            return m

    def command(self, line: str, pattern: str, timeout_s: float = 10.0) -> re.Match[str]:
        assert self.proc.stdin is not None
        self.proc.stdin.write((line + "\n").encode())
        self.proc.stdin.flush()
        return self.expect(pattern, timeout_s)

    def close(self) -> None:
        """EOF on stdin is MAVProxy's clean stop; the group is killed if it lingers."""
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            self.proc.stdin.close()
            try:
                self.proc.wait(10.0)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10.0)
        self._reader.join(5.0)


@pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy is not installed (make test "
                    "installs it)")
@pytest.mark.parametrize("backend", ["pointmass", "jsbsim"])
def test_a_mavproxy_session_against_the_arduplane_bridge(tmp_path: Path, backend: str) -> None:
    port = free_udp_port()
    with bridge(tmp_path, "--mavlink", f"udpout:127.0.0.1:{port}", "--speed", "2",
                "--backend", backend, "--lat", str(LAT), "--lon", str(LON), "--alt-m", str(ALT),
                sysid=SYSID) as b:
        mp = MavProxy(f"udpin:127.0.0.1:{port}", tmp_path)
        try:
            mp.expect(rf"Detected vehicle {SYSID}:1", 30)
            mp.expect(r"Mode FBWB", 10)                 # from the first HEARTBEAT
            n = int(mp.expect(r"Received (\d+) parameters", 30).group(1))
            assert n >= 10
            for mode in ("LOITER", "RTL", "CRUISE"):
                assert mp.command(f"mode {mode}", r"DO_SET_MODE: (\w+)").group(1) == "ACCEPTED"
                mp.expect(rf"Mode {mode}", 10)          # confirmed by the HEARTBEAT
            assert mp.command("arm throttle",
                              r"COMPONENT_ARM_DISARM: (\w+)").group(1) == "ACCEPTED"
            # guided: DO_REPOSITION (frame: above home), which enters GUIDED itself
            goal_lat = LAT + 2000.0 / 111_195.0
            assert mp.command(f"guided {goal_lat:.6f} {LON} 50",
                              r"DO_REPOSITION: (\w+)").group(1) == "ACCEPTED"
            mp.expect(r"Mode GUIDED", 10)
            value = mp.command("param fetch WP_LOITER_RAD", r"WP_LOITER_RAD = (\S+)").group(1)
            assert float(value) == 400.0
            shown = mp.command("param show SYSID_THISMAV", r"SYSID_THISMAV\s+(\S+)").group(1)
            assert float(shown) == SYSID
            m = mp.command("status GLOBAL_POSITION_INT",
                           r"GLOBAL_POSITION_INT \{[^}]*lat : (-?\d+), lon : (-?\d+), "
                           r"alt : (-?\d+)")
            lat, lon, alt = (int(x) for x in m.groups())
            assert abs(lat / 1e7 - LAT) < 0.03 and abs(lon / 1e7 - LON) < 0.03
            assert abs(alt / 1000 - ALT) < 80
            # The aircraft heads for the point: MAVProxy shows the position every second
            # (its own repeat command) until it is 500 m nearer.
            d0 = (goal_lat - lat / 1e7) * 111_195.0
            mp.command("repeat add 1 status GLOBAL_POSITION_INT", r"GLOBAL_POSITION_INT \{")
            d1 = d0
            deadline = time.monotonic() + 60.0
            while d1 > d0 - 500.0 and time.monotonic() < deadline:
                m = mp.expect(r"GLOBAL_POSITION_INT \{[^}]*lat : (-?\d+), lon : (-?\d+)", 10)
                d1 = math.hypot((goal_lat - int(m.group(1)) / 1e7) * 111_195.0,
                                (LON - int(m.group(2)) / 1e7) * 75_000.0)
            assert d1 < d0 - 500.0, (d0, d1)
            assert "Traceback" not in mp.text
        finally:
            mp.close()
        assert b.alive()
        code, err, stats = b.stop()
    assert code == 0, err
    assert stats["vehicle"]["handler_errors"] == 0
    assert stats["final"]["mode"] == 15
