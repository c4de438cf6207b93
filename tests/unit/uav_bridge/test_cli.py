"""``rdv uav-bridge`` flags → BridgeConfig, and its one-line config errors."""

from __future__ import annotations

import math

import pytest

from rdv.cli import COMMANDS, build_parser
from rdv.comms.config import ConfigError
from rdv.uav_bridge.cli import config_from_args

pytestmark = pytest.mark.unit

BASE = ["uav-bridge", "--swarm", "s1", "--id", "3", "--mavlink", "udpout:127.0.0.1:14550"]


def config(*extra: str):  # type: ignore[no-untyped-def]
    args = build_parser("uav-bridge").parse_args([*BASE, *extra])
    return config_from_args(args)


def test_registered() -> None:
    assert COMMANDS["uav-bridge"][0]().__name__ == "rdv.uav_bridge.cli"


def test_defaults_and_si_conversion() -> None:
    c = config("--lat", "47.5", "--lon", "-122.25", "--alt-m", "800", "--heading-deg", "270",
               "--airspeed-mps", "45", "--speed", "0", "--backend", "pointmass")
    assert c.agent_id == 3 and c.swarm == "s1" and c.aircraft == "c172x"
    assert c.mavlink.mode == "udpout" and c.mavlink.port == 14550
    assert str(config("--mavlink", "/dev/ttyAMA0,921600").mavlink) == "serial:/dev/ttyAMA0:921600"
    assert config("--mavlink", "tcpin:0.0.0.0:5760").mavlink.mode == "tcpin"
    assert c.initial.lat_rad == pytest.approx(math.radians(47.5))
    assert c.initial.heading_rad == pytest.approx(-math.pi / 2)
    assert c.initial.airspeed_mps == 45.0 and c.speed == 0.0 and c.backend == "pointmass"
    assert c.origin.lat_rad == pytest.approx(math.radians(47.5)) and c.origin.alt_m == 0.0
    assert c.signing_key is None and c.duration_s is None
    c = config("--origin", "47,8,400", "--signing-key", "ab" * 32, "--duration", "10")
    assert c.origin.alt_m == 400.0 and c.signing_key == b"\xab" * 32 and c.duration_s == 10.0


@pytest.mark.parametrize("extra, flag", [
    (["--id", "0"], "--id"), (["--id", "255"], "--id"),
    (["--mavlink", "tcp:1.2.3.4"], "--mavlink"), (["--mavlink", "COM3"], "--mavlink"),
    (["--mavlink", "/dev/ttyS0,1234"], "--mavlink"),
    (["--lat", "95"], "--lat"), (["--alt-m", "5"], "--alt-m"),
    (["--airspeed-mps", "20"], "--airspeed-mps"), (["--airspeed-mps", "90"], "--airspeed-mps"),
    (["--speed", "-1"], "--speed"), (["--signing-key", "abc"], "--signing-key"),
    (["--aircraft", "f16"], "--aircraft"), (["--aircraft", "nope"], "--aircraft"),
    (["--backend", "pointmass", "--aircraft", "f16"], "--aircraft"),
    (["--aircraft", "J3Cub"], "--airspeed-mps"),          # 50 m/s: past a Cub's 32
    (["--origin", "1,2,3,4"], "--origin"), (["--duration", "0"], "--duration"),
    (["--swarm", "a/b"], "--swarm"), (["--param", "WP_LOITER_RAD"], "--param"),
    (["--param", "X=nan"], "--param"),
])
def test_bad_flags_name_the_flag(extra: list[str], flag: str) -> None:
    with pytest.raises(ConfigError) as err:
        config(*extra)
    assert err.value.field == flag
    assert "\n" not in str(err.value)
