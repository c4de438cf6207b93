"""The fixed-wing agent's launch settings: the control table's ``launch`` and
``launch_alt_m``, ``rdv agent --launch`` / ``--launch-alt``, and their refusals."""

from __future__ import annotations

import argparse

import pytest

from rdv.comms.config import ConfigError
from rdv.kinds import KINDS

pytestmark = pytest.mark.unit

control_params = KINDS["fixed_wing"].control_params


def test_the_control_table_launch_settings():
    c = control_params({})
    assert c.launch is False and c.launch_alt_m == 50.0     # never launches by default
    c = control_params({"launch": True, "launch_alt_m": 120.0})
    assert c.launch is True and c.launch_alt_m == 120.0
    for bad, field in (({"launch": 1}, "control.launch"), ({"launch": "yes"}, "control.launch"),
                       ({"launch_alt_m": 2.0}, "control.launch_alt_m"),
                       ({"launch_alt_m": 5000.0}, "control.launch_alt_m")):
        with pytest.raises(ConfigError) as err:
            control_params(bad)
        assert err.value.field == field, str(err.value)


def parse(*argv: str) -> argparse.Namespace:
    from rdv.agent.cli import add_arguments

    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(["--insecure", "--swarm", "s", *argv])


FW = ("--id", "3", "--kind", "fixed_wing", "--mavlink", "udpin:127.0.0.1:14550",
      "--origin", "47.4,8.5,400")


def test_the_launch_flags_reach_the_fixed_wing_config():
    from rdv.agent.cli import config_from_args

    cfg = config_from_args(parse(*FW))
    assert cfg.launch is None and cfg.launch_alt_m is None    # the control table decides
    cfg = config_from_args(parse(*FW, "--launch", "--launch-alt", "80"))
    assert cfg.launch is True and cfg.launch_alt_m == 80.0


@pytest.mark.parametrize("argv, field", [
    ((*FW, "--launch-alt", "1"), "--launch-alt"),
    ((*FW, "--launch-alt", "nan"), "--launch-alt"),
    (("--id", "3", "--launch"), "--launch"),              # a ground agent has no vehicle
    (("--id", "3", "--launch-alt", "60"), "--launch-alt"),
])
def test_bad_launch_flags_are_one_line_errors(argv, field):
    from rdv.agent.cli import config_from_args

    with pytest.raises(ConfigError) as err:
        config_from_args(parse(*argv))
    assert err.value.field == field, str(err.value)
