"""Shared Zenoh options (flags helper and config builder) and the import boundaries:
only rdv/comms/session.py imports zenoh, and the pure modules never load it."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from rdv.comms.config import ConfigError
from rdv.comms.session import (
    CONTROL,
    DATA,
    Bus,
    SessionOptions,
    add_session_arguments,
    build_config,
    endpoints_are_loopback,
    options_from_args,
    split_endpoint,
)

pytestmark = pytest.mark.unit
ROOT = Path(__file__).resolve().parents[2]


def parse(argv):
    p = argparse.ArgumentParser()
    add_session_arguments(p)
    return options_from_args(p.parse_args(argv))


def test_defaults_work_on_one_machine_without_a_router():
    opts = parse([])
    assert opts == SessionOptions(mode="peer", connect=(), listen=(), multicast=True)


def test_flags_round_trip_through_to_args():
    argv = ["--mode", "client", "--connect", "tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447",
            "--listen", "tcp/127.0.0.1:0", "--no-multicast"]
    opts = parse(argv)
    assert opts.connect == ("tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447")
    assert parse(opts.to_args()) == opts


def test_config_builder():
    conf = build_config(SessionOptions(connect=("tcp/127.0.0.1:7447",),
                                       listen=("tcp/127.0.0.1:0",), multicast=False))
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False


@pytest.mark.parametrize("kwargs", [dict(mode="hub"), dict(connect=("127.0.0.1:7447",)),
                                    dict(mode="client", multicast=False)])
def test_bad_options(kwargs):
    with pytest.raises(ConfigError):
        SessionOptions(**kwargs)


def test_loopback_detection():
    assert endpoints_are_loopback(["tcp/127.0.0.1:1", "tcp/[::1]:2", "tcp/localhost:3"])
    assert not endpoints_are_loopback(["tcp/10.0.0.1:7447"])


def test_only_comms_session_imports_zenoh():
    pattern = re.compile(r"^\s*(import zenoh|from zenoh)", re.M)
    offenders = []
    src = ROOT / "src" / "rdv"
    for path in src.rglob("*.py"):
        if pattern.search(path.read_text()) and path != src / "comms" / "session.py":
            offenders.append(str(path.relative_to(ROOT)))
    assert offenders == []


def test_pure_and_config_modules_do_not_load_zenoh():
    code = ("import sys; import rdv.math.guidance, rdv.agent.core, rdv.agent.neighbours, "
            "rdv.agent.controllers, rdv.world.core, rdv.world.bodies, rdv.math.metrics, "
            "rdv.comms.codec, rdv.comms.impairment, rdv.comms.keys, rdv.comms.session, "
            "rdv.deploy.scenario, rdv.agent.cli, rdv.world.cli; "
            "assert 'zenoh' not in sys.modules, 'zenoh loaded'")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=60)


def test_split_endpoint_into_protocol_host_and_port():
    assert split_endpoint("tcp/127.0.0.1:7447") == ("tcp", "127.0.0.1", "7447")
    assert split_endpoint("tcp/[::1]:0") == ("tcp", "::1", "0")
    assert split_endpoint("udp/localhost") == ("udp", "localhost", "")


@pytest.mark.timeout(30)
def test_traffic_classes_set_the_zenoh_priority_and_nothing_is_express():
    """CONTROL rides above the beacons (DATA), and no put is express: an express
    message takes a whole batch of its link's two-batch queue, and is dropped when
    that queue is full (see comms.session)."""
    import queue

    import zenoh

    with Bus(SessionOptions(multicast=False)) as bus:
        got: queue.SimpleQueue = queue.SimpleQueue()
        bus.session.declare_subscriber(
            "qos/**", lambda s: got.put((str(s.key_expr), s.priority, s.express)))
        bus.publisher("qos/control", CONTROL).put(b"1")
        bus.publisher("qos/data").put(b"2")
        bus.publisher("qos/data2", DATA).put(b"3")
        bus.put("qos/put", b"4", CONTROL)
        seen = {}
        for _ in range(4):
            key, prio, express = got.get(timeout=10)
            seen[key] = (prio, express)
        P = zenoh.Priority
        assert seen == {"qos/control": (P.INTERACTIVE_HIGH, False),
                        "qos/data": (P.DATA, False), "qos/data2": (P.DATA, False),
                        "qos/put": (P.INTERACTIVE_HIGH, False)}
        with pytest.raises(ValueError, match="traffic class"):
            bus.publisher("qos/bad", "urgent")
