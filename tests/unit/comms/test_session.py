"""Shared Zenoh options (flags helper and config builder) and the import boundaries:
only rdv/comms/session.py imports zenoh, and the pure modules never load it."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

from rdv.comms import pki
from rdv.comms.config import ConfigError
from rdv.comms.identity import Identity
from rdv.comms.session import (
    CONTROL,
    DATA,
    Bus,
    SessionOptions,
    add_session_arguments,
    build_config,
    endpoints_are_loopback,
    identity_of,
    options_from_args,
    split_endpoint,
)

pytestmark = pytest.mark.unit
ROOT = Path(__file__).resolve().parents[3]


def parse(argv):
    p = argparse.ArgumentParser()
    add_session_arguments(p)
    return options_from_args(p.parse_args(argv))


def test_insecure_defaults_work_on_one_machine_without_a_router():
    opts = parse(["--insecure"])
    assert opts == SessionOptions(mode="peer", connect=(), listen=(), multicast=True)


def test_no_credentials_is_a_one_line_error_not_an_insecure_session():
    with pytest.raises(ConfigError, match="no credentials"):
        parse([])


def test_flags_round_trip_through_to_args():
    argv = ["--mode", "client", "--connect", "tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447",
            "--listen", "tcp/127.0.0.1:0", "--no-multicast", "--insecure"]
    opts = parse(argv)
    assert opts.connect == ("tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447")
    assert parse(opts.to_args()) == opts


@pytest.fixture
def swarm_pki(tmp_path):
    d = tmp_path / "pki"
    pki.init_ca(d, "s1")
    for ident in (Identity.agent("s1", 3), Identity("s1", "monitor"), Identity("s1", "router")):
        pki.issue(d, ident)
    return d


def _args(argv):
    p = argparse.ArgumentParser()
    p.add_argument("--swarm")
    add_session_arguments(p)
    return p.parse_args(argv)


def test_a_secure_session_takes_its_own_certificate_and_speaks_only_tls(swarm_pki):
    args = _args(["--swarm", "s1", "--pki", str(swarm_pki), "--mode", "client",
                  "--connect", "tls/127.0.0.1:7447"])
    opts = options_from_args(args, identity_of("agent", "s1", [3]))
    assert opts.security is not None and opts.security.identity == Identity.agent("s1", 3)
    conf = build_config(opts)
    assert json.loads(conf.get_json("transport/link/protocols")) == ["tls"]
    tls = json.loads(conf.get_json("transport/link/tls"))
    assert tls["enable_mtls"] is True and tls["verify_name_on_connect"] is True
    assert tls["connect_certificate"].endswith("agent-3.crt")
    assert child_args_round_trip(opts, swarm_pki)
    with pytest.raises(ConfigError, match="speaks only TLS"):
        options_from_args(_args(["--swarm", "s1", "--pki", str(swarm_pki), "--connect",
                                 "tcp/127.0.0.1:7447"]), identity_of("agent", "s1", [3]))


def child_args_round_trip(opts, pki_dir):
    again = options_from_args(_args(["--swarm", "s1", *opts.to_args(pki_dir)]),
                              opts.security.identity)
    return again == opts


def test_a_secure_process_is_a_client_never_a_peer(swarm_pki):
    """Peers are linked to each other around the router, so its access control would not
    see their traffic: secure processes are clients (the default)."""
    args = _args(["--swarm", "s1", "--pki", str(swarm_pki), "--connect", "tls/127.0.0.1:7447"])
    assert options_from_args(args, identity_of("agent", "s1", [3])).mode == "client"
    with pytest.raises(ConfigError, match="a secure process is a client"):
        options_from_args(_args(["--swarm", "s1", "--pki", str(swarm_pki), "--mode", "peer",
                                 "--connect", "tls/127.0.0.1:7447"]),
                          identity_of("agent", "s1", [3]))


def test_a_writer_needs_its_own_certificate_and_a_reader_any(swarm_pki):
    with pytest.raises(ConfigError, match=r"agent-4\.crt: no such file"):
        options_from_args(_args(["--swarm", "s1", "--pki", str(swarm_pki)]),
                          identity_of("agent", "s1", [4]))
    with pytest.raises(ConfigError, match="is rdv/s1/monitor; this process is rdv/s1/world"):
        options_from_args(_args(["--swarm", "s1", "--cert", str(swarm_pki / "monitor.crt"),
                                 "--key", str(swarm_pki / "monitor.key"),
                                 "--ca", str(swarm_pki / "ca.crt")]),
                          identity_of("world", "s1"))
    opts = options_from_args(_args(["--swarm", "s1", "--pki", str(swarm_pki)]),
                             identity_of("monitor", "s1"), reader=True)
    assert opts.security.identity == Identity("s1", "monitor")


@pytest.mark.parametrize(("argv", "flag"), [
    (["--insecure", "--pki", "x"], "--insecure"),
    (["--pki", "x", "--cert", "a", "--key", "b", "--ca", "c"], "--pki"),
    (["--cert", "a"], "--ca"),
    (["--insecure", "--connect", "tls/127.0.0.1:1"], "--connect"),
])
def test_conflicting_security_flags(argv, flag):
    with pytest.raises(ConfigError) as info:
        options_from_args(_args(["--swarm", "s1", *argv]), identity_of("world", "s1"))
    assert info.value.field == flag


def test_a_local_run_gives_credentials_and_the_hub(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    from rdv.deploy.local_run import LocalRun

    with pytest.raises(ConfigError, match="no rdv up of it is running"):
        options_from_args(_args(["--swarm", "s2"]), identity_of("operator", "s2"))
    with LocalRun("s2", [(0,), (1, 2)]) as run:
        run.record_hub(["tls/127.0.0.1:7999"])
        opts = options_from_args(_args(["--swarm", "s2"]), identity_of("operator", "s2"))
        assert opts.mode == "client" and opts.connect == ("tls/127.0.0.1:7999",)
        assert not opts.multicast and opts.security.identity == Identity("s2", "operator")
        assert not (run.dir / pki.CA_KEY).exists()        # no further identities
        assert run.dir.stat().st_mode & 0o777 == 0o700
        with pytest.raises(ConfigError, match="already running"), LocalRun("s2", []):
            pass
    assert not run.dir.exists()


def test_config_builder_insecure():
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


def test_pure_and_config_modules_do_not_load_zenoh():
    code = ("import sys; import rdv.math.guidance, rdv.agent.core, rdv.agent.neighbours, "
            "rdv.kinds, rdv.world.core, rdv.math.metrics, "
            "rdv.comms.codec, rdv.comms.impairment, rdv.comms.keys, rdv.comms.session, "
            "rdv.scenario, rdv.agent.cli, rdv.world.cli; "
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
