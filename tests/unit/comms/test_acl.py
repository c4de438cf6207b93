"""The router's generated access-control section: one write rule per owner prefix, reads
for every certificate of the swarm, nothing else."""

from __future__ import annotations

import pytest

from rdv.comms import acl, keys
from rdv.comms.identity import Identity

pytestmark = pytest.mark.unit


def _policy_rules(section, subject_id):
    rules = {r["id"]: r for r in section["rules"]}
    out = []
    for pol in section["policies"]:
        if subject_id in pol["subjects"]:
            out += [rules[r] for r in pol["rules"]]
    return out


def _subject(section, cn):
    matches = [s["id"] for s in section["subjects"] if cn in s["cert_common_names"]]
    assert len(matches) == 1, cn
    return matches[0]


def _may(section, cn, message, flow, key):
    """Does the section allow ``message`` on ``key`` in ``flow`` for certificate ``cn``?
    (A key expression ending in /** matches the prefix and everything below.)"""
    for rule in _policy_rules(section, _subject(section, cn)):
        if message in rule["messages"] and flow in rule["flows"]:
            for ke in rule["key_exprs"]:
                if ke.endswith("/**") and (key == ke[:-3] or key.startswith(ke[:-2])):
                    return True
    return False


@pytest.fixture
def section():
    return acl.access_control("s", [[0], [1], [2, 3, 4]])


def test_deny_by_default(section):
    assert section["enabled"] is True and section["default_permission"] == "deny"
    assert all(r["permission"] == "allow" for r in section["rules"])


def test_agents_write_only_their_own_keys(section):
    a1 = Identity.agent("s", 1).common_name
    assert _may(section, a1, "put", "ingress", keys.beacon("s", 1))
    assert _may(section, a1, "liveliness_token", "ingress", keys.alive("s", 1))
    for key in (keys.beacon("s", 0), keys.cmd("s", 2), keys.odom("s", 1), keys.clock("s"),
                keys.netem("s"), keys.beacon("s", 10)):
        assert not _may(section, a1, "put", "ingress", key), key
    group = Identity.agent("s", 2, 3, 4).common_name
    assert all(_may(section, group, "put", "ingress", keys.status("s", i)) for i in (2, 3, 4))
    assert not _may(section, group, "put", "ingress", keys.status("s", 1))


def test_world_operator_monitor(section):
    world = Identity("s", "world").common_name
    op = Identity("s", "operator").common_name
    mon = Identity("s", "monitor").common_name
    assert _may(section, world, "put", "ingress", keys.odom("s", 3))
    assert _may(section, world, "put", "ingress", keys.netem_replay("s"))
    assert not _may(section, world, "put", "ingress", keys.netem("s"))
    assert not _may(section, world, "put", "ingress", keys.cmd("s", 3))
    assert _may(section, op, "put", "ingress", keys.netem("s"))
    assert not _may(section, op, "put", "ingress", keys.clock("s"))
    for key in (keys.beacon("s", 0), keys.clock("s"), keys.netem("s"), keys.metrics("s")):
        assert not _may(section, mon, "put", "ingress", key)
        assert _may(section, mon, "put", "egress", key)           # it reads everything
        assert _may(section, mon, "declare_subscriber", "ingress", key)


def test_everyone_reads_only_its_swarm(section):
    for cn in (s["cert_common_names"][0] for s in section["subjects"]):
        assert _may(section, cn, "put", "egress", keys.beacon("s", 9))
        assert _may(section, cn, "liveliness_token", "egress", keys.alive("s", 9))
        assert not _may(section, cn, "put", "egress", keys.beacon("other", 9))
    assert all(cn.startswith("rdv/s/") for s in section["subjects"]
               for cn in s["cert_common_names"])
