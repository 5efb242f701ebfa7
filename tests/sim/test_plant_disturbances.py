"""Disturbances: gravity gradient against its formula, constant torque and force, feed-forward."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError
from thrustalloc.sim.attitude import quat_to_matrix
from thrustalloc.sim.body import Plant, RigidBody, State
from thrustalloc.sim.plant import (
    ConstantForce,
    ConstantTorque,
    Environment,
    GravityGradient,
    HillFrame,
)

ORBIT = HillFrame()
N = ORBIT.mean_motion
ONE = ThrusterConfig(["x"], [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]], f_max=[0.04], f_min=[0.0])
INERTIA = np.array([[2.1, 0.12, -0.05], [0.12, 3.4, 0.2], [-0.05, 0.2, 2.7]])


def random_quaternion(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def gg_formula(t, q, J, orbit=ORBIT, rho=None):
    """3 mu / |r|^3 (r_hat x J r_hat), r_hat in body axes: written out independently."""
    theta = orbit.mean_motion * t
    h = np.array([orbit.radius, 0.0, 0.0]) + (np.zeros(3) if rho is None else rho)
    r_n = np.array(
        [
            np.cos(theta) * h[0] - np.sin(theta) * h[1],
            np.sin(theta) * h[0] + np.cos(theta) * h[1],
            h[2],
        ]
    )
    r_b = quat_to_matrix(q).T @ r_n
    u = r_b / np.linalg.norm(r_b)
    return 3 * orbit.mu / np.linalg.norm(r_b) ** 3 * np.cross(u, J @ u)


def state(q, position=(0.0, 0.0, 0.0)):
    return State(np.array(position, dtype=float), np.zeros(3), np.asarray(q), np.zeros(3))


def test_gravity_gradient_matches_the_formula():
    rng = np.random.default_rng(11)
    gg = GravityGradient(ORBIT)
    for _ in range(20):
        q = random_quaternion(rng)
        t = rng.uniform(0, ORBIT.period)
        got = gg.wrench(t, state(q), INERTIA)
        want = gg_formula(t, q, INERTIA)
        # on the orbit 3 mu / R^3 = 3 n^2: the formula of the brief
        np.testing.assert_allclose(3 * ORBIT.mu / ORBIT.radius**3, 3 * N**2, rtol=1e-15)
        np.testing.assert_allclose(got[:3], want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        assert np.all(got[3:] == 0.0)
        assert np.abs(want).max() > 1e-7  # a real torque, N·m
    # with the Hill-frame offset of a plant that moves in the Hill frame
    q = random_quaternion(rng)
    rho = np.array([50e3, -20e3, 10e3])
    got = gg.wrench(100.0, state(q, rho), INERTIA, ORBIT)[:3]
    np.testing.assert_allclose(got, gg_formula(100.0, q, INERTIA, rho=rho), rtol=1e-12)
    assert not np.allclose(got, gg.wrench(100.0, state(q, rho), INERTIA)[:3], rtol=1e-3)


def test_gravity_gradient_vanishes_on_principal_axes_along_the_radius():
    # body x (a principal axis of a diagonal inertia) along the radius: no torque
    gg = GravityGradient(ORBIT)
    got = gg.wrench(0.0, state([1.0, 0.0, 0.0, 0.0]), np.diag([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(got, 0.0, atol=1e-20)


def euler_with_gg(t_end, q0, w0, J):
    Jinv = np.linalg.inv(J)

    def f(t, y):
        q, w = y[:4] / np.linalg.norm(y[:4]), y[4:]
        tau = gg_formula(t, q, J)
        qw, qx, qy, qz = q
        qdot = 0.5 * np.array(
            [
                -qx * w[0] - qy * w[1] - qz * w[2],
                qw * w[0] + qy * w[2] - qz * w[1],
                qw * w[1] + qz * w[0] - qx * w[2],
                qw * w[2] + qx * w[1] - qy * w[0],
            ]
        )
        return np.r_[qdot, Jinv @ (tau - np.cross(w, J @ w))]

    return solve_ivp(f, (0, t_end), np.r_[q0, w0], method="DOP853", rtol=1e-12, atol=1e-14)


def test_kernel_integrates_the_gravity_gradient_torque():
    # free attitude motion under gravity gradient (no orbit for the translation): the
    # kernel against scipy on Euler's equations with the formula above
    rng = np.random.default_rng(5)
    q0 = random_quaternion(rng)
    w0 = np.array([1e-3, -2e-3, 5e-4])
    body = RigidBody(mass=50.0, inertia=INERTIA)
    plant = Plant(ONE, body, 0.01, environment=Environment(None, [GravityGradient(ORBIT)]))
    x = np.r_[np.zeros(6), q0, w0]
    duration, period = 600.0, 1.0
    for k in range(int(duration / period)):
        plant.advance(x, np.zeros(1), np.full(1, period), period, t=k * period)
    sol = euler_with_gg(duration, q0, w0, INERTIA)
    q_ref = sol.y[:4, -1] / np.linalg.norm(sol.y[:4, -1])
    np.testing.assert_allclose(x[10:13], sol.y[4:, -1], rtol=0, atol=1e-11)
    np.testing.assert_allclose(x[6:10] * np.sign(x[6] * q_ref[0]), q_ref, rtol=0, atol=1e-10)
    # the torque changed the rate by far more than the tolerance
    assert np.abs(x[10:13] - w0).max() > 1e-5


def test_constant_torque_spins_the_body_up():
    # a torque along a principal axis, from rest: omega = tau t / J, exactly
    body = RigidBody(mass=50.0, inertia=np.diag([1.0, 2.0, 4.0]))
    tau = np.array([0.0, 0.0, 2e-4])
    plant = Plant(ONE, body, 0.001, environment=Environment(None, [ConstantTorque(tau)]))
    x = np.r_[np.zeros(6), 1.0, 0.0, 0.0, 0.0, np.zeros(3)]
    for k in range(100):
        plant.advance(x, np.zeros(1), np.full(1, 0.1), 0.1, t=k * 0.1)
    # RK4 is exact for this motion; 10^4 steps add up round-off of ~1e-16 each
    np.testing.assert_allclose(x[10:13], tau / 4.0 * 10.0, rtol=1e-11, atol=1e-18)
    angle = 2 * np.arctan2(x[9], x[6])  # about z: theta = tau t^2 / (2 J)
    assert angle == pytest.approx(2e-4 / 4.0 * 100.0 / 2, rel=1e-11)


def test_constant_inertial_force_without_an_orbit():
    body = RigidBody()
    f = np.array([1e-3, -2e-3, 5e-4])
    plant = Plant(ONE, body, 0.001, environment=Environment(None, [ConstantForce(f)]))
    x = np.r_[np.zeros(6), 1.0, 0.0, 0.0, 0.0, np.zeros(3)]
    for k in range(50):
        plant.advance(x, np.zeros(1), np.full(1, 0.2), 0.2, t=k * 0.2)
    np.testing.assert_allclose(x[0:3], 0.5 * f / body.mass * 10.0**2, rtol=1e-12)
    np.testing.assert_allclose(x[3:6], f / body.mass * 10.0, rtol=1e-12)


def test_environment_packs_and_evaluates_what_it_holds():
    body = RigidBody(mass=20.0, inertia=INERTIA)
    env = Environment(
        ORBIT,
        [
            ConstantTorque([1e-5, 0, 0]),
            ConstantTorque([0, 2e-5, 0]),
            ConstantForce([1e-4, 0, 0], frame="body"),
            ConstantForce([0, 0, 3e-4]),
            GravityGradient(ORBIT),
        ],
    )
    rng = np.random.default_rng(2)
    q = random_quaternion(rng)
    s = State(np.array([5.0, -3.0, 1.0]), np.array([0.01, 0.0, -0.02]), q, np.zeros(3))
    t = 321.0
    w = env.wrench(t, s, body)
    gg = gg_formula(t, q, INERTIA, rho=s.position)
    np.testing.assert_allclose(w[:3], np.array([1e-5, 2e-5, 0]) + gg, rtol=1e-12)
    turn = quat_to_matrix(q).T @ ORBIT.to_hill(t).T  # Hill -> body
    np.testing.assert_allclose(w[3:], [1e-4, 0, 0] + turn @ [0, 0, 3e-4], rtol=1e-12)
    a = env.acceleration(t, s, body)
    np.testing.assert_allclose(
        a, ORBIT.acceleration(s.position, s.velocity) + turn.T @ w[3:] / 20.0, rtol=1e-12
    )
    # feed-forward is the opposite of all of it, in body axes
    ff = env.feedforward(body)(s, t)
    np.testing.assert_allclose(ff[:3], -w[:3], rtol=1e-15)
    np.testing.assert_allclose(turn.T @ ff[3:] / 20.0, -a, rtol=1e-12)
    v = env.vector()
    assert not v.flags.writeable
    assert v[12:15].tolist() == [1e-5, 2e-5, 0.0]


def test_bad_disturbances_are_refused():
    with pytest.raises(ConfigError, match="constant torque: expected 3 finite numbers"):
        ConstantTorque([1.0, 2.0])
    with pytest.raises(ConfigError, match="constant force frame: unknown 'hill'"):
        ConstantForce([1.0, 0.0, 0.0], frame="hill")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="gravity gradient orbit: expected a HillFrame"):
        GravityGradient(orbit=7e6)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"disturbances\[1\]: expected ConstantTorque"):
        Environment(None, [ConstantTorque(), "drag"])  # type: ignore[list-item]
    with pytest.raises(ConfigError, match="its orbit .* differs from the environment's"):
        Environment(ORBIT, [GravityGradient(HillFrame(radius=7e6))])
    with pytest.raises(ConfigError, match="at most one GravityGradient"):
        Environment(None, [GravityGradient(), GravityGradient()])
