"""Process plumbing shared by every ``rdv`` process (no Zenoh, no numpy).

* :class:`CountLog`: count a recurring problem, log it at the 1st, 10th, 100th, ...;
* :func:`parent_alive` / :func:`parent_pid_from_env`: children of ``rdv up`` exit when
  their launcher is gone (``RDV_PARENT_PID``), so a killed launcher leaves no orphans;
* :func:`has_display`: whether a viewer window can open here;

A process's inbox, its stop signals and its parent check are :class:`rdv.comms.inbox.Inbox`.
"""

from __future__ import annotations

import logging
import os
import sys

__all__ = ["PARENT_ENV", "CountLog", "has_display", "parent_alive", "parent_pid_from_env"]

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


def parent_alive(parent_pid: int | None) -> bool:
    return parent_pid is None or os.getppid() == parent_pid



def has_display() -> bool:
    """Whether a local viewer window can open (X11/Wayland on Linux; macOS, Windows)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
