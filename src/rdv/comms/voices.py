"""One identity, one voice: telling when two sessions speak for one agent (pure: no I/O).

A thief holding agent *i*'s certificate can open a second session beside the real agent
and speak on *i*'s keys: its beacons, stamped a little ahead, win over the genuine ones
at every receiver, and the swarm follows the thief. The access control lets only *i*'s
certificate write *i*'s keys, so any second voice on them is a second session presenting
that certificate. Two signals tell it, each robust on its own:

* **The router's sessions** (:class:`SessionVoices`, run by ``rdv router``). Every
  session of a secure swarm is linked to the router, which sees the common name of the
  certificate each presented (Zenoh's link ``auth_identifier``). Two sessions with one
  agent certificate are two voices, however quietly the second speaks; the router says
  so on its own key (:func:`rdv.comms.keys.router_voices`, a
  :class:`rdv.comms.messages.Voices` on every change and once per second), which no
  certificate may write. It ends when one session is left. What the receivers cannot
  see: Zenoh (1.10.2, through a router) delivers one liveliness PUT for two tokens of
  one key and a DELETE only when the last goes, so a second token is invisible to them.
* **The beacon sequence** (:class:`VoiceWatch`, run by every agent). One session's
  messages on one key arrive in order (one link, one queue), so a sender's sequence
  numbers only grow. Two interleaved streams cannot look like one: the genuine agent
  numbers its beacons 0, 1, 2, ..., and any message put between its n and n + 1 must
  carry a number ≤ n or make n + 1 go back. So every interleaved message shows as a
  *back step*, a number not above the newest, at the rate of the slower voice. A
  restarted agent (after its token went away its state is forgotten; or, with the token
  still up, one back step that the next number confirms as a restart,
  :func:`rdv.agent.core.sequence_gap`) gives at most one. Two back steps within
  ``window_s`` (sim seconds) are two voices; the conflict ends ``window_s`` after the
  last one. It works without a router (``--insecure``, ``--topology mesh``) and across
  routers, where no router sees both sessions.

While an agent is conflicted its neighbours forget what they hold of it and ignore its
beacons (the guidance does not follow it), until one voice remains: which voice is the
real one cannot be told from the messages, so neither is followed.
"""

from __future__ import annotations

from collections.abc import Iterable

from rdv.comms.identity import Identity
from rdv.comms.keys import format_ids
from rdv.comms.messages import AgentStatus, Voices

__all__ = ["VOICE_WINDOW_S", "ConflictLog", "SessionVoices", "VoiceWatch"]

VOICE_WINDOW_S = 10.0     # sim s: two back steps within it are two voices; quiet ends it


class SessionVoices:
    """The router's view of swarm ``swarm``: each session linked to it (by zid) and the
    agent ids its certificate names. :meth:`conflicted` gives the agents that two or
    more sessions speak for."""

    def __init__(self, swarm: str) -> None:
        self.swarm = swarm
        self._sessions: dict[str, tuple[int, ...]] = {}     # zid -> the ids it speaks for

    def link(self, zid: str, common_name: str | None, opened: bool) -> bool:
        """Session ``zid``'s link (its certificate's ``common_name``) opened or closed
        (one link per session, Zenoh's default); True if the conflicted agents changed.
        Certificates other than this swarm's agents' speak for no agent."""
        before = self.conflicted()
        if opened:
            self._sessions[zid] = self._agent_ids(common_name)
        else:
            self._sessions.pop(zid, None)
        return self.conflicted() != before

    def _agent_ids(self, common_name: str | None) -> tuple[int, ...]:
        try:
            ident = Identity.from_common_name(common_name or "")
        except ValueError:
            return ()
        return ident.agent_ids if ident.swarm == self.swarm else ()

    def conflicted(self) -> dict[int, int]:
        """{agent id: sessions presenting its certificate} for every id with two or more."""
        count: dict[int, int] = {}
        for ids in self._sessions.values():
            for i in ids:
                count[i] = count.get(i, 0) + 1
        return {i: n for i, n in sorted(count.items()) if n >= 2}


class VoiceWatch:
    """A receiver's view: which senders speak with two voices now, by either signal.

    :meth:`back_step` records one beacon sequence going back (at sim time ``now_t``);
    :meth:`router_report` takes the router's latest :class:`~rdv.comms.messages.Voices`;
    :meth:`expire` ends the sequence conflicts that have been quiet for ``window_s``;
    :meth:`depart` forgets a sender whose liveliness token went away. Each returns the
    senders whose conflict began (or ended), for the caller to act on once.
    """

    def __init__(self, window_s: float = VOICE_WINDOW_S) -> None:
        if not window_s > 0.0:
            raise ValueError(f"window_s must be > 0, got {window_s!r}")
        self.window_s = float(window_s)
        self._last_back: dict[int, float] = {}      # sender -> its latest back step
        self._by_sequence: dict[int, float] = {}    # conflicted sender -> latest evidence
        self._by_router: frozenset[int] = frozenset()

    @property
    def conflicted(self) -> frozenset[int]:
        return self._by_router | self._by_sequence.keys()

    def __contains__(self, src: int) -> bool:
        return src in self._by_router or src in self._by_sequence

    def signals(self, src: int) -> tuple[str, ...]:
        """Which signals say ``src`` is conflicted: "router", "sequence"."""
        return tuple(name for name, held in (("router", src in self._by_router),
                                             ("sequence", src in self._by_sequence)) if held)

    def back_step(self, src: int, now_t: float) -> bool:
        """Sender ``src``'s beacon sequence went back at ``now_t``; True if that makes it
        conflicted (it was not before)."""
        was = src in self
        last = self._last_back.get(src)
        self._last_back[src] = now_t
        if src in self._by_sequence or (last is not None and now_t - last <= self.window_s):
            self._by_sequence[src] = now_t
        return not was and src in self

    def router_report(self, ids: Iterable[int]) -> tuple[frozenset[int], frozenset[int]]:
        """The router's conflicted agents now: (began, ended) as conflicts of this view."""
        before = self.conflicted
        self._by_router = frozenset(ids)
        after = self.conflicted
        return after - before, before - after

    def expire(self, now_t: float) -> frozenset[int]:
        """End the sequence conflicts quiet since ``now_t − window_s``; the senders no
        longer conflicted."""
        before = self.conflicted
        limit = now_t - self.window_s
        for src in [s for s, t in self._by_sequence.items() if t < limit]:
            del self._by_sequence[src]
        for src in [s for s, t in self._last_back.items() if t < limit]:
            del self._last_back[src]
        return before - self.conflicted

    def depart(self, src: int) -> bool:
        """``src`` left (its token went away): its sequence evidence is forgotten (a new
        stream from it is one voice). True if that ended its conflict."""
        self._last_back.pop(src, None)
        ended = self._by_sequence.pop(src, None) is not None
        return ended and src not in self._by_router


class ConflictLog:
    """What an observer (``rdv up``, ``rdv status``, the monitor) knows of who speaks with
    two voices: the router's latest report (:meth:`router`) and each agent's latest
    status, which names the agents it ignores (:meth:`status`). :meth:`now` is the union;
    :meth:`update` (at sim time ``t``) keeps each conflict's first and last time and
    returns the agents whose conflict began and ended since the last call."""

    def __init__(self) -> None:
        self._router: dict[int, int] = {}                 # id -> sessions, as reported
        self._ignored_by: dict[int, frozenset[int]] = {}  # agent -> the ids it ignores
        self._current: frozenset[int] = frozenset()
        self.first_t: dict[int, float] = {}
        self.last_t: dict[int, float] = {}
        self.sessions: dict[int, int] = {}                # most sessions the router saw
        self.ignored_by: dict[int, set[int]] = {}         # every agent that ignored it

    def router(self, v: Voices) -> None:
        self._router = dict(zip(v.conflicted, v.sessions, strict=False))
        for i, n in self._router.items():
            self.sessions[i] = max(n, self.sessions.get(i, 0))

    def status(self, s: AgentStatus) -> None:
        self._ignored_by[s.src] = frozenset(() if s.final else s.conflicted)
        if s.src not in self._router:
            for i in s.conflicted:
                self.ignored_by.setdefault(i, set()).add(s.src)

    def now(self) -> frozenset[int]:
        """The agents conflicted now: by the router's word, or by the word of an agent the
        router does not name (a status on a conflicted agent's key may be the thief's)."""
        out = set(self._router)
        for src, ids in self._ignored_by.items():
            if src not in self._router:
                out |= ids
        return frozenset(out)

    def update(self, t: float) -> tuple[frozenset[int], frozenset[int]]:
        """(began, ended) since the last call, noting sim time ``t``."""
        now = self.now()
        began, ended = now - self._current, self._current - now
        self._current = now
        for i in now:
            self.first_t.setdefault(i, t)
            self.last_t[i] = t
        return began, ended

    def describe(self, i: int) -> str:
        """Who said agent ``i`` speaks with two voices, in words."""
        why = []
        if i in self.sessions:
            why.append(f"the router saw {self.sessions[i]} sessions with its certificate")
        if self.ignored_by.get(i):
            why.append(f"ignored by agents {format_ids(sorted(self.ignored_by[i]))}")
        return "; ".join(why) or "two voices"

    def to_json(self) -> list[dict[str, object]]:
        """Every agent that was ever conflicted: when, by whose word, and whether still."""
        return [{"id": i, "first_t_s": self.first_t[i], "last_t_s": self.last_t[i],
                 "now": i in self._current, "router_sessions": self.sessions.get(i),
                 "ignored_by": sorted(self.ignored_by.get(i, ())), "why": self.describe(i)}
                for i in sorted(self.first_t)]

