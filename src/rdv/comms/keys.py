"""Every Zenoh key expression of the swarm, one function per key, all under ``rdv/<swarm>/``.

Two swarms with different names never see each other's traffic. Agent ids are integers
in [0, MAX_AGENT_ID]. The ``*_all`` functions give the wildcard matching that key for
every agent.

=========================================  ============  =================================
key                                        message       published by
=========================================  ============  =================================
``rdv/<swarm>/agent/<id>/beacon``          Beacon        agent <id>, at its beacon rate
``rdv/<swarm>/agent/<id>/cmd``             Command       agent <id>, at its control rate
``rdv/<swarm>/agent/<id>/odom``            Odometry      world, for body <id>
``rdv/<swarm>/agent/<id>/links``           Links         agent <id> (neighbours it used)
``rdv/<swarm>/agent/<id>/status``          AgentStatus   agent <id> (counters, table)
``rdv/<swarm>/alive/<id>``                 (liveliness)  agent <id>, while it runs
``rdv/<swarm>/world/alive``                (liveliness)  the world, while it runs
``rdv/<swarm>/clock``                      Clock         world
``rdv/<swarm>/metrics``                    Metrics       world (ground truth)
``rdv/<swarm>/netem``                      Netem         ``rdv netem`` (and the world, to
                                                         replay it to agents that join)
=========================================  ============  =================================
"""

from __future__ import annotations

import re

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
    "links",
    "links_all",
    "metrics",
    "netem",
    "odom",
    "odoms_all",
    "root",
    "status",
    "statuses_all",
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


def root(swarm: str) -> str:
    return f"{PREFIX}/{check_swarm(swarm)}"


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


def odom(swarm: str, agent_id: int) -> str:
    return _agent(swarm, agent_id, "odom")


def odoms_all(swarm: str) -> str:
    return _all(swarm, "odom")


def links(swarm: str, agent_id: int) -> str:
    return _agent(swarm, agent_id, "links")


def links_all(swarm: str) -> str:
    return _all(swarm, "links")


def status(swarm: str, agent_id: int) -> str:
    return _agent(swarm, agent_id, "status")


def statuses_all(swarm: str) -> str:
    return _all(swarm, "status")


def alive(swarm: str, agent_id: int) -> str:
    return f"{root(swarm)}/alive/{check_agent_id(agent_id)}"


def alive_all(swarm: str) -> str:
    return f"{root(swarm)}/alive/*"


def world_alive(swarm: str) -> str:
    return f"{root(swarm)}/world/alive"


def clock(swarm: str) -> str:
    return f"{root(swarm)}/clock"


def metrics(swarm: str) -> str:
    return f"{root(swarm)}/metrics"


def netem(swarm: str) -> str:
    return f"{root(swarm)}/netem"


def agent_id_from_key(key: str) -> int | None:
    """The agent id in ``rdv/<swarm>/agent/<id>/...`` or ``rdv/<swarm>/alive/<id>``.

    Returns None when the key has no well-formed id there (the caller counts that as a
    malformed message, never crashes on it).
    """
    parts = key.split("/")
    if len(parts) >= 4 and parts[0] == PREFIX and parts[2] in ("agent", "alive"):
        chunk = parts[3]
        if chunk.isascii() and chunk.isdigit() and len(chunk) <= 10 and (
                chunk == "0" or not chunk.startswith("0")):
            value = int(chunk)
            if value <= MAX_AGENT_ID:
                return value
    return None
