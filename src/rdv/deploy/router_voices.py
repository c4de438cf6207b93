"""The router says who speaks with two voices (:mod:`rdv.comms.voices`).

:class:`RouterVoices` runs inside ``rdv router`` (a secure one: without certificates
there are no names to count). It follows the sessions linked to the router and the
common name of the certificate each presented (:meth:`rdv.comms.session.Bus.subscribe_links`),
and publishes a :class:`rdv.comms.messages.Voices` on ``router/voices`` whenever the
agents that two or more sessions speak for change, and once per wall second (so a
process that joins later learns within a second, and a lost message is repaired). Its
time stamp is the world clock's time as last heard. No certificate may write that key
(the access control grants it to none); the router's own session's puts reach every
reader.
"""

from __future__ import annotations

import logging
import time

from rdv.comms import keys
from rdv.comms.inbox import Inbox
from rdv.comms.messages import ROUTER_ID, Clock, Voices
from rdv.comms.outbox import Outbox
from rdv.comms.session import Bus
from rdv.comms.voices import SessionVoices

__all__ = ["PERIOD_S", "RouterVoices"]

PERIOD_S = 1.0          # wall s between two publications when nothing changes
log = logging.getLogger("rdv.router")


class RouterVoices:
    """The router's publisher of :class:`Voices` (see the module docstring); call
    :meth:`tick` from the router's loop at least every PERIOD_S."""

    def __init__(self, bus: Bus, swarm: str, inbox: Inbox) -> None:
        self.view = SessionVoices(swarm)
        self.t = 0.0
        self._seq = 0
        self._due = 0.0
        self._pub = bus.publisher(keys.router_voices(swarm))
        self._outbox = Outbox(log.error)
        bus.subscribe(keys.clock(swarm), inbox.messages(Clock, self._on_clock))
        queued = inbox.raw(lambda zid, event: self._on_link(zid, *event))
        bus.subscribe_links(lambda zid, common_name, opened: queued(zid, (common_name, opened)))

    def _on_clock(self, key: str, c: Clock) -> None:
        self.t = c.t

    def _on_link(self, zid: str, common_name: str | None, opened: bool) -> None:
        if self.view.link(zid, common_name, opened):
            conflicted = self.view.conflicted()
            if conflicted:
                log.warning("two voices: %s", ", ".join(
                    f"agent {i} ({n} sessions with its certificate)"
                    for i, n in conflicted.items()))
            else:
                log.warning("one voice per agent again")
            self._due = 0.0                      # say it now

    def tick(self) -> None:
        """Publish the current view if it changed or a period has passed."""
        now = time.monotonic()
        if now < self._due:
            return
        self._due = now + PERIOD_S
        conflicted = self.view.conflicted()
        self._outbox.send(self._pub, Voices(
            src=ROUTER_ID, seq=self._seq, t=self.t, conflicted=tuple(conflicted),
            sessions=tuple(conflicted.values())))
        self._seq += 1
