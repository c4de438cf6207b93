"""rdv monitor's flags → MonitorConfig (no Zenoh, no Rerun)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rdv.cli import build_parser
from rdv.comms.config import ConfigError
from rdv.monitor.node import config_from_args

pytestmark = pytest.mark.unit


def cfg(*argv: str):
    return config_from_args(build_parser("monitor").parse_args(["monitor", "--insecure", *argv]))


def test_default_sink_is_a_file_named_after_the_swarm_in_the_recordings_dir(
        tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    c = cfg("--swarm", "s1")
    assert c.rrd == tmp_path / "rdv" / "recordings" / "s1.rrd"
    assert not c.spawn and c.connect_url is None
    assert c.hz == 10.0 and c.session.connect == ()
    assert c.rrd.parent.is_dir()                  # checked (and made) before the run


def test_serve_binds_to_loopback_unless_told():
    c = cfg("--swarm", "s1", "--serve")
    assert c.serve and c.bind == "127.0.0.1" and c.web_port == 0 and c.rrd is None
    c = cfg("--swarm", "s1", "--serve", "--bind", "0.0.0.0", "--web-port", "9090")
    assert c.bind == "0.0.0.0" and c.web_port == 9090


def test_connect_splits_viewer_urls_from_zenoh_endpoints(tmp_path, monkeypatch):
    c = cfg("--swarm", "s1", "--connect", "rerun+http://127.0.0.1:9876/proxy",
            "tcp/127.0.0.1:7447", "--no-multicast")
    assert c.connect_url == "rerun+http://127.0.0.1:9876/proxy"
    assert c.session.connect == ("tcp/127.0.0.1:7447",)
    assert c.rrd is None                      # a viewer was given: no default file
    monkeypatch.setenv("DISPLAY", ":0")
    c = cfg("--swarm", "s1", "--spawn", "--rrd", str(tmp_path / "x.rrd"))
    assert c.spawn and c.rrd == tmp_path / "x.rrd"


def test_spawn_without_a_display_is_a_config_error(monkeypatch):
    from rdv.comms import proc

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(proc.sys, "platform", "linux")
    with pytest.raises(ConfigError) as e:
        cfg("--swarm", "s1", "--spawn")
    assert e.value.field == "--spawn" and "--serve" in str(e.value)


def test_scenario_gives_eps_per_agent_and_the_failsafe_timeout():
    c = cfg("--swarm", "s1", "--scenario", "ten")
    assert c.eps_m == 1.0 and len(c.eps_by_id) == 10 and c.command_timeout_s == 0.5
    assert c.air is False                     # a 2-D scenario: no 3-D view


@pytest.mark.parametrize("argv, flag", [
    (("--swarm", "a/b"), "--swarm"),
    (("--swarm", "s", "--rrd", "x.txt"), "--rrd"),
    (("--swarm", "s", "--hz", "0"), "--hz"),
    (("--swarm", "s", "--serve", "--bind", "localhost"), "--bind"),
    (("--swarm", "s", "--serve", "--web-port", "70000"), "--web-port"),
    (("--swarm", "s", "--rrd", "/proc/x.rrd"), "--rrd"),
    (("--swarm", "s", "--viewer", "localhost:9876"), "--viewer"),
    (("--swarm", "s", "--connect", "rerun+http://a:1/proxy", "rerun+http://b:1/proxy"),
     "--connect"),
])
def test_bad_flags_are_config_errors_naming_the_flag(argv, flag):
    with pytest.raises(ConfigError) as e:
        cfg(*argv)
    assert e.value.field == flag


def test_up_starts_the_monitor_unless_told_not_to(monkeypatch):
    from rdv.deploy import up

    def up_cfg(*argv: str):
        return up.config_from_args(build_parser("up").parse_args(["up", "ten", *argv]))

    assert up_cfg().monitor is True and up_cfg().rrd is None
    assert up_cfg("--no-monitor").monitor is False
    assert up_cfg("--rrd", "run.rrd").rrd == Path("run.rrd")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    from rdv.comms import proc

    monkeypatch.setattr(proc.sys, "platform", "linux")
    assert proc.has_display() is False
    monkeypatch.setenv("DISPLAY", ":0")
    assert proc.has_display() is True
