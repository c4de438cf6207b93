"""Child processes of a launcher: spawned, their output forwarded, torn down.

:class:`Supervisor` starts each child in a process group of its own (so a signal to the
group reaches whatever the child starts in turn, and one child can be stopped alone),
with ``RDV_PARENT_PID`` set so that it exits by itself if the launcher dies. A child's
output is forwarded line by line, each line prefixed with the child's name, to
``on_line`` (a reader thread per stream), or written to ``<log_dir>/<name>.log``. With
``on_stdout`` the two streams stay apart: a child's logs (stderr) go to ``on_line``, its
results (stdout) to ``on_stdout``, so a launcher can show the one and keep the other for
``-v``; without it they are one stream. :meth:`Supervisor.teardown` sends SIGTERM to every group,
waits (calling ``wait_hook`` meanwhile, if given, else polling), sends SIGKILL to what is
left and reaps them all, so that nothing outlives the launcher. The wait is ``term_s``
wall seconds, or TERM_PER_CHILD_S per running child if that is longer: the children stop
at once and contend for the CPU (an agent process takes about 0.2 s of it to close its
session and exit; thirty of them on this project's 2 cores, over 3 s).

``rdv up`` runs its hub router, its monitor and the swarm under three supervisors (torn
down in that order's reverse); the integration tests run theirs under one
(``tests/integration/swarm_support.py``).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from rdv.comms.proc import PARENT_ENV

__all__ = ["TEARDOWN_TERM_S", "TERM_PER_CHILD_S", "Child", "Supervisor"]

TEARDOWN_TERM_S = 3.0
TERM_PER_CHILD_S = 0.15


@dataclass
class Child:
    """One child process: its name, the agent ids it runs, the process, its log."""

    name: str
    ids: tuple[int, ...]
    proc: subprocess.Popen
    log_path: Path | None = None
    readers: list[threading.Thread] = field(default_factory=list)

    @property
    def pgid(self) -> int:
        return self.proc.pid           # the leader of a group of its own

    @property
    def running(self) -> bool:
        return self.proc.poll() is None


class Supervisor:
    """A launcher's children (see the module docstring)."""

    def __init__(self, on_line: Callable[[str], None] | None = None, *,
                 on_stdout: Callable[[str], None] | None = None,
                 log_dir: Path | None = None, cwd: Path | None = None,
                 term_s: float = TEARDOWN_TERM_S) -> None:
        self.on_line = on_line
        self.on_stdout = on_stdout
        self.log_dir = log_dir
        self.cwd = cwd
        self.term_s = term_s
        self.children: list[Child] = []

    # ------------------------------------------------------------------ starting
    def spawn(self, name: str, argv: Sequence[str], ids: tuple[int, ...] = ()) -> Child:
        env = dict(os.environ, PYTHONUNBUFFERED="1", **{PARENT_ENV: str(os.getpid())})
        kwargs: dict[str, Any] = dict(stdin=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                                      env=env, cwd=self.cwd, process_group=0)
        log_path = None
        if self.log_dir is not None:
            log_path = self.log_dir / f"{name.replace(' ', '_')}.log"
            with log_path.open("w") as f:
                proc = subprocess.Popen(list(argv), stdout=f, **kwargs)
        else:
            if self.on_stdout is not None:
                kwargs["stderr"] = subprocess.PIPE
            proc = subprocess.Popen(list(argv), stdout=subprocess.PIPE, text=True, bufsize=1,
                                    errors="replace", **kwargs)
        child = Child(name, tuple(ids), proc, log_path)
        if self.log_dir is None:
            streams = [(proc.stdout, self.on_stdout or self.on_line)]
            if self.on_stdout is not None:
                streams.append((proc.stderr, self.on_line))
            for stream, sink in streams:
                reader = threading.Thread(target=self._forward, args=(child, stream, sink),
                                          daemon=True)
                reader.start()
                child.readers.append(reader)
        self.children.append(child)
        return child

    @staticmethod
    def _forward(child: Child, stream: TextIO | None,
                 sink: Callable[[str], None] | None) -> None:
        if stream is None:
            return
        for line in stream:
            if sink is not None:
                sink(f"[{child.name}] {line.rstrip()}")

    # ------------------------------------------------------------------ looking
    def child(self, name: str) -> Child:
        """The latest child started under ``name`` (one may be started again)."""
        for c in reversed(self.children):
            if c.name == name:
                return c
        raise KeyError(name)

    def running(self) -> list[Child]:
        return [c for c in self.children if c.running]

    def running_ids(self) -> set[int]:
        return {i for c in self.running() for i in c.ids}

    def exited(self) -> str:
        """Why the group is gone ("the router exited (status 2)") if every child it
        started has exited, else "" (also when it started none)."""
        if not self.children or self.running():
            return ""
        c = self.children[0]
        return f"the {c.name} exited (status {c.proc.returncode})"

    def exit_codes(self) -> dict[str, int | None]:
        return {c.name: c.proc.returncode for c in self.children}

    def log(self, name: str) -> str:
        """What a child logged so far (children with a ``log_dir`` only)."""
        path = self.child(name).log_path
        return path.read_text(errors="replace") if path is not None and path.exists() else ""

    def left_behind(self) -> list[str]:
        """The children whose process group still has a process in it."""
        left = []
        for c in self.children:
            try:
                os.killpg(c.pgid, 0)
                left.append(c.name)
            except (ProcessLookupError, PermissionError):
                pass
        return left

    # ------------------------------------------------------------------ stopping
    def signal(self, name: str, sig: int) -> None:
        """Signal one child's process group."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.child(name).pgid, sig)

    def signal_all(self, sig: int) -> None:
        for c in self.children:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(c.pgid, sig)

    def teardown(self, wait_hook: Callable[[float], Any] | None = None) -> dict[str, int | None]:
        """SIGTERM every group, wait (see the module docstring), SIGKILL what is left;
        reap all. Returns each child's exit status."""
        grace = max(self.term_s, TERM_PER_CHILD_S * len(self.running()))
        self.signal_all(signal.SIGTERM)
        deadline = time.monotonic() + grace
        while self.running() and time.monotonic() < deadline:
            if wait_hook is not None:
                wait_hook(0.05)
            else:
                time.sleep(0.05)   # polling for exit, bounded by the deadline
        # Every group gets a SIGKILL: a child gone, something it started may not be.
        self.signal_all(signal.SIGKILL)
        for c in self.children:
            with contextlib.suppress(subprocess.TimeoutExpired):
                c.proc.wait(timeout=2.0)
        for c in self.children:
            for reader in c.readers:
                reader.join(timeout=1.0)
        return self.exit_codes()
