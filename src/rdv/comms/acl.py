"""The swarm's access-control rules for the Zenoh router, generated, never written by hand.

Zenoh's ``access_control`` (default deny) grants message types, per flow, on key
expressions, to subjects known by the common name of their TLS certificate
(:mod:`rdv.comms.pki`). The key layout (:mod:`rdv.comms.keys`) gives every writer one
prefix, so each right to write is one rule:

* every subject may **read** the swarm, ``rdv/<swarm>/**``: declare subscribers (ingress;
  and egress, so a publisher learns who listens), receive puts (egress), watch and query
  liveliness (ingress) and see tokens (egress);
* agent ``i`` may **put**, and hold its liveliness token, under ``rdv/<swarm>/agent/<i>/**``
  (a process of several agents, under each of theirs);
* the world under ``rdv/<swarm>/world/**``; the operator under ``rdv/<swarm>/ctl/**``;
* the monitor role (monitor, ``rdv status``, the launcher, a vehicle on the swarm clock)
  and the router write nothing.

Anything else is denied: a put on agent 3's keys from another certificate, agent 3's put
on agent 4's keys, a monitor's beacon, a certificate of another swarm. The flows were
measured on eclipse-zenoh 1.10.2 (a put needs ingress at the writer's link and egress
at each subscriber's; a declared publisher sends only to subscribers whose declarations
reached it, so declare_subscriber needs egress too).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from rdv.comms import keys
from rdv.comms.identity import Identity

__all__ = ["READ_MESSAGES", "WRITE_MESSAGES", "access_control"]

READ_MESSAGES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("declare_subscriber", ("ingress", "egress")),
    ("put", ("egress",)),
    ("declare_liveliness_subscriber", ("ingress",)),
    ("liveliness_query", ("ingress",)),
    ("liveliness_token", ("egress",)),
)
WRITE_MESSAGES = ("put", "liveliness_token")


def _rule(rule_id: str, messages: Iterable[str], flows: Iterable[str],
          key_exprs: Iterable[str]) -> dict[str, Any]:
    return {"id": rule_id, "permission": "allow", "messages": list(messages),
            "flows": list(flows), "key_exprs": list(key_exprs)}


def access_control(swarm: str, agent_groups: Iterable[Iterable[int]]) -> dict[str, Any]:
    """The router's ``access_control`` section for ``swarm``, whose agents run in
    processes carrying these groups of ids (one id per process: ``[[0], [1], ...]``);
    each group is one certificate (:class:`rdv.comms.identity.Identity`)."""
    root = f"{keys.root(swarm)}/**"
    writers: list[tuple[str, Identity, list[str]]] = []
    for group in agent_groups:
        ident = Identity.agent(swarm, *group)
        writers.append((ident.file_stem, ident,
                        [keys.owned_prefix(swarm, "agent", i) for i in ident.agent_ids]))
    writers += [("world", Identity(swarm, "world"), [keys.owned_prefix(swarm, "world")]),
                ("operator", Identity(swarm, "operator"), [keys.owned_prefix(swarm, "ctl")])]
    readers = [("monitor", Identity(swarm, "monitor")), ("router", Identity(swarm, "router"))]
    subjects = [{"id": sid, "cert_common_names": [ident.common_name]}
                for sid, ident, *_ in (*writers, *readers)]
    rules = [_rule(f"read-{msg}", [msg], flows, [root]) for msg, flows in READ_MESSAGES]
    policies = [{"id": "read", "rules": [r["id"] for r in rules],
                 "subjects": [s["id"] for s in subjects]}]
    for sid, _, prefixes in writers:
        rules.append(_rule(f"write-{sid}", WRITE_MESSAGES, ("ingress",), prefixes))
        policies.append({"id": f"write-{sid}", "rules": [f"write-{sid}"], "subjects": [sid]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}
