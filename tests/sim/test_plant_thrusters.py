"""Real thrusters: execution errors against the paper's CDOP formula, response, impulse bit."""

from __future__ import annotations

import numpy as np
import pytest

from thrustalloc import allocator, load_config, load_demands
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError
from thrustalloc.execution_errors import predicted_mean_square, sample_errors
from thrustalloc.sim.body import Plant, RigidBody
from thrustalloc.sim.plant import ExecutionErrors, ThrusterResponse

CFG = load_config("paper16")
MODELS = [
    ("additive", {"sigma": 1e-3}),
    ("proportional", {"relative": 0.05}),
    ("direction", {"angle": 0.03}),
]


def allocations():
    demands = load_demands("paper-table1")
    for name in ("pinv", "lp"):
        a = allocator(name, CFG)
        for w in demands.wrenches:
            yield a.allocate(w)


@pytest.mark.parametrize(("error", "sizes"), MODELS, ids=[m[0] for m in MODELS])
def test_wrench_error_spread_matches_the_cdop_formula(error, sizes):
    # a campaign of firings of each allocation of the paper's demands: the mean square of
    # E = C - D' F' against the analytic value of the Monte Carlo command (for "additive":
    # |C - D F|^2 + sigma^2 CDOP^2), within 5 standard errors
    samples = 2000
    size = next(iter(sizes.values()))
    checked = 0
    for k, result in enumerate(allocations()):
        sampler = ExecutionErrors(**sizes, seed=k).sampler(CFG)
        mask = np.zeros(CFG.n, dtype=bool)
        mask[list(result.active)] = True
        sq = np.empty(samples)
        for j in range(samples):
            thrusts, D = sampler.draw(result.thrusts, mask)
            E = result.requested - D @ thrusts
            sq[j] = E @ E
        predicted = predicted_mean_square(CFG, result, error=error, size=size)
        se = sq.std(ddof=1) / np.sqrt(samples)
        assert abs(sq.mean() - predicted) < 5 * se, (k, sq.mean(), predicted, se)
        # the spread is the execution error's, not the allocation's own residual
        assert predicted > 4 * float(result.residual @ result.residual)
        checked += 1
    assert checked == 10


@pytest.mark.parametrize(("error", "sizes"), MODELS, ids=[m[0] for m in MODELS])
def test_draws_follow_the_monte_carlo_random_stream(error, sizes):
    # one firing after another from the same seed gives the wrench errors that
    # thrustalloc.execution_errors.sample_errors draws in one vectorised batch
    result = allocator("lp", CFG).allocate(load_demands("paper-table1").wrenches[2])
    size = next(iter(sizes.values()))
    ref = sample_errors(
        CFG,
        result.thrusts,
        result.active,
        error=error,
        size=size,
        samples=40,
        rng=np.random.default_rng([7, 1]),
    )
    sampler = ExecutionErrors(**sizes).sampler(CFG, seed=[7, 1])
    mask = np.zeros(CFG.n, dtype=bool)
    mask[list(result.active)] = True
    ours = []
    for _ in range(40):
        thrusts, D = sampler.draw(result.thrusts, mask)
        ours.append(CFG.D @ result.thrusts - D @ thrusts)
    np.testing.assert_allclose(np.array(ours), ref, rtol=0, atol=1e-15)
    assert np.abs(ref).max() > 1e-5
    sampler.reset()
    again, _ = sampler.draw(result.thrusts, mask)
    first, _ = ExecutionErrors(**sizes).sampler(CFG, seed=[7, 1]).draw(result.thrusts, mask)
    np.testing.assert_array_equal(again, first)


def test_errors_leave_idle_thrusters_and_exact_models_alone():
    sampler = ExecutionErrors(sigma=1e-3, relative=0.1, angle=0.1).sampler(CFG)
    F = np.zeros(CFG.n)
    F[[0, 5]] = 0.02
    thrusts, D = sampler.draw(F)  # firing: those above ACTIVE_RTOL * f_max
    idle = np.ones(CFG.n, dtype=bool)
    idle[[0, 5]] = False
    assert np.all(thrusts[idle] == 0.0) and np.all(thrusts[~idle] != 0.02)
    np.testing.assert_allclose(D[:, idle], CFG.D[:, idle], atol=1e-15)
    # a tilted direction stays a unit vector at exactly the angle
    e = D[3:, [0, 5]].T
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0, rtol=1e-15)
    np.testing.assert_allclose(np.sum(e * CFG.directions[[0, 5]], axis=1), np.cos(0.1))
    assert ExecutionErrors().exact and not ExecutionErrors(angle=1e-3).exact


def test_bad_error_models_are_refused():
    with pytest.raises(ConfigError, match="errors sigma: expected a finite number of N >= 0"):
        ExecutionErrors(sigma=-1e-3)
    with pytest.raises(ConfigError, match="errors angle: expected at most pi/2"):
        ExecutionErrors(angle=2.0)
    with pytest.raises(ConfigError, match="errors seed: expected an integer >= 0"):
        ExecutionErrors(seed=1.5)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"thrusts: expected shape \(16,\)"):
        ExecutionErrors(sigma=1.0).sampler(CFG).draw(np.zeros(3))
    with pytest.raises(ConfigError, match="rise_time: expected a finite number of s >= 0"):
        ThrusterResponse(rise_time=float("inf"))
    with pytest.raises(ConfigError, match="min_impulse_bit"):
        ThrusterResponse(min_impulse_bit=-1.0)


# ---------------------------------------------------------------------- response
def pulse_train(response, commands, period, dt=0.001):
    """Impulse of each period for a sequence of (level, on_time) commands on 1 thruster."""
    state = response.state(1)
    out = []
    for level, on in commands:
        on_t = state.gate(np.array([level]), np.array([on]), period)
        if on_t[0] >= period:
            durations, thrusts = np.array([period]), np.array([[level]])
        else:
            durations = np.array([on_t[0], period - on_t[0]])
            thrusts = np.array([[level], [0.0]])
        d, f = state.shape(durations, thrusts, dt)
        out.append(float(d @ f[:, 0]))
    return np.array(out)


def test_first_order_pulse_delivers_its_analytic_impulse():
    tr, tf, c, T, P = 0.012, 0.025, 0.04, 0.06, 0.1
    imp = pulse_train(ThrusterResponse(rise_time=tr, fall_time=tf), [(c, T), (0.0, 0.0)], P)
    f_T = c * (1 - np.exp(-T / tr))
    first = c * (T - tr * (1 - np.exp(-T / tr))) + f_T * tf * (1 - np.exp(-(P - T) / tf))
    f_P = f_T * np.exp(-(P - T) / tf)
    second = f_P * tf * (1 - np.exp(-P / tf))  # the tail carries into the next period
    np.testing.assert_allclose(imp, [first, second], rtol=1e-13)
    assert second > 1e-6
    # all of the impulse arrives in the end: c T less the rise, plus the whole tail
    assert imp.sum() == pytest.approx(first + second)


def test_first_order_response_approaches_a_steady_command():
    # held on: F(t) = c (1 - e^(-t/tau)); its impulse over [0, t] is c (t - tau (1 - e^(-t/tau)))
    tr, c, P = 0.05, 0.04, 0.1
    imp = pulse_train(ThrusterResponse(rise_time=tr), [(c, P)] * 20, P)
    t = P * np.arange(1, 21)
    np.testing.assert_allclose(np.cumsum(imp), c * (t - tr * (1 - np.exp(-t / tr))), rtol=1e-13)
    np.testing.assert_allclose(imp[-1], c * P, rtol=1e-14)


def test_instant_response_is_the_command():
    imp = pulse_train(ThrusterResponse(), [(0.04, 0.03), (0.02, 0.1)], 0.1)
    np.testing.assert_allclose(imp, [0.04 * 0.03, 0.02 * 0.1], rtol=1e-15)


def test_minimum_impulse_bit():
    # a closed valve ignores commands below the bit; an open one shuts after the short time
    mib = 0.04 * 0.02
    commands = [(0.04, 0.019), (0.04, 0.021), (0.04, 0.1), (0.04, 0.005), (0.04, 0.005)]
    imp = pulse_train(ThrusterResponse(min_impulse_bit=mib), commands, 0.1)
    np.testing.assert_allclose(imp, [0.0, 0.04 * 0.021, 0.004, 0.04 * 0.005, 0.0], rtol=1e-15)


# ---------------------------------------------------------------------- in the plant
def single_thruster_plant(**kw):
    cfg = ThrusterConfig(["x"], [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]], f_max=[0.04], f_min=[0.0])
    return Plant(cfg, RigidBody(mass=10.0), 0.001, **kw)


def test_plant_delivers_the_shaped_impulse():
    # a thruster through the centre of mass: velocity = impulse / mass, exactly
    plant = single_thruster_plant(response=ThrusterResponse(rise_time=0.01, fall_time=0.02))
    x = np.r_[np.zeros(6), 1.0, 0.0, 0.0, 0.0, np.zeros(3)]
    impulse = 0.0
    on_times = [0.05, 0.0, 0.1, 0.07, 0.0]
    for k, on in enumerate(on_times):
        impulse += plant.advance(x, np.array([0.04]), np.array([on]), 0.1, t=0.1 * k)[0]
    assert x[3] * 10.0 == pytest.approx(impulse, rel=1e-13)
    shaped = pulse_train(ThrusterResponse(0.01, 0.02), [(0.04, on) for on in on_times], 0.1)
    assert impulse == pytest.approx(shaped.sum(), rel=1e-14)
    assert abs(impulse - 0.04 * sum(on_times)) > 1e-5  # not the ideal impulse


def test_plant_with_exact_models_integrates_as_before():
    cfg = CFG
    body = RigidBody()
    rng = np.random.default_rng(1)
    plain = Plant(cfg, body, 0.001)
    extra = Plant(cfg, body, 0.001, errors=ExecutionErrors(), response=ThrusterResponse())
    x1 = np.r_[np.zeros(6), 1.0, 0.0, 0.0, 0.0, np.zeros(3)]
    x2 = x1.copy()
    for _ in range(5):
        levels = rng.uniform(0, 0.04, cfg.n)
        on = rng.uniform(0, 0.1, cfg.n)
        i1 = plain.advance(x1, levels, on, 0.1)
        i2 = extra.advance(x2, levels, on, 0.1)
        np.testing.assert_array_equal(i1, i2)
    np.testing.assert_array_equal(x1, x2)


def test_plant_execution_errors_are_seeded_and_change_the_motion():
    def run(seed):
        plant = Plant(CFG, RigidBody(), 0.001, errors=ExecutionErrors(sigma=2e-3, seed=seed))
        x = np.r_[np.zeros(6), 1.0, 0.0, 0.0, 0.0, np.zeros(3)]
        imp = sum(
            plant.advance(x, np.full(CFG.n, 0.01), np.full(CFG.n, 0.1), 0.1) for _ in range(3)
        )
        return x, imp

    a, ia = run(1)
    b, ib = run(1)
    c, _ = run(2)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ia, ib)
    assert np.abs(a - c).max() > 1e-7
    # the fuel counts what the thrusters really gave
    assert not np.allclose(ia, 0.01 * 0.3)
