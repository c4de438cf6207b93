"""Every Zenoh key expression of the swarm, one function per key, all under ``rdv/<swarm>/``.

Two swarms with different names never see each other's traffic. Agent ids are integers
in [0, MAX_AGENT_ID]. The ``*_all`` functions give the wildcard matching that key for
every agent.

The layout is by owner: every key a process may write lies under one prefix of its own,
so each access-control rule is one key expression (:func:`owned_prefix`):

* agent <id> owns ``rdv/<swarm>/agent/<id>/**``;
* the world owns ``rdv/<swarm>/world/**``;
* the operator (``rdv netem``) owns ``rdv/<swarm>/ctl/**``;
* the router owns ``rdv/<swarm>/router/**`` (its own session's puts; no certificate is
  granted it by the access control).

=========================================  ============  =================================
key                                        message       published by
=========================================  ============  =================================
``rdv/<swarm>/agent/<id>/beacon``          Beacon        agent <id>, at its beacon rate
``rdv/<swarm>/agent/<id>/cmd``             Command       agent <id>, at its control rate
``rdv/<swarm>/agent/<id>/links``           Links         agent <id> (neighbours it used)
``rdv/<swarm>/agent/<id>/status``          AgentStatus   agent <id> (counters, table)
``rdv/<swarm>/agent/<id>/alive``           (liveliness)  agent <id>, while it runs
``rdv/<swarm>/world/odom/<id>``            Odometry      world, for body <id>
``rdv/<swarm>/world/clock``                Clock         world
``rdv/<swarm>/world/metrics``              Metrics       world (ground truth)
``rdv/<swarm>/world/netem``                Netem         world: replays of the changes so
                                                         far, to agents that join later
``rdv/<swarm>/world/alive``                (liveliness)  the world, while it runs
``rdv/<swarm>/ctl/netem``                  Netem         ``rdv netem`` (the operator)
``rdv/<swarm>/router/voices``              Voices        the router: agents seen with two
                                                         sessions (rdv.comms.voices)
=========================================  ============  =================================
"""

from __future__ import annotations

import re

from rdv.comms.messages import ROUTER_ID, TOOL_ID, WORLD_ID

__all__ = [
    "MAX_AGENT_ID",
    "PREFIX",
    "agent_id_from_key",
    "alive",
    "alive_all",
    "beacon",
    "beacons_all",
    "check_agent_id",
    "check_swarm",
    "clock",
    "cmd",
    "cmds_all",
    "format_ids",
    "links",
    "links_all",
    "metrics",
    "netem",
    "netem_all",
    "netem_replay",
    "odom",
    "odoms_all",
    "owned_prefix",
    "parse_ids",
    "root",
    "router_voices",
    "sender_of",
    "status",
    "statuses_all",
    "vehicle",
    "vehicles_all",
    "world_alive",
]

PREFIX = "rdv"
MAX_AGENT_ID = 2**31 - 1
_SWARM_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


def check_swarm(swarm: str) -> str:
    """Return ``swarm`` if it is a valid swarm name (one plain key chunk), else ValueError.

    Letters, digits, ``_``, ``.`` and ``-``, starting with a letter or digit, ≤ 64 chars:
    no ``/``, and none of Zenoh's wildcard or verbatim characters (``* $ ? #``).
    """
    if not isinstance(swarm, str) or not _SWARM_RE.match(swarm):
        raise ValueError(f"swarm name must match {_SWARM_RE.pattern} (one key chunk, no "
                         f"wildcards); got {swarm!r}")
    return swarm


def check_agent_id(agent_id: int) -> int:
    if isinstance(agent_id, bool) or not isinstance(agent_id, int) or not (
            0 <= agent_id <= MAX_AGENT_ID):
        raise ValueError(f"agent id must be an integer in [0, {MAX_AGENT_ID}]; got {agent_id!r}")
    return agent_id


MAX_IDS_IN_RANGE = 100_000


def parse_ids(text: str) -> tuple[int, ...]:
    """``"0-3,7,10-11"`` → (0, 1, 2, 3, 7, 10, 11), in the order given; ValueError on bad
    syntax, a repeated id, or a range of more than MAX_IDS_IN_RANGE ids."""
    out: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        if not lo.isdigit() or (sep and not hi.isdigit()):
            raise ValueError(f"must look like 0-99 or 1,2,5-7; got {text!r}")
        a = int(lo)
        b = int(hi) if sep else a
        if b < a or b - a >= MAX_IDS_IN_RANGE or b > MAX_AGENT_ID:
            raise ValueError(f"must look like 0-99 or 1,2,5-7 (ranges ascending, ids ≤ "
                             f"{MAX_AGENT_ID}); got {text!r}")
        out.extend(range(a, b + 1))
    if len(set(out)) != len(out):
        raise ValueError(f"an id appears twice in {text!r}")
    return tuple(out)


def format_ids(ids: tuple[int, ...] | list[int]) -> str:
    """The shortest :func:`parse_ids` text for ``ids`` (sorted): (0, 1, 2, 5) → "0-2,5"."""
    s = sorted(set(ids))
    parts = []
    i = 0
    while i < len(s):
        j = i
        while j + 1 < len(s) and s[j + 1] == s[j] + 1:
            j += 1
        parts.append(str(s[i]) if i == j else f"{s[i]}-{s[j]}")
        i = j + 1
    return ",".join(parts)


def root(swarm: str) -> str:
    return f"{PREFIX}/{check_swarm(swarm)}"


def owned_prefix(swarm: str, owner: str, agent_id: int | None = None) -> str:
    """The key expression an owner may write: ``owner`` ∈ {"agent", "world", "ctl"}
    (agent needs ``agent_id``). Every key below is under exactly one of these."""
    if owner == "agent":
        if agent_id is None:
            raise ValueError("an agent's prefix needs its id")
        return f"{root(swarm)}/agent/{check_agent_id(agent_id)}/**"
    if owner in ("world", "ctl"):
        return f"{root(swarm)}/{owner}/**"
    raise ValueError(f"owner must be agent, world or ctl; got {owner!r}")


def _agent(swarm: str, agent_id: int, leaf: str) -> str:
    return f"{root(swarm)}/agent/{check_agent_id(agent_id)}/{leaf}"


def _all(swarm: str, leaf: str) -> str:
    return f"{root(swarm)}/agent/*/{leaf}"


def beacon(swarm: str, agent_id: int) -> str:
    return _agent(swarm, agent_id, "beacon")


def beacons_all(swarm: str) -> str:
    return _all(swarm, "beacon")


def cmd(swarm: str, agent_id: int) -> str:
    return _agent(swarm, agent_id, "cmd")


def cmds_all(swarm: str) -> str:
    return _all(swarm, "cmd")


def links(swarm: str, agent_id: int) -> str:
    return _agent(swarm, agent_id, "links")


def links_all(swarm: str) -> str:
    return _all(swarm, "links")


def status(swarm: str, agent_id: int) -> str:
    return _agent(swarm, agent_id, "status")


def statuses_all(swarm: str) -> str:
    return _all(swarm, "status")


def vehicle(swarm: str, agent_id: int) -> str:
    """A fixed-wing agent's :class:`rdv.comms.messages.VehicleStatus`."""
    return _agent(swarm, agent_id, "vehicle")


def vehicles_all(swarm: str) -> str:
    return _all(swarm, "vehicle")


def alive(swarm: str, agent_id: int) -> str:
    return _agent(swarm, agent_id, "alive")


def alive_all(swarm: str) -> str:
    return _all(swarm, "alive")


def odom(swarm: str, agent_id: int) -> str:
    return f"{root(swarm)}/world/odom/{check_agent_id(agent_id)}"


def odoms_all(swarm: str) -> str:
    return f"{root(swarm)}/world/odom/*"


def world_alive(swarm: str) -> str:
    return f"{root(swarm)}/world/alive"


def clock(swarm: str) -> str:
    return f"{root(swarm)}/world/clock"


def metrics(swarm: str) -> str:
    return f"{root(swarm)}/world/metrics"


def netem_replay(swarm: str) -> str:
    return f"{root(swarm)}/world/netem"


def netem(swarm: str) -> str:
    return f"{root(swarm)}/ctl/netem"


def netem_all(swarm: str) -> str:
    """The operator's changes and the world's replays of them."""
    return f"{root(swarm)}/*/netem"


def router_voices(swarm: str) -> str:
    """The router's view of the agents speaking with two voices."""
    return f"{root(swarm)}/router/voices"


def _id_chunk(chunk: str) -> int | None:
    if chunk.isascii() and chunk.isdigit() and len(chunk) <= 10 and (
            chunk == "0" or not chunk.startswith("0")):
        value = int(chunk)
        if value <= MAX_AGENT_ID:
            return value
    return None


def agent_id_from_key(key: str) -> int | None:
    """The agent id in ``rdv/<swarm>/agent/<id>/...`` or ``rdv/<swarm>/world/odom/<id>``.

    Returns None when the key has no well-formed id there (the caller counts that as a
    malformed message, never crashes on it).
    """
    parts = key.split("/")
    if len(parts) < 4 or parts[0] != PREFIX:
        return None
    if parts[2] == "agent":
        return _id_chunk(parts[3])
    if len(parts) == 5 and parts[2:4] == ["world", "odom"]:
        return _id_chunk(parts[4])
    return None


def sender_of(key: str) -> int | None:
    """The ``src`` a message on ``key`` must carry: the agent's id under ``agent/<id>/``,
    WORLD_ID under ``world/``, TOOL_ID under ``ctl/``, ROUTER_ID under ``router/``; None
    for a key outside the layout.

    With access control, only the owner of a prefix can write under it, so a message
    whose ``src`` differs from this is a forgery (or a bug) and is rejected."""
    parts = key.split("/")
    if len(parts) < 4 or parts[0] != PREFIX:
        return None
    if parts[2] == "agent":
        return _id_chunk(parts[3])
    if parts[2] == "world":
        return WORLD_ID
    if parts[2] == "ctl":
        return TOOL_ID
    if parts[2] == "router":
        return ROUTER_ID
    return None
