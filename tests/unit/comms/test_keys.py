"""Key expressions: one function per key, all under rdv/<swarm>/, ids parsed strictly."""

from __future__ import annotations

import pytest

from rdv.comms import keys

pytestmark = pytest.mark.unit

PER_AGENT = (keys.beacon, keys.cmd, keys.odom, keys.links, keys.status, keys.alive)
WILDCARDS = (keys.beacons_all, keys.cmds_all, keys.odoms_all, keys.links_all,
             keys.statuses_all, keys.alive_all)
SWARM_WIDE = (keys.clock, keys.metrics, keys.netem, keys.netem_replay, keys.netem_all,
              keys.world_alive, keys.router_voices)


def test_every_key_lives_under_its_swarm():
    for fn in PER_AGENT:
        assert fn("s1", 7).startswith("rdv/s1/")
        assert "/7" in fn("s1", 7)
    for fn in (*WILDCARDS, *SWARM_WIDE):
        assert fn("s1").startswith("rdv/s1/")


def test_two_swarms_share_no_key():
    a = {fn("alpha", 3) for fn in PER_AGENT} | {fn("alpha") for fn in (*WILDCARDS, *SWARM_WIDE)}
    b = {fn("beta", 3) for fn in PER_AGENT} | {fn("beta") for fn in (*WILDCARDS, *SWARM_WIDE)}
    assert not a & b
    assert len(a) == len(PER_AGENT) + len(WILDCARDS) + len(SWARM_WIDE)


def test_wildcards_cover_exactly_their_key():
    for one, many in zip(PER_AGENT, WILDCARDS, strict=True):
        head, _, tail = many("s").partition("*")
        k = one("s", 12)
        assert k.startswith(head) and k.endswith(tail)


@pytest.mark.parametrize("bad", ["", "a/b", "x*", "$a", "a?b", "a#", "-lead", "x" * 65, 3])
def test_bad_swarm_names_are_refused(bad):
    with pytest.raises(ValueError):
        keys.check_swarm(bad)


@pytest.mark.parametrize("bad", [-1, 2**31, True, 1.0, "3"])
def test_bad_agent_ids_are_refused(bad):
    with pytest.raises(ValueError):
        keys.beacon("s", bad)


@pytest.mark.parametrize(("key", "expected"), [
    ("rdv/s/agent/0/beacon", 0),
    ("rdv/s/agent/42/cmd", 42),
    ("rdv/s/agent/2147483647/alive", 2**31 - 1),
    ("rdv/s/world/odom/5", 5),
    ("rdv/s/world/odom/5/x", None),
    ("rdv/s/alive/3", None),
    ("rdv/s/agent/01/beacon", None),
    ("rdv/s/agent/-1/beacon", None),
    ("rdv/s/agent/x/beacon", None),
    ("rdv/s/agent/2147483648/beacon", None),
    ("rdv/s/agent/１/beacon", None),       # a non-ASCII digit
    ("rdv/s/clock", None),
    ("other/s/agent/3/beacon", None),
])
def test_agent_id_from_key(key, expected):
    assert keys.agent_id_from_key(key) == expected


def test_every_key_has_one_owner_prefix_and_sender():
    """Each access-control rule is one key expression: every key a process writes lies
    under its owner's prefix, and sender_of names the src that owner stamps."""
    from rdv.comms.messages import ROUTER_ID, TOOL_ID, WORLD_ID

    def under(key, prefix):
        return key.startswith(prefix.removesuffix("**"))

    for fn in (keys.beacon, keys.cmd, keys.links, keys.status, keys.alive):
        k = fn("s", 7)
        assert under(k, keys.owned_prefix("s", "agent", 7))
        assert not under(k, keys.owned_prefix("s", "agent", 70))
        assert not under(k, keys.owned_prefix("s", "world"))
        assert keys.sender_of(k) == 7
    for k in (keys.odom("s", 7), keys.clock("s"), keys.metrics("s"), keys.netem_replay("s"),
              keys.world_alive("s")):
        assert under(k, keys.owned_prefix("s", "world"))
        assert not under(k, keys.owned_prefix("s", "agent", 7))
        assert keys.sender_of(k) == WORLD_ID
    assert under(keys.netem("s"), keys.owned_prefix("s", "ctl"))
    assert keys.sender_of(keys.netem("s")) == TOOL_ID
    assert keys.sender_of(keys.router_voices("s")) == ROUTER_ID
    assert keys.sender_of("rdv/s/elsewhere/x") is None
    assert keys.sender_of("zzz/s/agent/1/beacon") is None
    with pytest.raises(ValueError):
        keys.owned_prefix("s", "agent")
    with pytest.raises(ValueError):
        keys.owned_prefix("s", "monitor")


def test_netem_all_matches_the_operator_and_the_world_replay_only():
    import re
    pattern = re.compile("^" + re.escape(keys.netem_all("s")).replace(r"\*", "[^/]+") + "$")
    assert pattern.match(keys.netem("s")) and pattern.match(keys.netem_replay("s"))
    assert not pattern.match(keys.beacon("s", 1))


@pytest.mark.parametrize(("text", "ids"), [("3", (3,)), ("0-3,7,10-11", (0, 1, 2, 3, 7, 10, 11)),
                                           (" 5 , 1-2", (5, 1, 2))])
def test_parse_ids(text, ids):
    assert keys.parse_ids(text) == ids


@pytest.mark.parametrize("text", ["", "a", "3-1", "1,1", "1-", "-1", "0-100000", "2147483648",
                                  "1.5", "1--3"])
def test_parse_ids_refuses(text):
    with pytest.raises(ValueError):
        keys.parse_ids(text)


@pytest.mark.parametrize("ids", [(0,), (0, 1, 2, 5), (9, 7, 8), (1, 3, 5), (4, 5, 6, 7, 20, 21)])
def test_format_ids_is_the_inverse_of_parse_ids(ids):
    assert keys.parse_ids(keys.format_ids(ids)) == tuple(sorted(ids))
    assert keys.format_ids((0, 1, 2, 5)) == "0-2,5"
