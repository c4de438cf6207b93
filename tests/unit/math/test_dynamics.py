"""Bodies of rdv/math/dynamics.py on small hand-checkable cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdv.math.dynamics import (
    AC_GAMMA,
    AC_POS,
    AC_PSI,
    AC_V,
    AC_Z,
    POSE_THETA,
    POSE_X,
    POSE_Y,
    U_ETA,
    U_FN,
    U_FT,
    CarParams,
    PointMassAircraftParams,
    car_rates,
    car_step,
    double_integrator_step,
    pointmass_aircraft_step,
    saturate,
    single_integrator_step,
    wrap_angle_rad,
)

pytestmark = pytest.mark.unit


def test_wrap_angle_half_open_interval():
    a = np.array([math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 0.5, -0.5, 2 * math.pi + 0.25])
    w = wrap_angle_rad(a)
    np.testing.assert_allclose(w, [math.pi, math.pi, math.pi, math.pi, 0.5, -0.5, 0.25],
                               atol=1e-12)
    assert ((w > -math.pi) & (w <= math.pi)).all()


def test_saturate_per_component():
    u = np.array([[3.0, -0.5], [-4.0, 2.0]])
    np.testing.assert_array_equal(saturate(u, 1.0), [[1.0, -0.5], [-1.0, 1.0]])
    np.testing.assert_array_equal(saturate(u, np.array([10.0, 1.0])), [[3.0, -0.5], [-4.0, 1.0]])
    assert saturate(u, None) is u
    with pytest.raises(ValueError):
        saturate(u, -1.0)


def test_single_integrator_step_positional_api_and_options():
    X = np.array([[0.0, 0.0], [1.0, 1.0]])
    U = np.array([[2.0, -3.0], [0.5, 0.0]])
    np.testing.assert_array_equal(single_integrator_step(X, U, 0.5), X + 0.5 * U)
    out = single_integrator_step(X, U, 0.5, saturation=1.0, drift=np.array([0.0, 10.0]))
    np.testing.assert_allclose(out, [[0.5, 4.5], [1.25, 6.0]])


def test_double_integrator_exact_under_constant_acceleration():
    x0, v0, a = np.array([[1.0, -2.0]]), np.array([[0.5, 0.0]]), np.array([[0.2, -1.0]])
    x, v = x0.copy(), v0.copy()
    dt, n = 0.1, 37
    for _ in range(n):
        x, v = double_integrator_step(x, v, a, dt)
    t = n * dt
    np.testing.assert_allclose(x, x0 + v0 * t + 0.5 * a * t * t, rtol=1e-12)
    np.testing.assert_allclose(v, v0 + a * t, rtol=1e-12)


def test_double_integrator_saturation_then_drift():
    x, v = np.zeros((2, 2)), np.zeros((2, 2))
    cmd = np.array([[5.0, -0.5], [-7.0, 3.0]])
    drift = np.array([[0.0, 1.0], [1.0, 1.0]])
    x1, v1 = double_integrator_step(x, v, cmd, 1.0, saturation=1.0, drift=drift)
    # Saturation clips each component to ±1; drift is added after, unclipped.
    np.testing.assert_allclose(v1, [[1.0, 0.5], [0.0, 2.0]])
    np.testing.assert_allclose(x1, 0.5 * v1)
    assert not x.any() and not v.any()          # inputs untouched


def test_car_rates_bicycle_is_dimensionally_right():
    p = CarParams(wheel_radius_m=0.1, wheelbase_m=0.5, max_steer_rad=1.2)
    v, w = car_rates(np.array([10.0]), np.array([math.atan(0.25)]), p)
    assert v[0] == pytest.approx(1.0)                   # r·ω_h
    assert w[0] == pytest.approx(1.0 * 0.25 / 0.5)      # v·tan φ / Ln, rad/s
    # The steering stop applies.
    _, w_lim = car_rates(np.array([10.0]), np.array([1.5]), p)
    assert w_lim[0] == pytest.approx(math.tan(1.2) / 0.5)


def test_car_straight_line_and_exact_circle():
    p = CarParams(wheel_radius_m=0.05, wheelbase_m=0.25, max_steer_rad=1.0)
    pose = np.array([[1.0, 2.0, math.pi / 4]])
    out = car_step(pose, np.array([20.0]), np.array([0.0]), 0.5, p)   # v = 1 m/s
    np.testing.assert_allclose(out[0], [1 + 0.5 / math.sqrt(2), 2 + 0.5 / math.sqrt(2),
                                        math.pi / 4], atol=1e-12)
    # Constant steering: a circle of radius Ln / tan φ; after one period, back home.
    phi = 0.4
    v = 1.0
    omega = v * math.tan(phi) / p.wheelbase_m
    period = 2 * math.pi / omega
    n = 7                                    # coarse steps: exact arcs need no small dt
    pose = np.array([[0.0, 0.0, 0.0]])
    quarter = None
    for k in range(n):
        pose = car_step(pose, np.array([v / p.wheel_radius_m]), np.array([phi]), period / n, p)
        if k == 0:
            quarter = pose.copy()
    np.testing.assert_allclose(pose[0, :2], [0.0, 0.0], atol=1e-12)
    R = p.wheelbase_m / math.tan(phi)
    # Every point lies on the circle centred at (0, R).
    assert math.hypot(quarter[0, POSE_X], quarter[0, POSE_Y] - R) == pytest.approx(R)
    assert -math.pi < pose[0, POSE_THETA] <= math.pi


def _level(n=1, v=20.0, psi=0.0):
    s = np.zeros((n, 6))
    s[:, AC_Z] = 100.0
    s[:, AC_V] = v
    s[:, AC_PSI] = psi
    return s


def test_aircraft_trimmed_level_flight_is_straight():
    p = PointMassAircraftParams(mass_kg=10.0)
    s = _level(psi=math.pi / 2)
    U = np.array([[0.0, p.mass_kg * p.g_mps2, 0.0]])
    for _ in range(100):
        s = pointmass_aircraft_step(s, U, 0.05, p)
    np.testing.assert_allclose(s[0, AC_POS], [0.0, 100.0, 100.0], atol=1e-9)
    assert s[0, AC_V] == pytest.approx(20.0)
    assert s[0, AC_GAMMA] == pytest.approx(0.0, abs=1e-12)


def test_aircraft_coordinated_turn_rate():
    p = PointMassAircraftParams(mass_kg=10.0)
    eta = math.radians(30.0)
    v = 25.0
    U = np.zeros((1, 3))
    U[0, U_FT], U[0, U_FN], U[0, U_ETA] = 0.0, p.mass_kg * p.g_mps2 / math.cos(eta), eta
    s = _level(v=v)
    T, dt = 4.0, 0.01
    for _ in range(round(T / dt)):
        s = pointmass_aircraft_step(s, U, dt, p)
    assert s[0, AC_GAMMA] == pytest.approx(0.0, abs=1e-9)       # lift balances weight
    assert s[0, AC_PSI] == pytest.approx(p.g_mps2 * math.tan(eta) / v * T, rel=1e-9)
    R = v * v / (p.g_mps2 * math.tan(eta))
    assert math.hypot(s[0, 0], s[0, 1] - R) == pytest.approx(R, rel=1e-6)


def test_aircraft_thrust_accelerates_and_guards_hold():
    p = PointMassAircraftParams(mass_kg=10.0, v_floor_mps=5.0)
    s = _level(v=20.0)
    U = np.array([[20.0, p.mass_kg * p.g_mps2, 0.0]])
    s1 = pointmass_aircraft_step(s, U, 1.0, p)
    assert s1[0, AC_V] == pytest.approx(22.0)                   # F_T/m = 2 m/s²
    # Strong braking never takes the airspeed below the model's floor.
    U[0, U_FT] = -1e4
    s2 = pointmass_aircraft_step(s, U, 1.0, p)
    assert s2[0, AC_V] == pytest.approx(5.0)
    assert s[0, AC_V] == 20.0                                    # input untouched
    U[0, U_FN] = 1e6                                             # huge lift: γ clamped
    s3 = pointmass_aircraft_step(s, U, 1.0, p)
    assert abs(s3[0, AC_GAMMA]) <= p.gamma_limit_rad + 1e-12


def test_params_validate():
    with pytest.raises(ValueError):
        CarParams(max_steer_rad=math.pi / 2)
    with pytest.raises(ValueError):
        CarParams(wheelbase_m=0.0)
    with pytest.raises(ValueError):
        PointMassAircraftParams(mass_kg=-1.0)
