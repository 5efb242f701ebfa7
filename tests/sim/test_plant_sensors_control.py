"""Sensor noise statistics, and the PID controller against disturbances and the Hill frame."""

from __future__ import annotations

import numpy as np
import pytest

from thrustalloc import allocator, load_config
from thrustalloc.errors import ConfigError
from thrustalloc.sim.attitude import attitude_error_deg, quat_mul
from thrustalloc.sim.body import Plant, RigidBody, State
from thrustalloc.sim.controller import Gains, Integral, PDController, PIDController
from thrustalloc.sim.plant import (
    ConstantForce,
    ConstantTorque,
    Environment,
    HillFrame,
    SensorNoise,
)

CFG = load_config("paper16")
BODY = RigidBody()
REST = State(np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))


def test_sensor_noise_has_the_stated_spread():
    noise = SensorNoise(attitude=1e-4, rate=2e-5, position=0.01, velocity=1e-3, seed=4)
    sensors = noise.sensors()
    s = State(
        np.array([1.0, 2.0, 3.0]),
        np.array([0.1, 0.0, -0.1]),
        np.array([np.cos(0.3), 0.0, np.sin(0.3), 0.0]),
        np.array([1e-3, 0.0, 0.0]),
    )
    k = 4000
    m = [sensors.measure(s) for _ in range(k)]
    for what, sigma in (("position", 0.01), ("velocity", 1e-3), ("rate", 2e-5)):
        err = np.array([getattr(x, what) for x in m]) - getattr(s, what)
        # per axis: zero mean within 5 standard errors, sd within 5 of its standard error
        assert np.all(np.abs(err.mean(axis=0)) < 5 * sigma / np.sqrt(k))
        assert np.all(np.abs(err.std(axis=0, ddof=1) - sigma) < 5 * sigma / np.sqrt(2 * k))
    # attitude: the rotation from true to measured, as a body-frame small angle
    qc = np.array([s.attitude[0], *(-s.attitude[1:])])
    theta = np.array([2 * quat_mul(qc, x.attitude)[1:] for x in m])
    assert np.all(np.abs(theta.std(axis=0, ddof=1) - 1e-4) < 5 * 1e-4 / np.sqrt(2 * k))
    assert all(abs(np.linalg.norm(x.attitude) - 1) < 1e-15 for x in m[:50])
    # seeded: the same seed gives the same stream, reset starts it again
    again = noise.sensors()
    np.testing.assert_array_equal(again.measure(s).position, m[0].position)
    sensors.reset()
    np.testing.assert_array_equal(sensors.measure(s).rate, m[0].rate)


def test_no_noise_measures_the_truth():
    m = SensorNoise().sensors().measure(REST)
    for name in ("position", "velocity", "attitude", "rate"):
        np.testing.assert_array_equal(getattr(m, name), getattr(REST, name))
    with pytest.raises(ConfigError, match="sensor noise rate: expected a finite number of rad/s"):
        SensorNoise(rate=-1.0)
    with pytest.raises(ConfigError, match="sensor noise seed"):
        SensorNoise(seed=-2)


def test_pid_without_integral_is_the_pd_controller():
    rng = np.random.default_rng(0)
    target = np.array([np.cos(0.4), 0.0, 0.0, np.sin(0.4)])
    pd = PDController(BODY, target, [5.0, 0.0, 0.0])
    pid = PIDController(BODY, target, [5.0, 0.0, 0.0])
    for k in range(5):
        q = rng.normal(size=4)
        s = State(
            rng.normal(size=3),
            rng.normal(size=3) * 0.1,
            q / np.linalg.norm(q),
            rng.normal(size=3) * 0.01,
        )
        np.testing.assert_allclose(pid(s, 0.1 * k), pd(s, 0.1 * k), rtol=1e-14, atol=1e-18)
    with pytest.raises(ConfigError, match="attitude_rate: expected a finite number >= 0"):
        Integral(attitude_rate=-0.1)


def hold(controller, env, duration=400.0, period=0.1, x0=None):
    """Closed loop: controller -> lp allocator -> plant with an environment; final state."""
    alloc = allocator("lp", CFG)
    plant = Plant(CFG, BODY, 0.01, environment=env)
    x = np.r_[np.zeros(6), 1.0, 0.0, 0.0, 0.0, np.zeros(3)] if x0 is None else x0.copy()
    for k in range(round(duration / period)):
        t = k * period
        w = controller(State.from_vector(x), t)
        f = np.clip(alloc.allocate(w).thrusts, CFG.f_min, CFG.f_max)
        plant.advance(x, f, np.full(CFG.n, period), period, t=t)
    return x


def test_integral_term_rejects_constant_disturbances():
    # 5e-5 N·m and 1 mN that the controller does not know: PD keeps an offset of
    # tau / (J w^2) and f / (m w^2); the integral drives both to zero
    env = Environment(None, [ConstantTorque([0.0, 0.0, 5e-5]), ConstantForce([1e-3, 0.0, 0.0])])
    identity = [1.0, 0.0, 0.0, 0.0]
    pd = PDController(BODY, identity, np.zeros(3))
    pid = PIDController(
        BODY, identity, np.zeros(3), integral=Integral(attitude_rate=0.02, position_rate=0.015)
    )
    a = hold(pd, env, duration=600.0, period=0.2)
    b = hold(pid, env, duration=600.0, period=0.2)
    g = Gains()
    offset_deg = np.degrees(5e-5 / (BODY.inertia[2, 2] * g.attitude_bandwidth**2))
    offset_m = 1e-3 / (BODY.mass * g.position_bandwidth**2)
    att_pd = float(attitude_error_deg(a[6:10], identity))
    assert att_pd == pytest.approx(offset_deg, rel=0.02)
    assert a[0] == pytest.approx(offset_m, rel=0.02)
    assert float(attitude_error_deg(b[6:10], identity)) < 0.01 * att_pd
    assert abs(b[0]) < 0.01 * offset_m


def test_feedforward_cancels_the_hill_frame_motion():
    # hold 10 m above the reference point (radial): CW pulls with 3 n^2 x; a PD loop in the
    # Hill frame sags by 3 n^2 x / w^2, the feed-forward of the environment holds it
    orbit = HillFrame()
    env = Environment(orbit)
    target = np.array([10.0, 0.0, 0.0])
    identity = [1.0, 0.0, 0.0, 0.0]
    x0 = np.r_[target, np.zeros(3), 1.0, 0.0, 0.0, 0.0, np.zeros(3)]
    plain = PIDController(BODY, identity, target, orbit=orbit)
    ff = PIDController(BODY, identity, target, orbit=orbit, feedforward=env.feedforward(BODY))
    a = hold(plain, env, x0=x0, duration=600.0, period=0.5)
    b = hold(ff, env, x0=x0, duration=600.0, period=0.5)
    sag = np.linalg.norm(a[0:3] - target)
    assert sag > 0.5 * 3 * orbit.mean_motion**2 * 10.0 / Gains().position_bandwidth ** 2
    assert np.linalg.norm(b[0:3] - target) < 0.01 * sag


def test_scenario_pulses_refuse_off_pulsing():
    # the loop hands the modulator the allocator's thrusts; off-pulsing takes F - f_max
    from thrustalloc.sim.modulator import check_pulses

    with pytest.raises(ConfigError, match="pulses: off_pulsing = true takes changes from full"):
        check_pulses({"mode": "remainder", "off_pulsing": True}, CFG, 0.1)
    check_pulses({"mode": "remainder", "off_pulsing": False}, CFG, 0.1)
