"""Process plumbing shared by every ``rdv`` process (no Zenoh, no numpy).

* :class:`CountLog`: count a recurring problem, log it at the 1st, 10th, 100th, ...;
* :func:`parent_alive` / :func:`parent_pid_from_env` / :class:`ParentWatch`: children of
  ``rdv up`` (and of the test suite) exit when their launcher is gone
  (``RDV_PARENT_PID``), so a killed launcher leaves no orphans;
* :func:`has_display`: whether a viewer window can open here;

A process's inbox, its stop signals and its parent check are :class:`rdv.comms.inbox.Inbox`.
"""

from __future__ import annotations

import logging
import os
import sys

__all__ = ["PARENT_ENV", "CountLog", "ParentWatch", "has_display", "parent_alive",
           "parent_pid_from_env"]

PARENT_ENV = "RDV_PARENT_PID"


class CountLog:
    """Count a recurring problem; log it at the 1st, 10th, 100th, ... occurrence.

    ``message`` is a logging format whose last two arguments are the count so far and
    the detail given to the call."""

    def __init__(self, logger: logging.Logger, message: str, *args: object) -> None:
        self.logger = logger
        self.message = message
        self.args = args
        self.count = 0
        self._next_logged = 1

    def __call__(self, detail: object) -> None:
        self.count += 1
        if self.count == self._next_logged:
            self._next_logged *= 10
            self.logger.warning(self.message, *self.args, self.count, detail)


def parent_pid_from_env() -> int | None:
    value = os.environ.get(PARENT_ENV, "")
    return int(value) if value.isdigit() else None


def _ppid_of(pid: int) -> int | None:
    """The parent of process ``pid`` (Linux's /proc; None where it cannot be read)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
        return int(stat[stat.rindex(b")") + 2:].split()[1])   # after "pid (comm) state"
    except (OSError, ValueError, IndexError):
        return None


def parent_alive(parent_pid: int | None) -> bool:
    """Whether the launcher ``parent_pid`` (None: none) is still this process's parent or
    an ancestor of it: a process a launcher started through another (a test's helper, a
    shell) counts its launcher alive while the chain between them holds. Once the
    launcher is gone, its orphans are re-parented (to init or a subreaper), so a reused
    pid elsewhere can never be mistaken for it."""
    if parent_pid is None:
        return True
    pid = os.getppid()
    for _ in range(64):                 # a chain this deep is not a launcher's
        if pid == parent_pid:
            return True
        if pid <= 1 or sys.platform != "linux":
            return False
        up = _ppid_of(pid)
        if up is None or up == pid:
            return False
        pid = up
    return False


class ParentWatch:
    """:func:`parent_alive` checked at most every ``every_wall_s`` (for a busy loop)."""

    def __init__(self, parent_pid: int | None, every_wall_s: float = 0.5) -> None:
        self.parent_pid = parent_pid
        self.every_wall_s = every_wall_s
        self._next = 0.0
        self._alive = True

    def alive(self) -> bool:
        import time

        now = time.monotonic()
        if self._alive and now >= self._next:
            self._next = now + self.every_wall_s
            self._alive = parent_alive(self.parent_pid)
        return self._alive



def has_display() -> bool:
    """Whether a local viewer window can open (X11/Wayland on Linux; macOS, Windows)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
