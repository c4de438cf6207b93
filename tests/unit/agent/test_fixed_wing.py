"""Fixed-wing rendezvous, the pure pieces: loiter radius, orbit centres, the orbit
turn-rate law, the inversion into the gradient law's aim, the setpoints, ENU/NED frames,
telemetry → odometry, the orbit criterion (hand-checked), the scenario and CLI checks,
and a whole closed loop on the eq. 58 point mass."""

from __future__ import annotations

import argparse
import math
import textwrap

import numpy as np
import pytest

from rdv.agent.fixed_wing import odometry_from_telemetry
from rdv.comms.config import ConfigError
from rdv.kinds import KINDS, OdomView
from rdv.math.control import (
    aircraft_aim_velocity,
    aircraft_setpoints,
    aircraft_trim,
    enu_psi_rad,
    flight_jacobian_lambda,
    loiter_radius_m,
    ned_course_rad,
    ned_velocity_setpoint,
    orbit_centres,
    orbit_turn_rate,
)
from rdv.math.dynamics import flight_velocity
from rdv.math.guidance import guidance_and_neighbours
from rdv.math.metrics import enclosing_circle, orbit_convergence
from rdv.scenario import load_scenario
from rdv.world.core import world_params

FIXED_WING = KINDS["fixed_wing"]
_fw_params = FIXED_WING.control_params
fixed_wing_command = FIXED_WING.command

pytestmark = pytest.mark.unit

G = 9.81


# --------------------------------------------------------------------------- loiter radius


def test_loiter_radius_is_v_squared_over_g_tan_bank():
    assert loiter_radius_m(50.0, math.radians(45.0), G) == pytest.approx(2500.0 / G)
    assert loiter_radius_m(50.0, math.radians(30.0), G) == pytest.approx(441.40, abs=0.01)
    # Twice the speed: four times the radius.
    assert loiter_radius_m(100.0, 0.5, G) == pytest.approx(4 * loiter_radius_m(50.0, 0.5, G))
    for bad in ((0.0, 0.5), (50.0, 0.0), (50.0, math.pi / 2), (math.nan, 0.5)):
        with pytest.raises(ValueError):
            loiter_radius_m(*bad)


# --------------------------------------------------------------------------- orbit centres


def test_orbit_centre_is_left_of_the_velocity_at_R():
    P = np.array([[0.0, 0.0, 500.0], [10.0, 20.0, 700.0], [5.0, 5.0, 100.0]])
    V = np.array([[40.0, 0.0, 0.0], [0.0, 30.0, 1.0], [0.0, 0.0, 0.0]])
    O = orbit_centres(P, V, 100.0)
    np.testing.assert_allclose(O[0], [0.0, 100.0, 0.0])      # east-bound: centre north
    np.testing.assert_allclose(O[1], [-90.0, 20.0, 0.0])     # north-bound: centre west
    np.testing.assert_allclose(O[2], [5.0, 5.0, 0.0])        # no velocity: the point itself
    np.testing.assert_allclose(orbit_centres(P[0], V[0], 100.0), O[0])


def test_a_circling_aircraft_has_a_fixed_orbit_centre():
    R, c = 300.0, np.array([1000.0, -200.0])
    th = np.linspace(0.0, 2 * np.pi, 17)
    P = np.stack([c[0] + R * np.cos(th), c[1] + R * np.sin(th)], axis=1)
    V = 50.0 * np.stack([-np.sin(th), np.cos(th)], axis=1)    # counter-clockwise
    np.testing.assert_allclose(orbit_centres(P, V, R)[:, :2], np.tile(c, (17, 1)), atol=1e-9)


# --------------------------------------------------------------------------- the turn law


def lam(v=50.0, gamma=0.0, psi=0.0):
    return np.array([v, gamma, psi])


def test_turn_rate_loiters_when_there_is_no_guidance():
    R = 400.0
    assert orbit_turn_rate(lam(), np.zeros(2), R, 0.3, 1.0) == pytest.approx(50.0 / R)


def test_turn_rate_moves_the_orbit_centre_at_uc_when_aligned():
    R = 400.0
    for speed in (5.0, 25.0, 49.0):
        rate = orbit_turn_rate(lam(psi=0.3), speed * np.array([math.cos(0.3), math.sin(0.3)]),
                               R, 0.3, 1.0)
        # ȯ = (v − Rψ̇)ê: the orbit centre moves along Uc at |Uc| (a single integrator)
        assert 50.0 - R * rate == pytest.approx(speed)
    # Saturated: never faster than the aircraft (straight flight).
    assert orbit_turn_rate(lam(), np.array([80.0, 0.0]), R, 0.3, 1.0) == pytest.approx(0.0)


def test_turn_rate_never_moves_the_orbit_centre_against_uc_when_near():
    R, rng = 400.0, np.random.default_rng(4)
    for _ in range(200):
        psi = rng.uniform(-np.pi, np.pi)
        uc = rng.uniform(-50.0, 50.0, 2)
        uc *= min(1.0, 49.0 / np.linalg.norm(uc))             # |Uc| < v: the near regime
        rate = orbit_turn_rate(lam(psi=psi), uc, R, 0.3, 1.0)
        o_dot = (50.0 - R * rate) * np.array([math.cos(psi), math.sin(psi)])
        assert o_dot @ uc >= -1e-9
        assert 0.0 <= rate <= 50.0 / R + 1e-12                # left turns only, ≤ loiter


def test_far_away_it_steers_the_short_way_and_respects_the_limit():
    R = 400.0
    right = orbit_turn_rate(lam(psi=0.0), np.array([0.0, -500.0]), R, 0.3, 0.2)
    left = orbit_turn_rate(lam(psi=0.0), np.array([0.0, 500.0]), R, 0.3, 0.2)
    assert right == pytest.approx(50.0 / R - 0.3)             # (v − 0)/R + k·(−1)
    assert left == pytest.approx(0.2)                          # clipped at the limit


# --------------------------------------------------------------------------- the gradient law


def test_aim_velocity_makes_the_gradient_law_ask_for_the_turn_rate():
    p = _fw_params({})
    k_psi = p.gains.k_lambda()[2]
    for rate, gamma in ((0.1, 0.0), (-0.05, 0.03), (0.0, -0.02)):
        L = np.array([[48.0, 0.01, 1.0]])
        aim = aircraft_aim_velocity(L, rate, 50.0, gamma, p.gains)
        grad = np.einsum("nij,ni->nj", flight_jacobian_lambda(L), aim - flight_velocity(L))
        assert k_psi * grad[0, 2] == pytest.approx(rate, rel=1e-9, abs=1e-12)
        assert np.linalg.norm(aim) == pytest.approx(50.0)
        assert math.asin(aim[0, 2] / 50.0) == pytest.approx(gamma)


def test_setpoints_of_trim_and_of_a_coordinated_turn():
    p = _fw_params({})
    L = np.array([50.0, 0.0, 0.7])
    sp = aircraft_setpoints(L, aircraft_trim(L, p.model)[0], p.model, 2.0)
    np.testing.assert_allclose(sp, [50.0, 0.0, 0.0, 0.0], atol=1e-12)
    eta = math.radians(30.0)
    m = p.model.mass_kg
    U = np.array([0.0, m * G / math.cos(eta), eta])            # level: F_N cos η = m g
    v_cmd, g_cmd, rate, bank = aircraft_setpoints(L, U, p.model, 2.0)
    assert rate == pytest.approx(G * math.tan(eta) / 50.0)     # ψ̇ = g tan η / v
    assert g_cmd == pytest.approx(0.0, abs=1e-12) and bank == eta
    assert v_cmd == pytest.approx(50.0)


def test_the_law_settles_on_the_loiter_bank():
    """Zero guidance: U integrates to the bank of the R orbit, tan η = v²/(g R)."""
    p = _fw_params({"interface": "attitude"})
    state = None
    for k in range(200):
        u, state = fixed_wing_command(np.zeros(3), OdomView(
            t=0.05 * k, position=np.array([0.0, 0.0, 600.0]),
            velocity=np.array([50.0, 0.0, 0.0]), heading=0.0, aux=np.zeros(0)), p, state)
    assert u[3] == pytest.approx(math.atan(50.0 ** 2 / (G * p.loiter_radius_m)), abs=2e-3)
    assert u[2] == pytest.approx(50.0 / p.loiter_radius_m, rel=1e-2)


# --------------------------------------------------------------------------- frames


def test_enu_ned_heading_and_velocity():
    assert ned_course_rad(0.0) == pytest.approx(math.pi / 2)         # east
    assert ned_course_rad(math.pi / 2) == pytest.approx(0.0)         # north
    assert ned_course_rad(math.pi) == pytest.approx(-math.pi / 2)    # west
    for psi in (-3.0, -1.0, 0.0, 0.5, 2.5):
        assert enu_psi_rad(ned_course_rad(psi)) == pytest.approx(psi)
    vn, ve, vd = ned_velocity_setpoint(50.0, 0.0, math.pi / 2)        # due north
    assert (vn, ve, vd) == pytest.approx((50.0, 0.0, 0.0), abs=1e-12)
    vn, ve, vd = ned_velocity_setpoint(50.0, math.radians(5.0), 0.0)  # east, climbing
    assert vn == pytest.approx(0.0, abs=1e-12) and ve > 49.0 and vd < 0.0


def test_a_left_turn_in_enu_banks_left_in_ned():
    """ψ̇ > 0 (ENU, counter-clockwise) is sent as yaw_rate −ψ̇; the vehicle's coordinated
    bank atan(V·yaw_rate/g) is then −η: left wing down (NED roll is right-wing-down +)."""
    from types import SimpleNamespace

    from rdv.uav_bridge.inner_loops import course_hold_bank

    eta = math.radians(25.0)
    psi_dot = G * math.tan(eta) / 50.0
    s = SimpleNamespace(airspeed_mps=50.0, course_rad=0.3)    # what the course loop reads
    # (the bridge uses g = 9.80665)
    assert course_hold_bank(0.3, s, turn_rate_ff_rps=-psi_dot) == pytest.approx(-eta, rel=1e-3)


def test_odometry_from_telemetry_rejects_what_is_unusable():
    o = odometry_from_telemetry(3, 7, 12.5, (100.0, -50.0, 600.0), (0.0, 50.0, -1.0))
    assert o is not None and o.kind == "fixed_wing" and o.body == 3 and o.t == 12.5
    assert o.heading == pytest.approx(math.pi / 2)                   # flying north
    assert odometry_from_telemetry(3, 7, 1.0, None, (0.0, 1.0, 0.0)) is None
    assert odometry_from_telemetry(3, 7, 1.0, (math.nan, 0.0, 0.0), (0.0, 1.0, 0.0)) is None
    assert odometry_from_telemetry(3, 7, 1.0, (0.0, 0.0, 0.0), (math.inf, 1.0, 0.0)) is None
    assert odometry_from_telemetry(3, 7, math.nan, (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)) is None
    still = odometry_from_telemetry(3, 7, 1.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert still is not None and still.heading is None


def test_geodetic_fix_to_the_swarm_enu_frame():
    """The link's local frame: one geodetic origin; 1 km east and 2 km north of it,
    300 m above, is ENU (1000, 2000, 300) to a few cm."""
    from rdv.math.geodesy import GeodeticPoint, geodetic_to_ned, ned_to_geodetic
    from rdv.mavlink.link import Telemetry

    origin = GeodeticPoint.from_degrees(47.4, 8.5, 400.0)
    lat, lon, alt = ned_to_geodetic(2000.0, 1000.0, -300.0, origin)
    t = Telemetry()
    t.north_m, t.east_m, t.down_m = geodetic_to_ned(lat, lon, alt, origin)
    np.testing.assert_allclose(t.position_enu_m, (1000.0, 2000.0, 300.0), atol=0.05)


# --------------------------------------------------------------------------- criterion


def test_enclosing_circle_hand_checked():
    c, r = enclosing_circle(np.array([[3.0, 4.0]]))
    assert r == 0.0 and tuple(c) == (3.0, 4.0)
    c, r = enclosing_circle(np.array([[0.0, 0.0], [2.0, 0.0]]))
    np.testing.assert_allclose(c, [1.0, 0.0]) and r == pytest.approx(1.0)
    c, r = enclosing_circle(np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]]))  # right angle
    np.testing.assert_allclose(c, [2.0, 1.5]) and r == pytest.approx(2.5)
    s = 600.0                                                                # equilateral
    c, r = enclosing_circle(np.array([[0.0, 0.0], [s, 0.0], [s / 2, s * math.sqrt(3) / 2]]))
    assert r == pytest.approx(s / math.sqrt(3))
    np.testing.assert_allclose(c, [s / 2, s / (2 * math.sqrt(3))])
    c, r = enclosing_circle(np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 1.0]]))  # obtuse
    np.testing.assert_allclose(c, [5.0, 0.0]) and r == pytest.approx(5.0)
    c, r = enclosing_circle(np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]]))  # collinear
    np.testing.assert_allclose(c, [1.5, 0.0]) and r == pytest.approx(1.5)
    with pytest.raises(ValueError):
        enclosing_circle(np.zeros((0, 2)))


def test_orbit_criterion_hand_checked():
    R, d = 441.0, 100.0
    # Three aircraft on the R orbit round (1000, 2000), any phases, any altitudes.
    th = np.array([0.1, 2.0, 2.3])
    on_orbit = np.stack([1000 + R * np.cos(th), 2000 + R * np.sin(th), [600, 700, 800]], 1)
    ok = orbit_convergence(on_orbit, R, d)
    assert ok.converged and ok.spread_m <= R + 1e-9 and ok.limit_m == R + d
    # Bunched at one phase: also within R + δ of one centre.
    assert orbit_convergence(on_orbit[[1, 2]], R, d).converged
    # One aircraft 1.2 km away from the other two: no centre holds all three.
    far = np.array([[0.0, 0.0, 600.0], [0.0, 50.0, 700.0], [1200.0, 0.0, 800.0]])
    bad = orbit_convergence(far, R, d)
    assert not bad.converged and bad.spread_m == pytest.approx(math.hypot(600, 25) * 1.0,
                                                               rel=0.05)
    # Exactly at the limit: two aircraft 2(R + δ) apart.
    edge = np.array([[0.0, 0.0], [2 * (R + d), 0.0]])
    assert orbit_convergence(edge, R, d).converged
    assert not orbit_convergence(edge * 1.001, R, d).converged


# --------------------------------------------------------------------------- closed loop


def test_three_point_mass_aircraft_rendezvous_and_orbit():
    """The whole agent-side chain (orbit centres → eq. 4 → turn law → eqs. 61-64 →
    setpoints) on three eq. 58 aircraft whose inner loops follow the setpoints."""
    p = _fw_params({"interface": "attitude"})
    spec = FIXED_WING
    pos = np.array([[0.0, 0.0, 600.0], [1500.0, 300.0, 700.0], [600.0, 1400.0, 800.0]])
    L = np.array([[50.0, 0.0, 0.0], [50.0, 0.0, 1.6], [50.0, 0.0, 3.1]])
    states: list = [None] * 3
    dt, hit = 0.1, None
    for k in range(int(240 / dt)):
        V = flight_velocity(L)
        O = spec.guidance_point(pos, V, p)
        for i in range(3):
            others = [j for j in range(3) if j != i]
            uc, _ = guidance_and_neighbours(O[i], O[others], 20.0, 2, 0.08)
            u, states[i] = fixed_wing_command(uc, OdomView(
                t=k * dt, position=pos[i], velocity=V[i], heading=None, aux=np.zeros(0)),
                p, states[i])
            L[i, 0] += (u[0] - L[i, 0]) * dt / 2.0
            L[i, 1] += (u[1] - L[i, 1]) * dt / 1.0
            L[i, 2] += u[2] * dt
        pos += V * dt
        if orbit_convergence(pos, p.loiter_radius_m, 150.0).converged:
            hit = hit if hit is not None else k * dt
        else:
            hit = None
    assert hit is not None and hit < 120.0, hit
    O = spec.guidance_point(pos, flight_velocity(L), p)
    assert np.ptp(O[:, :2], axis=0).max() < 30.0                 # one common centre
    r = np.linalg.norm(pos[:, :2] - O[:, :2].mean(axis=0), axis=1)
    np.testing.assert_allclose(r, p.loiter_radius_m, rtol=0.05)  # orbiting at R
    np.testing.assert_allclose(pos[:, 2], [600.0, 700.0, 800.0], atol=5.0)  # altitudes held


# --------------------------------------------------------------------------- scenario, CLI


AIR = """
dim = 3
geodetic_origin = [47.4, 8.5, 400.0]
[agent_defaults]
kind = "fixed_wing"
[[agents]]
id = 1
position = [0.0, 0.0, 600.0]
[[agents]]
id = 2
position = [3000.0, 0.0, 700.0]
heading = 3.14
"""


def write(tmp_path, text):
    p = tmp_path / "air.toml"
    p.write_text(textwrap.dedent(text))
    return p


def test_shipped_aircraft_scenario():
    s = load_scenario("aircraft")
    assert len(s.vehicle_agents) == 4 and s.geodetic_origin is not None
    assert s.loiter_radius_m == pytest.approx(93.4, abs=0.1)         # 23 m/s at 30°
    assert world_params(s).bodies == ()                   # the world keeps only the clock
    assert all(a.vehicle.aircraft == "J3Cub" and a.vehicle.backend == "jsbsim"
               for a in s.agents)
    P = np.array([a.pose.position for a in s.agents])
    assert min(np.linalg.norm(P[i, :2] - P[j, :2]) for i in range(4) for j in range(i)) > 1000


@pytest.mark.parametrize("edit, field", [
    (lambda t: t.replace("geodetic_origin = [47.4, 8.5, 400.0]\n", ""), "geodetic_origin"),
    (lambda t: t.replace("geodetic_origin = [47.4, 8.5, 400.0]",
                         "geodetic_origin = [47.4]"), "geodetic_origin"),
    (lambda t: t.replace("geodetic_origin = [47.4, 8.5, 400.0]",
                         "geodetic_origin = [95.0, 8.5]"), "geodetic_origin"),
    (lambda t: t.replace("dim = 3", "dim = 2").replace(", 600.0]", "]").replace(
        ", 700.0]", "]"), "dim"),
    (lambda t: t.replace("id = 1", "id = 0"), "agents[0].id"),
    (lambda t: t.replace("[0.0, 0.0, 600.0]", "[0.0, 0.0, 5000.0]"), "agents[0].position"),
    (lambda t: t.replace("heading = 3.14", "heading = 3.14\naircraft = \"f16\""),
     "agents[1].aircraft"),
    (lambda t: t.replace("heading = 3.14", "heading = 3.14\nbackend = \"xplane\""),
     "agents[1].backend"),
    (lambda t: t.replace("heading = 3.14", "heading = 3.14\n[agents.control]\n"
                         "loiter_radius_m = 900.0"), "loiter_radius_m"),
    (lambda t: t.replace("kind = \"fixed_wing\"", "kind = \"fixed_wing\"\n[agent_defaults"
                         ".control]\nloiter_radius_m = 100.0"), "control.loiter_radius_m"),
])
def test_bad_aircraft_scenarios_name_the_file_and_field(tmp_path, edit, field):
    path = write(tmp_path, edit(AIR))
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert field in str(err.value) and "air.toml" in str(err.value), str(err.value)


def cli_args(**kw):
    from rdv.agent.cli import add_arguments

    p = argparse.ArgumentParser()
    add_arguments(p)
    argv = ["--insecure"]
    for k, v in kw.items():
        argv += [f"--{k.replace('_', '-')}", str(v)]
    return p.parse_args(argv)


def test_agent_cli_builds_a_fixed_wing_config(tmp_path):
    from rdv.agent.cli import config_from_args
    from rdv.agent.fixed_wing import FixedWingConfig

    path = write(tmp_path, AIR)
    cfg = config_from_args(cli_args(swarm="s", id=2, scenario=path,
                                    mavlink="udpout:127.0.0.1:14561"))
    assert isinstance(cfg, FixedWingConfig)
    assert cfg.params.agent_id == 2 and cfg.mavlink == "udpout:127.0.0.1:14561"
    assert math.degrees(cfg.origin.lat_rad) == pytest.approx(47.4)
    cfg = config_from_args(cli_args(swarm="s", id=5, kind="fixed_wing",
                                    mavlink="udpin:127.0.0.1:14562", origin="10,20,5"))
    assert math.degrees(cfg.origin.lon_rad) == pytest.approx(20.0) and cfg.origin.alt_m == 5


@pytest.mark.parametrize("url", ["tcp:127.0.0.1:5760", "tcpin:0.0.0.0:5760",
                                 "/dev/ttyAMA0", "/dev/ttyAMA0,921600",
                                 "serial:/dev/ttyAMA0:921600", "udp:0.0.0.0:14550"])
def test_agent_cli_takes_every_mavlink_transport(url):
    """What rdv up (or a user) hands the agent reaches the link as given; the endpoint is
    opened only when the agent runs (tests/integration/agent/test_fixed_wing_transports.py)."""
    from rdv.agent.cli import config_from_args

    cfg = config_from_args(cli_args(swarm="s", id=5, kind="fixed_wing", mavlink=url,
                                    origin="10,20,5"))
    assert cfg.mavlink == url


@pytest.mark.parametrize("kw, field", [
    ({"id": 2, "kind": "fixed_wing", "origin": "1,2"}, "--mavlink"),
    ({"id": 2, "kind": "fixed_wing", "mavlink": "udpout:127.0.0.1:1"}, "--origin"),
    ({"id": 2, "kind": "fixed_wing", "mavlink": "tcp:x", "origin": "1,2"}, "--mavlink"),
    ({"id": 2, "kind": "fixed_wing", "mavlink": "ttyUSB0", "origin": "1,2"}, "--mavlink"),
    ({"id": 2, "kind": "fixed_wing", "mavlink": "/dev/ttyUSB0,5", "origin": "1,2"},
     "--mavlink"),
    ({"ids": "1-2", "kind": "fixed_wing", "mavlink": "udpout:127.0.0.1:1", "origin": "1,2"},
     "--ids"),
    ({"id": 0, "kind": "fixed_wing", "mavlink": "udpout:127.0.0.1:1", "origin": "1,2"},
     "--id"),
    ({"id": 2, "mavlink": "udpout:127.0.0.1:1"}, "--mavlink"),
])
def test_agent_cli_rejects_bad_fixed_wing_flags(kw, field):
    from rdv.agent.cli import config_from_args

    with pytest.raises(ConfigError) as err:
        config_from_args(cli_args(swarm="s", **kw))
    assert err.value.field == field, str(err.value)


def test_rdv_up_starts_each_bridge_at_the_scenario_pose():
    from rdv.deploy.up import vehicle_bridge_args
    from rdv.math.geodesy import GeodeticPoint, geodetic_to_enu

    s = load_scenario("aircraft")
    a = s.agent(2)                                  # [2200, 220, 550], heading π (west)
    argv = vehicle_bridge_args("sw", s, a, 14600)
    opt = {argv[k]: argv[k + 1] for k in range(1, len(argv) - 1) if argv[k].startswith("--")}
    assert argv[0] == "uav-bridge" and opt["--id"] == "2" and opt["--clock"] == "world"
    assert opt["--mavlink"] == "udpin:127.0.0.1:14600" and opt["--aircraft"] == "J3Cub"
    enu = geodetic_to_enu(math.radians(float(opt["--lat"])), math.radians(float(opt["--lon"])),
                          float(opt["--alt-m"]), s.geodetic_origin)
    np.testing.assert_allclose(enu, (2200.0, 220.0, 550.0), atol=0.01)
    # MSL = origin + z, plus the Earth's curvature over 2.2 km of tangent plane: d²/2R.
    assert float(opt["--alt-m"]) == pytest.approx(400.0 + 550.0 + 2211.0 ** 2 / 12.74e6,
                                                  abs=0.05)
    assert float(opt["--heading-deg"]) == pytest.approx(90.0 - 180.0, abs=0.01)  # west
    lat, lon, alt = (float(x) for x in opt["--origin"].split(","))
    assert GeodeticPoint.from_degrees(lat, lon, alt) == s.geodetic_origin


def test_rdv_up_refuses_lockstep_for_aircraft():
    from rdv.deploy.up import UpConfig

    s = load_scenario("aircraft")
    with pytest.raises(ConfigError) as err:
        UpConfig(scenario=s, swarm="sw", timeout_s=10.0, speed=0.0)
    assert err.value.field == "--speed"
    assert UpConfig(scenario=s, swarm="sw", timeout_s=10.0, speed=8.0).speed == 8.0


def test_a_nan_guidance_raises_and_leaves_the_integrator_alone():
    p = _fw_params({})
    view = OdomView(t=0.0, position=np.array([0.0, 0.0, 600.0]),
                    velocity=np.array([50.0, 0.0, 0.0]), heading=0.0, aux=np.zeros(0))
    _, state = fixed_wing_command(np.zeros(3), view, p, None)
    bad = OdomView(t=0.05, position=view.position, velocity=view.velocity, heading=0.0,
                   aux=np.zeros(0))
    with pytest.raises(ValueError):
        fixed_wing_command(np.array([math.nan, 0.0, 0.0]), bad, p, state)
    _t, (U, _alt) = state
    assert np.isfinite(U).all()


def test_reposition_leads_the_own_orbit_centre_by_uc_tau_at_most_d():
    """interface reposition: u = (c_x, c_y, h, R, 0) with c = o + clip(Uc·τ, ≤ D)."""
    p = _fw_params({"reposition_lead_s": 5.0, "reposition_max_lead_m": 1000.0})
    view = OdomView(t=0.0, position=np.array([100.0, 200.0, 600.0]),
                    velocity=np.array([50.0, 0.0, 0.0]), heading=0.0, aux=np.zeros(0))
    R = p.loiter_radius_m
    u, state = fixed_wing_command(np.array([10.0, 0.0, 0.0]), view, p, None)
    assert u == pytest.approx([100.0 + 50.0, 200.0 + R, 600.0, R, 0.0])   # o = X + R·left
    u, _ = fixed_wing_command(np.array([0.0, 1000.0, 0.0]), view, p, state)
    assert u[:2] == pytest.approx([100.0, 200.0 + R + 1000.0])             # capped at D
    assert u[2] == 600.0                                                   # held altitude
    with pytest.raises(ConfigError):
        _fw_params({"interface": "velocity"})
