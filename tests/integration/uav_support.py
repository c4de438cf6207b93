"""Process helpers for the uav_bridge integration tests (not a test module).

Bridges run as real ``rdv uav-bridge`` processes in their own session; they are stopped
by signalling the process group, and every wait has a deadline.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rdv.deploy.up import free_udp_port  # noqa: F401  (re-exported for the UAV tests)

REPO = Path(__file__).resolve().parents[2]


@dataclass
class BridgeProcess:
    proc: subprocess.Popen[str]
    stats_path: Path

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 10.0) -> tuple[int, str, dict[str, Any] | None]:
        """SIGTERM the group, wait; returns (exit status, stderr, stats JSON or None)."""
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            _, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            _, err = self.proc.communicate(timeout=5.0)
        stats = json.loads(self.stats_path.read_text()) if self.stats_path.exists() else None
        return self.proc.returncode, err, stats


@contextlib.contextmanager
def bridge(tmp_path: Path, *args: str, sysid: int = 42, swarm: str = "test"
           ) -> Iterator[BridgeProcess]:
    """Start ``rdv uav-bridge --swarm SWARM --id SYSID ARGS...``; always stopped after."""
    stats = tmp_path / f"bridge-{sysid}-{time.monotonic_ns()}.json"
    cmd = [sys.executable, "-m", "rdv", "uav-bridge", "--swarm", swarm, "--id",
           str(sysid), "--stats-json", str(stats), *args]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "PYTHONPATH": str(REPO / "src")})
    bp = BridgeProcess(proc, stats)
    try:
        yield bp
    finally:
        if bp.alive():
            bp.stop()


def wait_until(pred: Callable[[], bool], timeout_s: float, step: Callable[[], Any]) -> bool:
    """Call ``step`` until ``pred()`` holds or the wall deadline passes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        step()
        if pred():
            return True
    return False
