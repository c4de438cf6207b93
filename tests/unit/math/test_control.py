"""Controllers of rdv/math/control.py on small hand-checkable cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdv.math.control import (
    AircraftGains,
    CarGains,
    CarGatherGains,
    DoubleIntegratorGains,
    aircraft_control_step,
    aircraft_trim,
    car_command,
    car_control,
    car_gather_command,
    car_inverse,
    car_wheel_command,
    double_integrator_control,
    feasible_guidance,
    flight_jacobian_lambda,
    flight_jacobian_u,
    min_turning_radius_m,
    nadf_damping,
)
from rdv.math.dynamics import (
    AC_LAMBDA,
    AC_V,
    AC_Z,
    POSE_THETA,
    U_ETA,
    U_FN,
    CarParams,
    PointMassAircraftParams,
    car_step,
    double_integrator_step,
    flight_rates,
    flight_velocity,
    pointmass_aircraft_step,
    wrap_angle_rad,
)

pytestmark = pytest.mark.unit


# ----------------------------------------------------------------------------- NADF


def test_nadf_2d_hand_cases():
    uc = np.array([[2.0, 0.0]] * 4)
    vel = np.array([[1.0, 0.0],     # along the guidance: free
                    [-1.0, 0.0],    # against it: impeded
                    [0.0, 3.0],     # orthogonal: impeded
                    [1.0, 1.0]])    # mixed: only the orthogonal part
    np.testing.assert_allclose(nadf_damping(vel, uc),
                               [[0.0, 0.0], [-1.0, 0.0], [0.0, 3.0], [0.0, 1.0]])


def test_nadf_m_dimensional_is_projection_on_complement():
    rng = np.random.default_rng(1)
    uc = rng.normal(size=(50, 4))
    vel = rng.normal(size=(50, 4))
    un = nadf_damping(vel, uc)
    u_hat = uc / np.linalg.norm(uc, axis=1, keepdims=True)
    s = (u_hat * vel).sum(axis=1)
    perp = vel - s[:, None] * u_hat
    expected = perp + np.where(s < 0, s, 0.0)[:, None] * u_hat
    np.testing.assert_allclose(un, expected, atol=1e-12)
    # The complement part is orthogonal to Uc; eq. 43: Ẋᵀ Un ≥ 0.
    np.testing.assert_allclose((perp * uc).sum(axis=1), 0.0, atol=1e-12)
    assert ((vel * un).sum(axis=1) >= -1e-12).all()


def test_nadf_zero_guidance_damps_everything_without_nan():
    vel = np.array([[1.0, -2.0, 0.5], [0.0, 0.0, 0.0]])
    uc = np.array([[0.0, 0.0, 0.0], [1e-12, 0.0, 0.0]])
    un = nadf_damping(vel, uc)
    assert np.isfinite(un).all()
    np.testing.assert_array_equal(un, vel)
    # A single row keeps its shape.
    assert nadf_damping(np.array([1.0, 0.0]), np.array([0.0, 1.0])).shape == (2,)


def test_double_integrator_control_hand_value():
    g = DoubleIntegratorGains(b=2.0, Kd=150.0)
    u = double_integrator_control(np.array([[0.0, 1.0]]), np.array([[1.0, 0.0]]), g)
    np.testing.assert_allclose(u, [[1.0, -2.0 - 150.0]])
    plain = double_integrator_control(np.array([[0.0, 1.0]]), np.array([[1.0, 0.0]]),
                                      DoubleIntegratorGains(b=2.0, Kd=0.0))
    np.testing.assert_allclose(plain, [[1.0, -2.0]])                   # eq. 34


def test_nadf_sign_leaves_motion_along_guidance_free():
    """The erratum: with Φ(−Ucᵀ Ẋ), K_d = 150 does not slow motion along Uc. The steady
    speed along a constant Uc is |Uc|/b (as with plain damping), not |Uc|/(b + K_d)."""
    g = DoubleIntegratorGains(b=2.0, Kd=150.0)
    uc = np.array([[3.0, 4.0]])
    x, v = np.zeros((1, 2)), np.array([[0.0, -1.0]])         # starts partly against Uc
    for _ in range(4000):
        x, v = double_integrator_step(x, v, double_integrator_control(v, uc, g), 0.002)
    np.testing.assert_allclose(v, uc / 2.0, rtol=1e-6)


# ----------------------------------------------------------------------------- car


def test_car_inverse_hand_values_and_limits():
    m = CarParams(wheel_radius_m=0.1, wheelbase_m=0.5, max_steer_rad=1.0)
    wheel, phi = car_inverse(np.array([2.0, 0.0, 1.0]), np.array([1.0, 1.0, -100.0]), m)
    np.testing.assert_allclose(wheel, [20.0, 0.0, 10.0])
    assert phi[0] == pytest.approx(math.atan(0.5 * 1.0 / 2.0))    # tan φ = Ln·ω / v
    assert phi[1] == pytest.approx(1.0)                           # v = 0: steering at stop
    assert phi[2] == pytest.approx(-1.0)


def test_car_command_turns_the_short_way():
    g = CarGains(K1=0.5, K2=4.0)
    pose = np.array([[0.0, 0.0, math.radians(170.0)]])
    uc = np.array([[math.cos(math.radians(-170.0)), math.sin(math.radians(-170.0))]]) * 2.0
    v, w = car_command(pose, uc, g)
    assert v[0] == pytest.approx(1.0)
    assert w[0] == pytest.approx(4.0 * math.radians(20.0))       # +20°, not −340°
    v0, w0 = car_command(pose, np.zeros((1, 2)), g)              # no guidance: hold heading
    assert v0[0] == 0.0 and w0[0] == 0.0


@pytest.mark.parametrize("theta0_deg", [0.0, 120.0, -179.0])
def test_car_heading_converges_to_arg_uc(theta0_deg):
    g = CarGains(K1=0.5, K2=4.0)
    m = CarParams(max_steer_rad=math.radians(80.0))
    uc = np.array([[-1.0, 1.0]])                                  # arg Uc = 135°
    pose = np.array([[0.0, 0.0, math.radians(theta0_deg)]])
    for _ in range(300):                                          # 3 s = 12 / K2
        wheel, steer = car_control(pose, uc, g, m)
        pose = car_step(pose, wheel, steer, 0.01, m)
    err = wrap_angle_rad(pose[0, POSE_THETA] - math.atan2(1.0, -1.0))
    assert abs(err) < 1e-3


REAL = CarParams(max_steer_rad=math.radians(35.0))          # R_min = 0.25 / tan 35° = 0.357 m


def test_min_turning_radius():
    assert min_turning_radius_m(REAL) == pytest.approx(0.25 / math.tan(math.radians(35.0)))


def test_gather_law_hand_values():
    g = CarGatherGains(K1=0.5, K2=4.0, stop_m=0.1, hysteresis=0.2)
    pose = np.zeros((1, 3))
    v, phi, st = car_gather_command(pose, np.array([[2.0, 0.0]]), g, REAL)
    assert (v[0], phi[0]) == pytest.approx((1.0, 0.0))          # ahead: forward at K1·|Uc|
    v, phi, st = car_gather_command(pose, np.array([[-2.0, 0.0]]), g, REAL)
    assert (v[0], phi[0], st.direction[0]) == pytest.approx((-1.0, 0.0, -1.0))  # reverse
    v, phi, st = car_gather_command(pose, np.array([[0.08, 0.0]]), g, REAL)
    assert (v[0], phi[0], bool(st.stopped[0])) == (0.0, 0.0, True)   # d = 0.08 ≤ stop
    # 0.3 m to the left: inside the left turning circle (0.3 < 2·0.357): back off at full
    # lock, steering right, which turns the nose left (ω = v·tan φ / Ln > 0).
    v, phi, st = car_gather_command(pose, np.array([[0.0, 0.3]]), g, REAL)
    assert bool(st.turning[0]) and v[0] == pytest.approx(-0.15)
    assert phi[0] == pytest.approx(-REAL.max_steer_rad)
    # Off to the left and far: forward, slower by cos e, turning left at K2·e.
    e = math.atan2(0.5, 2.0)
    v, phi, _ = car_gather_command(pose, np.array([[2.0, 0.5]]), g, REAL)
    assert v[0] == pytest.approx(0.5 * math.hypot(2.0, 0.5) * math.cos(e))
    assert phi[0] == pytest.approx(math.atan2(0.25 * 4.0 * e, v[0]))      # tan φ = Ln·ω/v
    v, phi, _ = car_gather_command(pose, np.array([[2.0, 2.0]]), g, REAL)
    assert phi[0] == pytest.approx(REAL.max_steer_rad)                   # at the stop
    # Blocked ahead (the barrier lets it have 0.1 of 1 m/s): it backs off instead.
    v, _, st = car_gather_command(pose, np.array([[2.0, 0.0]]), g, REAL,
                                  speed_limits=(np.array([-0.6]), np.array([0.1])))
    assert bool(st.blocked[0]) and v[0] == pytest.approx(-0.6)
    # A stopped car stays stopped until its target is beyond the hysteresis band.
    _, _, st = car_gather_command(pose, np.array([[0.08, 0.0]]), g, REAL)
    v, _, st = car_gather_command(pose, np.array([[0.11, 0.0]]), g, REAL, st)
    assert v[0] == 0.0 and bool(st.stopped[0])
    v, _, st = car_gather_command(pose, np.array([[0.13, 0.0]]), g, REAL, st)
    assert v[0] > 0.0 and not bool(st.stopped[0])


def _drive(law: str, target: np.ndarray, theta0: float, seconds: float, dt: float = 0.01
           ) -> tuple[np.ndarray, float]:
    """One car following Uc = T − X (a fixed target, a = 1) with either law."""
    pose = np.array([[0.0, 0.0, theta0]])
    g = CarGatherGains(K1=0.5, K2=4.0, stop_m=0.05)
    state = None
    closest = math.inf
    for _ in range(round(seconds / dt)):
        uc = target[None, :] - pose[:, :2]
        if law == "gather":
            v, phi, state = car_gather_command(pose, uc, g, REAL, state)
            wheel, phi = car_wheel_command(v, phi, REAL)
        else:
            wheel, phi = car_control(pose, uc, CarGains(K1=0.5, K2=4.0), REAL)
        pose = car_step(pose, wheel, phi, dt, REAL)
        closest = min(closest, float(np.hypot(*(target - pose[0, :2]))))
    return pose[0], closest


@pytest.mark.parametrize("theta0_deg", [0.0, 90.0, 180.0, -135.0])
@pytest.mark.parametrize("target", [(0.0, 0.3), (-0.2, 0.1), (3.0, -2.0)])
def test_gather_law_reaches_any_target_and_stops(theta0_deg, target):
    T = np.array(target)
    pose, _ = _drive("gather", T, math.radians(theta0_deg), 60.0)
    assert float(np.hypot(*(T - pose[:2]))) <= 0.05 * 1.2 + 1e-9


def test_printed_law_with_a_steering_stop_orbits_a_target_inside_its_turning_circle():
    """Eqs. 49-50 at ±35°: the target 0.3 m abeam lies inside the left turning circle
    (centre 0.357 m to the left), so the car circles it and never comes within 0.25 m;
    the gathering law reaches it."""
    T = np.array([0.0, 0.3])
    _, closest = _drive("paper", T, 0.0, 60.0)
    assert closest > 0.25
    _, closest = _drive("gather", T, 0.0, 60.0)
    assert closest <= 0.06


# ----------------------------------------------------------------------------- aircraft


def _fd_jacobian(f, x, h=1e-6):
    cols = []
    for k in range(x.shape[1]):
        e = np.zeros_like(x)
        e[:, k] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.stack(cols, axis=2)


def test_aircraft_jacobians_match_finite_differences():
    rng = np.random.default_rng(2)
    p = PointMassAircraftParams(mass_kg=12.0)
    lam = np.column_stack([rng.uniform(15, 30, 6), rng.uniform(-0.3, 0.3, 6),
                           rng.uniform(-3, 3, 6)])
    U = np.column_stack([rng.uniform(-10, 10, 6), rng.uniform(80, 200, 6),
                         rng.uniform(-0.7, 0.7, 6)])
    np.testing.assert_allclose(flight_jacobian_lambda(lam), _fd_jacobian(flight_velocity, lam),
                               rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(flight_jacobian_u(lam, U, p),
                               _fd_jacobian(lambda u: flight_rates(lam, u, p), U),
                               rtol=1e-6, atol=1e-9)


def _fly(uc, lam0, T=40.0, dt=0.02, gains=None, p=None):
    p = p or PointMassAircraftParams()
    gains = gains or AircraftGains()
    s = np.zeros((1, 6))
    s[0, AC_Z] = 500.0
    s[0, AC_LAMBDA] = lam0
    U = aircraft_trim(s[:, AC_LAMBDA], p)
    worst_bank = 0.0
    speeds = []
    for _ in range(round(T / dt)):
        U = aircraft_control_step(s[:, AC_LAMBDA], U, uc, dt, gains, p)
        worst_bank = max(worst_bank, abs(U[0, U_ETA]))
        s = pointmass_aircraft_step(s, U, dt, p)
        speeds.append(s[0, AC_V])
    return s, U, worst_bank, np.array(speeds)


@pytest.mark.parametrize("uc", [
    [0.0, 25.0, 0.0],                  # 90° turn
    [-30.0, 3.0, 0.0],                 # nearly reverse course, faster
    [18.0, -10.0, 2.0],                # turn, slow down and climb
])
def test_aircraft_velocity_converges_to_feasible_uc(uc):
    gains = AircraftGains()
    uc = np.array([uc])
    s, U, bank, speeds = _fly(uc, [20.0, 0.0, 0.0], gains=gains)
    np.testing.assert_allclose(flight_velocity(s[:, AC_LAMBDA]), uc, atol=0.05)
    assert bank <= gains.bank_max_rad + 1e-12
    assert 0.0 <= U[0, U_FN] <= gains.normal_max_N
    assert speeds.min() >= gains.v_min_mps - 0.5 and speeds.max() <= gains.v_max_mps + 0.5


def test_aircraft_infeasible_uc_goes_to_nearest_feasible():
    gains = AircraftGains(v_min_mps=15.0)
    uc = np.array([[0.0, 3.0, 0.0]])                      # too slow to fly
    target = feasible_guidance(np.array([[20.0, 0.0, 0.0]]), uc, gains)
    np.testing.assert_allclose(target, [[0.0, 15.0, 0.0]], atol=1e-12)
    s, _, _, _ = _fly(uc, [20.0, 0.0, 0.0], gains=gains)
    np.testing.assert_allclose(flight_velocity(s[:, AC_LAMBDA]), target, atol=0.05)
    # A steep climb is limited to climb_max.
    steep = feasible_guidance(np.array([[20.0, 0.0, 0.0]]), np.array([[10.0, 0.0, 30.0]]),
                              gains)
    assert math.atan2(steep[0, 2], steep[0, 0]) == pytest.approx(gains.climb_max_rad)
    # No guidance at all: keep the present course at v_min.
    none = feasible_guidance(np.array([[20.0, 0.0, 1.0]]), np.zeros((1, 3)), gains)
    np.testing.assert_allclose(none, [[15 * math.cos(1.0), 15 * math.sin(1.0), 0.0]],
                               atol=1e-12)


def test_aircraft_trim_holds_flight():
    p = PointMassAircraftParams()
    lam = np.array([[22.0, 0.1, 0.3]])
    np.testing.assert_allclose(flight_rates(lam, aircraft_trim(lam, p), p)[:, :2], 0.0,
                               atol=1e-12)
    assert aircraft_trim(lam, p)[0, U_FN] == pytest.approx(p.mass_kg * p.g_mps2 * math.cos(0.1))


def test_gains_validate():
    with pytest.raises(ValueError):
        DoubleIntegratorGains(b=-1.0)
    with pytest.raises(ValueError):
        CarGains(K2=0.0)
    with pytest.raises(ValueError):
        AircraftGains(K_u=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError):
        AircraftGains(v_min_mps=20.0, v_max_mps=10.0)
