"""``rdv uav-bridge`` as a process: bad configuration is one line and exit status 2."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from uav_support import REPO, free_udp_port

pytestmark = [pytest.mark.integration, pytest.mark.timeout(30)]


def rdv(*args: str, timeout_s: float = 20.0, cwd: Path | None = None
        ) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rdv", "uav-bridge", *args],
                          capture_output=True, text=True, timeout=timeout_s, cwd=cwd,
                          env={**os.environ, "PYTHONPATH": str(REPO / "src")},
                          start_new_session=True)


@pytest.mark.parametrize("args, flag", [
    (["--id", "0", "--mavlink", "udpout:127.0.0.1:14550"], "--id"),
    (["--id", "1", "--mavlink", "serial:/dev/ttyS0:12345"], "--mavlink"),
    (["--id", "1", "--mavlink", "/dev/rdv-no-such-tty,921600"], "--mavlink"),
    (["--id", "1", "--mavlink", "/dev/null"], "--mavlink"),
    (["--id", "1", "--mavlink", "tcp:127.0.0.1"], "--mavlink"),
    (["--id", "1", "--mavlink", "udpout:127.0.0.1:14550", "--airspeed-mps", "5"],
     "--airspeed-mps"),
])
def test_config_errors_are_one_line(args: list[str], flag: str) -> None:
    r = rdv("--swarm", "t", *args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rdv uav-bridge: error: ") and flag in lines[0]


def test_untrimmable_start_is_a_config_error() -> None:
    """Full power cannot hold 68 m/s at 4000 m: JSBSim's trim fails, quietly."""
    r = rdv("--swarm", "t", "--id", "1", "--mavlink", "udpout:127.0.0.1:14550", "--alt-m",
            "4000", "--airspeed-mps", "68")
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--airspeed-mps" in lines[0] and "trim" in lines[0]


@pytest.mark.parametrize("mode, kind", [("udpin", socket.SOCK_DGRAM),
                                        ("tcpin", socket.SOCK_STREAM)])
def test_busy_listening_port_is_a_config_error(mode: str, kind: int) -> None:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        if kind == socket.SOCK_STREAM:
            s.listen()
        port = s.getsockname()[1]
        r = rdv("--swarm", "t", "--id", "1", "--mavlink", f"{mode}:127.0.0.1:{port}")
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "--mavlink" in r.stderr
    assert "Address already in use" in r.stderr


def test_runs_for_a_duration_and_reports(tmp_path: Path) -> None:
    stats = tmp_path / "s.json"
    r = rdv("--swarm", "t", "--id", "9", "--mavlink", f"udpout:127.0.0.1:{free_udp_port()}",
            "--speed", "0", "--duration", "30", "--stats-json", str(stats), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "30.0 s sim" in r.stderr
    assert stats.exists()
    assert not list(tmp_path.glob("*.csv"))          # JSBSim's c172x CSV output is off
