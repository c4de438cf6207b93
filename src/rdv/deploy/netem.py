"""``rdv netem --swarm NAME [--loss P] [--delay S] [--jitter S] [--range M] [--agent ID]``

Change the receive-path impairment of a running swarm (all agents, or ``--agent ID``).
Only the options given change; ``--reset`` first returns to the scenario's setting.
It publishes the change, then waits until every targeted alive agent reports it in its
status (agents apply it at their next control step, within one beacon period), and
prints when each one did, in sim time. Exit 0 when all acknowledged, 1 otherwise.

It warns (one line) when the agents' stale time cannot carry the new setting
(:func:`rdv.comms.impairment.stale_time_warning`): a delay raised by ΔD while the swarm
runs leaves a gap of ΔD + a beacon period + 2·jitter between a neighbour's arrivals.
Messages it reads are checked as every receiver checks them; a refused one is counted
and named in the last line, never raised.
"""

from __future__ import annotations

import argparse
import os
import time

from rdv.comms import keys
from rdv.comms.config import ConfigError
from rdv.comms.impairment import GilbertElliott, ImpairmentUpdate, stale_time_warning
from rdv.comms.inbox import Inbox
from rdv.comms.messages import TOOL_ID, AgentStatus, Clock, Netem
from rdv.comms.outbox import Outbox
from rdv.comms.session import (
    CONTROL,
    Bus,
    add_session_arguments,
    identity_of,
    options_from_args,
)
from rdv.deploy.status import SETTLE_S

__all__ = ["add_arguments", "main", "update_from_args"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--swarm", required=True)
    p.add_argument("--agent", type=int, default=None, metavar="ID",
                   help="change only this agent's receive path (default: every agent)")
    p.add_argument("--loss", type=float, default=None, metavar="P",
                   help="independent loss probability, 0..1")
    p.add_argument("--burst", type=float, nargs="+", default=None,
                   metavar="P", help="Gilbert–Elliott bursty loss: P_GB P_BG [LOSS_BAD "
                   "[LOSS_GOOD]] (per beacon; defaults 1 and 0)")
    p.add_argument("--no-burst", action="store_true", help="remove bursty loss")
    p.add_argument("--delay", type=float, default=None, metavar="S", help="delay, sim s")
    p.add_argument("--jitter", type=float, default=None, metavar="S",
                   help="jitter, sim s (uniform ± around the delay)")
    p.add_argument("--range", type=float, default=None, metavar="M",
                   help="communication range, m (inf: unlimited)")
    p.add_argument("--reset", action="store_true",
                   help="first return to the scenario's impairment")
    p.add_argument("--wait", type=float, default=10.0, metavar="S",
                   help="wall seconds to wait for the swarm and the acknowledgements")
    add_session_arguments(p)


def update_from_args(args: argparse.Namespace) -> ImpairmentUpdate:
    ge = None
    if args.burst is not None:
        vals = list(args.burst)
        if not 2 <= len(vals) <= 4:
            raise ConfigError("--burst", "takes P_GB P_BG [LOSS_BAD [LOSS_GOOD]]")
        p_gb, p_bg = vals[0], vals[1]
        loss_bad = vals[2] if len(vals) > 2 else 1.0
        loss_good = vals[3] if len(vals) > 3 else 0.0
        try:
            ge = GilbertElliott(p_gb=p_gb, p_bg=p_bg, loss_good=loss_good, loss_bad=loss_bad)
        except ConfigError as err:
            raise ConfigError("--burst", str(err)) from None
    rng = args.range
    range_off = rng is not None and rng == float("inf")
    flags = {"loss": "--loss", "delay": "--delay", "jitter": "--jitter", "range": "--range",
             "ge_off": "--no-burst"}
    try:
        return ImpairmentUpdate(loss=args.loss, ge=ge, ge_off=args.no_burst,
                                delay_s=args.delay, jitter_s=args.jitter,
                                range_m=None if range_off else rng, range_off=range_off)
    except ConfigError as err:
        raise ConfigError(flags.get(err.field, err.field), str(err).split(": ", 1)[-1]) from None


def _alive_agents(bus: Bus, swarm: str, deadline: float, wanted: int | None) -> set[int]:
    """The agents alive now, by liveliness queries repeated until none is new for
    SETTLE_S (and ``wanted``, if given, is among them), or until ``deadline``.

    One query is not enough in a mesh of peers: a peer that just joined hears (and
    reaches) only the peers it is linked to so far, and links to the others come over
    the next second or so. Through a router the first query already has them all."""
    alive: set[int] = set()
    settled_at = time.monotonic() + SETTLE_S
    while True:
        found = {i for k in bus.alive_tokens(keys.alive_all(swarm))
                 if (i := keys.agent_id_from_key(k)) is not None}
        now = time.monotonic()
        if not found <= alive:
            alive |= found
            settled_at = now + SETTLE_S
        if now >= deadline or (now >= settled_at and (wanted is None or wanted in alive)):
            return alive
        time.sleep(0.2)   # between queries: a poll of the swarm's presence, not a sync


def main(args: argparse.Namespace) -> int:
    update = update_from_args(args)
    if update.empty and not args.reset:
        raise ConfigError("--loss", "nothing to change (give --loss, --delay, --jitter, "
                          "--range, --burst, --no-burst or --reset)")
    try:
        keys.check_swarm(args.swarm)
    except ValueError as err:
        raise ConfigError("--swarm", str(err)) from None
    opts = options_from_args(args, identity_of("operator", args.swarm))
    inbox = Inbox(stop_signals=False)
    clocks: list[Clock] = []                  # the newest valid clock, once heard
    acked: dict[int, AgentStatus] = {}
    before: dict[int, AgentStatus] = {}       # each agent's last status before the change
    nonce = int.from_bytes(os.urandom(7), "big") or 1
    targets: set[int] = set()

    def on_clock(key: str, c: Clock) -> None:
        if not clocks or c.t > clocks[0].t:
            clocks[:] = [c]

    def on_status(key: str, s: AgentStatus) -> None:
        if s.netem_nonce == nonce:
            if s.src in targets and s.src not in acked:
                acked[s.src] = s
        elif not sent:
            before[s.src] = s

    sent = False
    bus = Bus(opts)
    try:
        bus.subscribe(keys.clock(args.swarm), inbox.messages(Clock, on_clock))
        bus.subscribe(keys.statuses_all(args.swarm), inbox.messages(AgentStatus, on_status))
        deadline = time.monotonic() + args.wait
        while not clocks and time.monotonic() < deadline:
            inbox.drain(timeout_s=0.2)
        if not clocks:
            print(f"rdv netem: no world clock from swarm {args.swarm!r} within {args.wait:g} s")
            return 1
        alive = _alive_agents(bus, args.swarm, deadline, args.agent)
        targets |= alive if args.agent is None else alive & {args.agent}
        if not targets:
            print(f"rdv netem: no alive agent to change (alive: {sorted(alive)})")
            return 1
        # Each target's status before the change (its delay then: how much the change
        # raises it is what its stale time must carry), within the same deadline.
        while not targets <= set(before) and time.monotonic() < deadline:
            inbox.drain(timeout_s=0.2)
        inbox.drain()    # the freshest clock before sending (sent_t ≤ the true send time)
        sent_t = clocks[0].t
        msg = Netem(src=TOOL_ID, seq=0, t=sent_t, nonce=nonce, target=args.agent,
                    reset=args.reset, update=update)
        failed: list[str] = []
        if Outbox(failed.append).send(bus.publisher(keys.netem(args.swarm), CONTROL),
                                      msg) is None:
            print(f"rdv netem: the change was not sent: {failed[0]}")
            return 1
        sent = True
        while set(acked) < targets and time.monotonic() < deadline + args.wait:
            inbox.drain(timeout_s=0.2)
        for i in sorted(targets):
            s = acked.get(i)
            if s is None:
                print(f"  agent {i}: no acknowledgement")
            else:
                print(f"  agent {i}: applied at t = {s.t:.3f} s ({s.t - sent_t:+.3f} s after "
                      f"the change was sent): {s.impairment.describe()}")
        ok = set(acked) >= targets
        lag = max((s.t - sent_t for s in acked.values()), default=0.0)
        print(f"rdv netem: {len(acked)}/{len(targets)} agents applied the change "
              f"(latest {lag:.3f} s of sim time after it was sent at t = {sent_t:.3f} s)")
        warning = carry_warning(acked, before)
        if warning:
            print(f"rdv netem: warning: {warning}")
        if inbox.rejections.total:
            print(f"rdv netem: refused {inbox.rejections.total} messages: "
                  + ", ".join(f"{k} {n}" for k, n in sorted(inbox.rejections.by_reason.items())))
        return 0 if ok else 1
    finally:
        bus.close()


def carry_warning(acked: dict[int, AgentStatus], before: dict[int, AgentStatus]) -> str | None:
    """One line if some agents' stale time cannot carry the impairment they acknowledged
    (with the growth of their delay since their status before the change)."""
    by_text: dict[str, list[int]] = {}
    for i, s in acked.items():
        old = before.get(i)
        growth = s.impairment.delay_s - old.impairment.delay_s if old is not None else 0.0
        text = stale_time_warning(s.stale_s, 1.0 / s.rate_hz, s.impairment, growth)
        if text is not None:
            by_text.setdefault(text, []).append(i)
    if not by_text:
        return None
    text, ids = max(by_text.items(), key=lambda kv: len(kv[1]))
    more = f" (and {len(by_text) - 1} other warnings)" if len(by_text) > 1 else ""
    shown = ",".join(map(str, sorted(ids)[:8])) + ("..." if len(ids) > 8 else "")
    return f"agents {shown}: {text}{more}"
