"""``rdv status --swarm NAME [--wait S] [--json [PATH|-]]``: who is alive, and their tables.

It asks Zenoh for the swarm's liveliness tokens (the world's and each agent's), then
listens to the agents' status messages until it has one from every alive agent (or
``--wait`` wall seconds pass) and prints one line per agent: table size (neighbours
heard), the neighbours used, and the beacon counters; and the agents that speak with two
voices (the router's word, once heard in a secure swarm, and the agents' own:
:mod:`rdv.comms.voices`). Exit 0 if the swarm was found.
"""

from __future__ import annotations

import argparse
import time

from rdv.comms import keys
from rdv.comms.config import ConfigError
from rdv.comms.inbox import Inbox
from rdv.comms.messages import AgentStatus, Clock, Metrics, Voices
from rdv.comms.output import check_output_path, write_json
from rdv.comms.receive import ClockFollower, Rejections, future_bound_s
from rdv.comms.session import Bus, add_session_arguments, identity_of, options_from_args
from rdv.comms.voices import ConflictLog

__all__ = ["FIND_S", "SETTLE_S", "add_arguments", "collect", "main"]

FIND_S = 15.0   # wall seconds to hear anything from the swarm before "not found"
SETTLE_S = 1.0  # wall seconds with no new agent before the alive set counts as complete


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--swarm", required=True)
    p.add_argument("--wait", type=float, default=5.0, metavar="S",
                   help="wall seconds to wait, once the swarm is heard, for every alive agent's "
                        f"status (default 5; the swarm itself is waited for up to {FIND_S:g} s)")
    p.add_argument("--json", nargs="?", const="-", default=None, metavar="PATH|-",
                   help="the JSON document instead of the table: on stdout (--json, or "
                        "--json -), or to PATH")
    add_session_arguments(p)


def collect(bus: Bus, swarm: str, wait_s: float, find_s: float = FIND_S) -> dict:
    """Alive agents, world presence, latest status per agent, latest clock and metrics,
    and what this tool refused (``rejected``: a :class:`~rdv.comms.receive.Rejections`).

    Presence comes from liveliness subscribers (with history), and from liveliness
    queries once the first message from the swarm has arrived: a query sent earlier, before
    this session has exchanged declarations with the swarm, would find nothing, and the
    subscriber's history can arrive after that first message. It returns once a message
    from the swarm has been heard (so declarations have arrived) and every alive agent's
    status is in, or ``wait_s`` wall seconds after the first message; a swarm that says
    nothing for ``find_s`` (at least ``wait_s``) wall seconds is reported as not found.
    Joining a mesh of peers can take seconds on a loaded machine, so the two waits are
    separate; and a newly joined peer hears only the peers it is linked to so far, so
    it asks again every 0.5 s until no new agent has appeared for SETTLE_S. Each message
    is checked as every receiver checks it (decoded, from its key's owner); the latest
    valid one per key is kept.
    """
    inbox = Inbox(stop_signals=False)
    view = _View(inbox.rejections)
    msgs, raw = inbox.messages, inbox.raw
    bus.subscribe(keys.statuses_all(swarm), msgs(AgentStatus, view.on_status))
    bus.subscribe(keys.clock(swarm), msgs(Clock, view.on_clock))
    bus.subscribe(keys.metrics(swarm), msgs(Metrics, view.on_metrics))
    bus.subscribe(keys.router_voices(swarm), msgs(Voices, view.on_voices))
    bus.subscribe_liveliness(keys.alive_all(swarm), raw(view.on_alive))
    bus.subscribe_liveliness(keys.world_alive(swarm), raw(view.on_world))
    deadline = time.monotonic() + max(wait_s, find_s)
    next_query: float | None = None
    alive, statuses = view.alive, view.statuses
    secure = bus.options.security is not None       # then the router says who is conflicted
    while time.monotonic() < deadline:
        now = time.monotonic()
        if next_query is not None and set(statuses) >= alive and (
                view.clock is not None or not view.world) and now >= view.settled_at and (
                view.router_heard or not secure):
            break
        inbox.drain(timeout_s=0.1)
        if not view.heard:
            continue
        if next_query is None:
            deadline = now + wait_s
            next_query = now
        if now >= next_query:
            # Declarations are being exchanged now that the swarm is heard: ask for the
            # tokens until none is new for SETTLE_S (the subscribers' history can come
            # later than the first message, and a flood of them can come first).
            next_query = now + 0.5
            found = {i for key in bus.alive_tokens(keys.alive_all(swarm))
                     if (i := keys.agent_id_from_key(key)) is not None}
            if not found <= alive:
                alive |= found
                view.settled_at = time.monotonic() + SETTLE_S
            if bus.alive_tokens(keys.world_alive(swarm)):
                view.world = True
    for st in statuses.values():
        view.voices.status(st)
    view.voices.update(view.clock.t if view.clock is not None else 0.0)
    return {"alive": sorted(alive), "world": view.world,
            "statuses": {i: s for i, s in statuses.items() if i in alive},
            "clock": view.clock, "metrics": view.metrics, "rejected": inbox.rejections,
            "conflicted": view.voices}


class _View:
    """What ``rdv status`` heard: the latest valid status per agent, clock and metrics,
    who is alive, whether the world is; ``heard``: any valid message from the swarm.

    Statuses and metrics stamped further ahead of the world's clock than a scenario's
    shortest future bound (:func:`rdv.comms.receive.future_bound_s`, with the world clock's
    own speed) are refused as every receiver refuses them: the holder of an agent's
    certificate could otherwise make that agent's row show a stamp of t = 1e9."""

    def __init__(self, reject: Rejections) -> None:
        self.reject = reject
        self.world_clock = ClockFollower(future_bound_s(0.0))
        self.alive: set[int] = set()
        self.statuses: dict[int, AgentStatus] = {}
        self._status_keys: dict[int, str] = {}
        self.world = self.heard = False
        self.clock: Clock | None = None
        self.metrics: Metrics | None = None
        self.settled_at = time.monotonic() + SETTLE_S
        self.voices = ConflictLog()
        self.router_heard = False

    def on_status(self, key: str, s: AgentStatus) -> None:
        if not self.world_clock.refuse_ahead(key, "status", s.t, self.reject):
            self.statuses[s.src] = s
            self._status_keys[s.src] = key
            self.heard = True

    def on_clock(self, key: str, c: Clock) -> None:
        if not self.world_clock.offer(c.t, c.speed):
            self.reject(key, "future", f"clock stamped t = {c.t:g} s")
            return
        if self.clock is None:
            # Statuses taken before the first clock could not be checked then.
            for i, s in list(self.statuses.items()):
                if self.world_clock.refuse_ahead(self._status_keys[i], "status", s.t,
                                                 self.reject):
                    del self.statuses[i]
        if self.clock is None or c.t >= self.clock.t:
            self.clock = c
        self.heard = True

    def on_metrics(self, key: str, m: Metrics) -> None:
        if not self.world_clock.refuse_ahead(key, "metrics", m.t, self.reject):
            self.metrics = m
            self.heard = True

    def on_voices(self, key: str, v: Voices) -> None:
        self.voices.router(v)
        self.router_heard = True

    def on_alive(self, key: str, up: bool) -> None:
        i = keys.agent_id_from_key(key)
        if i is not None:
            if up and i not in self.alive:
                self.settled_at = time.monotonic() + SETTLE_S
            (self.alive.add if up else self.alive.discard)(i)

    def on_world(self, key: str, up: bool) -> None:
        self.world = bool(up)


def main(args: argparse.Namespace) -> int:
    try:
        keys.check_swarm(args.swarm)
    except ValueError as err:
        raise ConfigError("--swarm", str(err)) from None
    if args.json is not None:
        check_output_path(args.json, "--json", stdout_ok=True)
    opts = options_from_args(args, identity_of("monitor", args.swarm), reader=True)
    with Bus(opts) as bus:
        info = collect(bus, args.swarm, args.wait)
    alive, statuses, clock = info["alive"], info["statuses"], info["clock"]
    metrics, own, voices = info["metrics"], info["rejected"], info["conflicted"]
    if args.json is not None:
        write_json({
            "swarm": args.swarm, "world": info["world"], "t": clock.t if clock else None,
            "alive": alive,
            "agents": {str(i): None if i not in statuses else {
                "t": statuses[i].t, "kind": statuses[i].kind, "table": list(statuses[i].table),
                "neighbours": list(statuses[i].neighbours), "sent": statuses[i].sent,
                "received": statuses[i].received, "dropped": statuses[i].dropped,
                "rejected": statuses[i].rejected,
                "rejected_by_reason": statuses[i].rejections.reasons(),
                "rejected_by_source": statuses[i].rejections.sources(),
                "missed_beacons": statuses[i].missed_beacons,
                "missed_odometry": statuses[i].missed_odometry,
                "stale_s": statuses[i].stale_s,
                "impairment": statuses[i].impairment.describe()} for i in alive},
            "world_rejected": None if metrics is None else {
                "by_reason": metrics.rejected.reasons(),
                "by_source": metrics.rejected.sources()},
            "bodies": None if metrics is None else {
                "failed": list(metrics.failed), "bounded": list(metrics.bounded),
                "world_unsent": metrics.unsent},
            "status_rejected": {"by_reason": own.by_reason, "by_source": own.by_source},
            "conflicted": [{k: c[k] for k in ("id", "router_sessions", "ignored_by", "why")}
                           for c in voices.to_json()]},
            args.json)
        return 0 if alive or info["world"] else 1
    if not alive and not info["world"]:
        print(f"rdv status: no swarm {args.swarm!r} found (no world, no agents)")
        return 1
    t = f"t = {clock.t:.2f} s" if clock else "no clock yet"
    print(f"swarm {args.swarm!r}: world {'up' if info['world'] else 'DOWN'} ({t}), "
          f"{len(alive)} agents alive")
    print(f"  {'id':>5} {'kind':<18} {'table':>5} {'used':<12} {'sent':>7} {'rx':>8} "
          f"{'dropped':>8} {'rejected':>8}  impairment")
    for i in alive:
        s = statuses.get(i)
        if s is None:
            print(f"  {i:>5} (no status within {args.wait:g} s)")
            continue
        used = ",".join(map(str, s.neighbours)) or "-"
        print(f"  {i:>5} {s.kind:<18} {len(s.table):>5} {used:<12} {s.sent:>7} {s.received:>8} "
              f"{s.dropped:>8} {s.rejected:>8}  {s.impairment.describe()}")
    for i in sorted(voices.now()):
        print(f"  agent {i} speaks with TWO VOICES ({voices.describe(i)}): its neighbours "
              "ignore it")
    if metrics is not None and (metrics.failed or metrics.bounded):
        print(f"  bodies held to the world's speed bound: {list(metrics.bounded) or '-'}; "
              f"failed (left the world): {list(metrics.failed) or '-'}")
    for who, counts in (("the world", None if metrics is None else metrics.rejected.reasons()),
                        ("rdv status", own.by_reason)):
        if counts:
            print(f"  {who} refused: " + ", ".join(f"{k} {n}" for k, n in sorted(counts.items())))
    return 0
