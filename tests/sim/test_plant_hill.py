"""Hill-frame translation: the kernel against closed-form CW and an inertial two-body run."""

from __future__ import annotations

import os

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError
from thrustalloc.sim.body import Plant, RigidBody
from thrustalloc.sim.plant import ConstantForce, Environment, HillFrame, cw_state

LONG = os.environ.get("THRUSTALLOC_LONG") == "1"
ORBIT = HillFrame()
N = ORBIT.mean_motion
BODY = RigidBody()
# one thruster, never fired: the plant's thrust path with zero thrust
ONE = ThrusterConfig(["x"], [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]], f_max=[0.04], f_min=[0.0])


def fly(env, r0, v0, duration, period=0.1, step=0.001, attitude=(1.0, 0.0, 0.0, 0.0)):
    """Integrate ``duration`` s in control periods, as the run loop does; the final x."""
    plant = Plant(ONE, BODY, step, environment=env)
    x = np.r_[r0, v0, attitude, 0.0, 0.0, 0.0].astype(float)
    steps = int(duration // period)
    for k in range(steps):
        plant.advance(x, np.zeros(1), np.full(1, period), period, t=k * period)
    rest = duration - steps * period
    if rest > 0:  # the last, shorter period
        plant.advance(x, np.zeros(1), np.full(1, rest), rest, t=steps * period)
    return x


def cw_ode(accel):
    def f(t, y):
        a = accel(t)
        return np.r_[
            y[3:6],
            3 * N * N * y[0] + 2 * N * y[4] + a[0],
            -2 * N * y[3] + a[1],
            -N * N * y[2] + a[2],
        ]

    return f


def relative_error(got, want):
    return float(np.abs(got - want).max() / np.abs(want).max())


R0 = np.array([12.0, -30.0, 4.0])
V0 = np.array([0.02, -0.01, 0.005])
ACCEL = np.array([2e-6, -3e-6, 1.5e-6])  # m/s²: 0.1 to 0.15 mN on 50 kg


def test_closed_form_cw_solves_the_cw_equations():
    # the closed form against scipy at tight tolerance, with and without a constant push
    for accel in (np.zeros(3), ACCEL):
        t = 4000.0
        sol = solve_ivp(
            cw_ode(lambda _t, a=accel: a),
            (0, t),
            np.r_[R0, V0],
            method="DOP853",
            rtol=1e-13,
            atol=1e-12,
        )
        r, v = cw_state(N, t, R0, V0, accel)
        assert relative_error(r, sol.y[:3, -1]) < 1e-11
        assert relative_error(v, sol.y[3:, -1]) < 1e-11


@pytest.mark.parametrize("accel", [np.zeros(3), ACCEL], ids=["free drift", "constant force"])
def test_kernel_cw_matches_the_closed_form_at_the_sim_step(accel):
    # RK4 at the scenario's 1 ms step, in 0.1 s control periods: 1e-9 relative
    duration = ORBIT.period if LONG else 600.0
    env = Environment(ORBIT, [ConstantForce(accel * BODY.mass)])
    x = fly(env, R0, V0, duration)
    r, v = cw_state(N, duration, R0, V0, accel)
    assert relative_error(x[0:3], r) < 1e-9
    assert relative_error(x[3:6], v) < 1e-9
    # the motion is not trivial: it moved by much more than the tolerance
    assert np.abs(r - R0).max() > 1.0


def test_body_force_is_turned_into_the_rotating_hill_frame():
    # a force fixed in the (inertially fixed) body is fixed in inertial space, so it turns
    # backwards in the Hill frame: a_H = R_z(nt)^T f / m; against scipy with that push
    f_b = np.array([1e-4, 5e-5, -2e-5])
    env = Environment(ORBIT, [ConstantForce(f_b, frame="body")])
    duration = 1500.0
    x = fly(env, R0, V0, duration, step=0.01)
    accel = lambda t: ORBIT.to_hill(t) @ f_b / BODY.mass  # noqa: E731
    sol = solve_ivp(
        cw_ode(accel), (0, duration), np.r_[R0, V0], method="DOP853", rtol=1e-13, atol=1e-12
    )
    assert relative_error(x[0:6], sol.y[:, -1]) < 1e-9
    # and not what a force fixed in the Hill frame would give
    r_fixed, _ = cw_state(N, duration, R0, V0, f_b / BODY.mass)
    assert relative_error(x[0:3], r_fixed) > 1e-3


def nonlinear_minus_cw(scale):
    nl = Environment(HillFrame(model="nonlinear"))
    cw = Environment(ORBIT)
    r0, v0 = R0 * scale, V0 * scale
    a = fly(nl, r0, v0, ORBIT.period, period=10.0, step=0.1)
    b = fly(cw, r0, v0, ORBIT.period, period=10.0, step=0.1)
    return relative_error(a[0:3], b[0:3])


def test_nonlinear_reduces_to_cw_for_small_separations():
    # the difference is of the order |rho| / R, and shrinks in proportion to the separation
    d1, d2 = nonlinear_minus_cw(1.0), nonlinear_minus_cw(0.01)
    assert d1 < 1e-4
    assert 50 < d1 / d2 < 200
    assert d2 < 1e-6


def two_body(t_end, r0, v0, mu):
    def f(_t, y):
        r = y[:3]
        return np.r_[y[3:], -mu * r / np.linalg.norm(r) ** 3]

    return solve_ivp(f, (0, t_end), np.r_[r0, v0], method="DOP853", rtol=1e-13, atol=1e-9)


def test_nonlinear_matches_an_inertial_two_body_propagation_for_large_separations():
    # 20 km radial, 50 km behind, 5 km out of plane, metres per second apart: CW is far off
    orbit = HillFrame(model="nonlinear")
    rho0 = np.array([20e3, -50e3, 5e3])
    rhod0 = np.array([3.0, -40.0, 2.0])
    duration = orbit.period
    x = fly(Environment(orbit), rho0, rhod0, duration, period=10.0, step=0.1)
    r_n, v_n = orbit.inertial_state(0.0, rho0, rhod0)
    sol = two_body(duration, r_n, v_n, orbit.mu)
    rho, rhod = orbit.hill_state(duration, sol.y[:3, -1], sol.y[3:, -1])
    # scipy's error on the 6.8e6 m inertial radius is ~1e-6 m; 1e-8 of the separation
    sep = np.linalg.norm(rho)
    assert np.linalg.norm(x[0:3] - rho) < 1e-8 * sep
    assert np.linalg.norm(x[3:6] - rhod) < 1e-8 * np.linalg.norm(rhod)
    r_cw, _ = cw_state(orbit.mean_motion, duration, rho0, rhod0)
    assert np.linalg.norm(r_cw - rho) > 1e-2 * sep


def test_inertial_and_hill_states_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(5):
        t = rng.uniform(0, 1e4)
        rho, rhod = rng.normal(size=3) * 1e3, rng.normal(size=3)
        r, v = ORBIT.inertial_state(t, rho, rhod)
        back = ORBIT.hill_state(t, r, v)
        np.testing.assert_allclose(back[0], rho, atol=1e-8)
        np.testing.assert_allclose(back[1], rhod, atol=1e-11)
    # the reference point itself moves on the circle at n R
    r, v = ORBIT.inertial_state(0.0, np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(v, [0.0, N * ORBIT.radius, 0.0])


def test_python_acceleration_is_the_kernel_equation():
    cw = ORBIT.acceleration(R0, V0)
    np.testing.assert_allclose(
        cw, [3 * N**2 * R0[0] + 2 * N * V0[1], -2 * N * V0[0], -(N**2) * R0[2]], rtol=1e-15
    )
    nl = HillFrame(model="nonlinear").acceleration(R0, V0)
    # the exact relative gravity, computed the naive way (loses 6 digits to cancellation)
    r = np.array([ORBIT.radius, 0, 0]) + R0
    g = -ORBIT.mu * r / np.linalg.norm(r) ** 3 + ORBIT.mu / ORBIT.radius**2 * np.array([1, 0, 0])
    naive = g + np.array([2 * N * V0[1] + N**2 * R0[0], -2 * N * V0[0] + N**2 * R0[1], 0.0])
    np.testing.assert_allclose(nl, naive, rtol=1e-6)


def test_bad_orbits_are_refused():
    with pytest.raises(ConfigError, match="orbit radius: expected a finite number of m > 0"):
        HillFrame(radius=-1.0)
    with pytest.raises(ConfigError, match="orbit model: unknown 'kepler'"):
        HillFrame(model="kepler")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="mean_motion"):
        HillFrame.from_mean_motion(0.0)
    with pytest.raises(ConfigError, match="position: expected 3 finite numbers"):
        ORBIT.acceleration([1.0, np.nan, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ConfigError, match="environment orbit: expected a HillFrame"):
        Environment(orbit="leo")  # type: ignore[arg-type]
    assert HillFrame.from_mean_motion(ORBIT.mean_motion).radius == pytest.approx(ORBIT.radius)


def test_a_plant_with_an_environment_needs_the_time():
    from thrustalloc.errors import OptionError

    plant = Plant(ONE, BODY, 0.001, environment=Environment(ORBIT))
    x = np.r_[R0, V0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    with pytest.raises(OptionError, match="pass t=<start of the period, s>"):
        plant.advance(x, np.zeros(1), np.full(1, 0.1), 0.1)
