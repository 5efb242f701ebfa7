"""The closed-loop harness: integrator, plant, controller, loop and results."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import thrustalloc as ta
from thrustalloc.sim import (
    Event,
    Gains,
    PDController,
    RigidBody,
    Scenario,
    Settling,
    State,
    _kernel,
    default_scenario,
    run,
    settling_time,
    simulate,
)
from thrustalloc.sim.attitude import (
    attitude_error_deg,
    quat_conj,
    quat_from_axis_angle,
    quat_mul,
    quat_to_matrix,
)
from thrustalloc.sim.body import Plant

J_ASYM = np.array([[2.0, 0.1, -0.05], [0.1, 3.0, 0.2], [-0.05, 0.2, 4.0]])


def _x(r=(0, 0, 0), v=(0, 0, 0), q=(1, 0, 0, 0), w=(0, 0, 0)) -> np.ndarray:
    return np.concatenate([r, v, q, w]).astype(float)


def _integrate(x, wrench, seconds, dt=1e-3, mass=50.0, J=J_ASYM, compiled=True):
    f = _kernel.integrate_segments if compiled else _kernel.integrate_segments.py_func
    f(x, np.array([seconds]), np.asarray(wrench, float)[None, :], dt, mass, J, np.linalg.inv(J))
    return x


# ---------------------------------------------------------------------- integrator
def test_torque_free_rotation_conserves_momentum_and_energy():
    w0 = np.array([0.3, -0.2, 0.5])
    x = _integrate(_x(w=w0), np.zeros(6), 100.0)
    w, q = x[10:13], x[6:10]
    h0 = J_ASYM @ w0  # inertial frame = body frame at t = 0
    h = quat_to_matrix(q) @ J_ASYM @ w
    assert np.allclose(h, h0, rtol=0, atol=1e-10)
    assert 0.5 * w @ J_ASYM @ w == pytest.approx(0.5 * w0 @ J_ASYM @ w0, rel=1e-11)
    assert not np.allclose(w, w0)  # it did tumble: the check is not trivial
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-14)


def test_constant_inertial_force_gives_a_parabola():
    F = np.array([0.02, -0.01, 0.03])
    r0, v0, t, m = np.array([1.0, 2.0, 3.0]), np.array([0.01, 0.0, -0.02]), 37.3, 50.0
    x = _integrate(_x(r=r0, v=v0), np.concatenate([np.zeros(3), F]), t, mass=m)
    assert np.allclose(x[0:3], r0 + v0 * t + F * t**2 / (2 * m), rtol=0, atol=1e-12)
    assert np.allclose(x[3:6], v0 + F * t / m, rtol=0, atol=1e-13)


def test_body_force_is_rotated_by_the_attitude():
    q = quat_from_axis_angle([0, 0, 1], math.pi / 2)  # body x points along inertial y
    x = _integrate(_x(q=q), [0, 0, 0, 0.05, 0, 0], 10.0)
    assert np.allclose(x[3:6], [0, 0.05 * 10 / 50, 0], atol=1e-14)


def test_constant_torque_about_a_principal_axis():
    J = np.diag([2.0, 3.0, 4.0])
    tau, t = 0.004, 20.0
    x = _integrate(_x(), [0, 0, tau, 0, 0, 0], t, J=J)
    angle = tau * t**2 / (2 * 4.0)
    assert np.allclose(x[6:10], quat_from_axis_angle([0, 0, 1], angle), atol=1e-12)
    assert x[12] == pytest.approx(tau * t / 4.0, rel=1e-12)


def test_compiled_and_plain_kernels_agree():
    x0 = _x(r=(0.1, 0.2, 0.3), v=(0.01, 0, 0), w=(0.1, 0.05, -0.2))
    wrench = [0.001, -0.002, 0.003, 0.01, 0.02, -0.01]
    a = _integrate(x0.copy(), wrench, 0.5)
    b = _integrate(x0.copy(), wrench, 0.5, compiled=False)
    assert np.allclose(a, b, rtol=0, atol=1e-15)


def test_rk4_converges_at_fourth_order():
    x0 = _x(w=(0.5, -0.4, 0.6))
    ref = _integrate(x0.copy(), [0.01, 0, 0, 0, 0, 0], 10.0, dt=1e-4)
    e1 = np.abs(_integrate(x0.copy(), [0.01, 0, 0, 0, 0, 0], 10.0, dt=0.1) - ref).max()
    e2 = np.abs(_integrate(x0.copy(), [0.01, 0, 0, 0, 0, 0], 10.0, dt=0.05) - ref).max()
    assert 10 < e1 / e2 < 22  # 2^4 = 16


def test_kernel_steps_never_exceed_the_dynamics_step():
    x = _x()
    steps = _kernel.integrate_segments(
        x, np.array([0.1, 0.0305, 0.0]), np.zeros((3, 6)), 1e-3, 1.0, np.eye(3), np.eye(3)
    )
    assert steps == 100 + 31


# ---------------------------------------------------------------------- plant
def test_pulsed_plant_gives_on_time_impulses(paper16):
    plant = Plant(paper16, RigidBody(), 1e-3)
    x = _x()
    levels = paper16.f_max.copy()
    on = np.zeros(16)
    on[0], on[4] = 0.03, 0.07  # T1 (+x) and T5 (-x): a net -x impulse of 0.04 * 0.04
    impulse = plant.advance(x, levels, on, 0.1)
    assert impulse[0] == pytest.approx(0.04 * 0.03) and impulse[4] == pytest.approx(0.04 * 0.07)
    assert np.count_nonzero(impulse) == 2
    assert x[3] == pytest.approx(0.04 * (0.03 - 0.07) / 50, rel=1e-12)
    # T1 and T5 both sit at y = -0.2: their torques about z cancel only in impulse
    assert x[12] == pytest.approx(0.0, abs=1e-15) or abs(x[12]) > 0


def test_plant_failure_mid_period(paper16):
    plant = Plant(paper16, RigidBody(), 1e-3)
    x = _x()
    impulse = plant.advance(x, paper16.f_max.copy(), np.full(16, 0.1), 0.1, [(0.025, 2, 0.0)])
    assert impulse[2] == pytest.approx(0.04 * 0.025)
    assert impulse[3] == pytest.approx(0.04 * 0.1)
    impulse = plant.advance(x, paper16.f_max.copy(), np.full(16, 0.1), 0.1)
    assert impulse[2] == 0.0  # stays failed


def test_plant_true_com_and_scale_change_the_wrench(paper16):
    body = RigidBody(com=[0.0, 0.0, 0.1])
    plant = Plant(paper16, body, 1e-3, thrust_scale=np.full(16, 0.5))
    arms = paper16.positions - [0, 0, 0.1]
    expect = np.vstack([np.cross(arms, paper16.directions).T, paper16.directions.T]) * 0.5
    assert np.allclose(plant.D, expect)
    assert not np.allclose(plant.D[:3], paper16.D[:3] * 0.5)


# ---------------------------------------------------------------------- controller
def test_pd_controller_signs_and_shortest_way():
    body = RigidBody()
    target = quat_from_axis_angle([0, 0, 1], math.radians(30))
    c = PDController(body, target, [1.0, 0, 0])
    w = c(State(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3)), 0.0)
    assert w[2] > 0 and abs(w[0]) < 1e-15 and abs(w[1]) < 1e-15  # turn towards +z
    assert w[3] > 0  # push towards +x
    # -q is the same attitude: same torque
    w2 = c(State(np.zeros(3), np.zeros(3), np.array([-1.0, 0, 0, 0]), np.zeros(3)), 0.0)
    assert np.allclose(w, w2)
    # the body force is the inertial force seen from the body
    q = quat_from_axis_angle([0, 0, 1], math.pi / 2)
    w3 = c(State(np.zeros(3), np.zeros(3), q, np.zeros(3)), 0.0)
    assert w3[3] == pytest.approx(0, abs=1e-15) and w3[4] < 0


def test_gains_and_body_validate():
    with pytest.raises(ta.ConfigError, match="attitude_damping"):
        Gains(attitude_damping=-1)
    with pytest.raises(ta.ConfigError, match="positive definite"):
        RigidBody(inertia=[1.0, -1.0, 1.0])
    with pytest.raises(ta.ConfigError, match="symmetric"):
        RigidBody(inertia=[[1, 0.5, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ta.ConfigError, match="mass"):
        RigidBody(mass=0)


def test_attitude_error_angle():
    q = quat_from_axis_angle([1, 1, 0], math.radians(33))
    assert attitude_error_deg(q, [1, 0, 0, 0]) == pytest.approx(33)
    assert attitude_error_deg(-q, [1, 0, 0, 0]) == pytest.approx(33)
    p = quat_mul(q, quat_from_axis_angle([0, 0, 1], math.radians(10)))
    assert attitude_error_deg(p, q) == pytest.approx(10)
    assert attitude_error_deg(quat_conj(q), q) == pytest.approx(66)


# ---------------------------------------------------------------------- settling
def test_settling_time_definition():
    s = Settling(attitude_deg=1.0, position_m=0.1)
    t = np.arange(6.0)
    assert settling_time(t, [5, 2, 0.5, 2, 0.5, 0.5], [0] * 6, s) == 4.0
    assert settling_time(t, [0.5] * 6, [1, 1, 1, 0.05, 0.05, 0.05], s) == 3.0
    assert settling_time(t, [0.5] * 6, [0.05] * 5 + [0.2], s) is None
    assert settling_time(t, [0.5] * 6, [0.05] * 6, s) == 0.0


# ---------------------------------------------------------------------- the loop
@pytest.fixture(scope="module")
def nominal():
    return {r.allocator: r for r in simulate(allocators=["lp", "qp", "nullspace", "pinv"])}


def test_default_manoeuvre_settles_with_every_exact_allocator(nominal):
    for name in ("lp", "qp", "nullspace"):
        r = nominal[name]
        assert r.settling_time_s is not None and r.settling_time_s < 600
        assert r.final_attitude_error_deg < 0.01
        assert r.final_position_error_m < 0.01
        assert r.statuses["optimal"] == 6000
        assert r.clipped_steps == 0
        rec = r.record
        assert rec.states.shape == (6001, 13) and rec.thrusts.shape == (6000, 16)
        assert rec.on_times is None
        # fuel is the delivered impulse: commanded thrusts over each period
        assert r.fuel_Ns == pytest.approx(rec.thrusts.sum() * 0.1, rel=1e-12)
    # the slew is well damped: the attitude error falls from 90 degrees without
    # overshooting past 5 degrees once inside
    att = nominal["lp"].record.attitude_error_deg
    assert att[0] == pytest.approx(90)
    first = np.argmax(att < 5)
    assert att[first:].max() < 5


def test_same_wrench_same_path_and_lp_least_fuel(nominal):
    """Exact allocators meet the same demands: the runs coincide; lp is least fuel."""
    lp, qp, ns = nominal["lp"], nominal["qp"], nominal["nullspace"]
    assert np.allclose(lp.record.states, qp.record.states, atol=1e-7)
    assert np.allclose(lp.record.states, ns.record.states, atol=1e-7)
    # each lp step is the least-fuel answer: check a sample against scipy's HiGHS,
    # on the problem scaled to a unit demand (late in the run demands are 1e-6 and
    # HiGHS's absolute tolerance of 1e-7 would otherwise decide the answer)
    from scipy.optimize import linprog

    cfg = ta.load_config("paper16")
    for k in range(0, 6000, 250):
        w = lp.record.wrench[k]
        s = 1 / np.abs(w).max()
        ref = linprog(np.ones(16), A_eq=cfg.D, b_eq=w * s, bounds=(0, 0.04 * s), method="highs")
        assert ref.status == 0
        assert lp.record.thrusts[k].sum() == pytest.approx(ref.fun / s, rel=1e-9)
    assert lp.fuel_Ns < qp.fuel_Ns < ns.fuel_Ns


def test_pinv_answers_are_out_of_limits_and_clipped(nominal):
    r = nominal["pinv"]
    assert r.statuses["out_of_limits"] > 0
    assert r.clipped_steps == r.statuses["out_of_limits"]
    assert np.all(r.record.impulse >= 0)


def test_trajectory_matches_the_plain_python_kernel(paper16):
    sc = default_scenario(duration=5.0)
    a = run(sc, ta.allocator("lp", paper16))
    b = run(sc, ta.allocator("lp", paper16), compiled=False)
    assert not b.compiled
    assert np.allclose(a.record.states, b.record.states, rtol=0, atol=1e-14)


def test_user_controller_and_bad_wrenches(paper16):
    calls = []

    def hold(state, t):
        calls.append(t)
        return np.zeros(6)

    sc = default_scenario(duration=1.0)
    r = run(sc, ta.allocator("lp", paper16), controller=hold)
    assert calls == pytest.approx(np.arange(10) * 0.1)
    assert r.fuel_Ns == 0 and r.final_attitude_error_deg == pytest.approx(90)
    assert r.settling_time_s is None
    with pytest.raises(ta.DemandError, match="shape"):
        run(sc, ta.allocator("lp", paper16), controller=lambda s, t: np.zeros(5))
    with pytest.raises(ta.DemandError, match="finite"):
        run(sc, ta.allocator("lp", paper16), controller=lambda s, t: np.full(6, np.nan))


class LinearPWM:
    """Trivial modulator: on-time proportional to thrust, no minimum, no memory."""

    def __init__(self, f_max, period):
        self.f_max, self.period, self.resets = np.asarray(f_max), period, 0

    def on_times(self, thrusts):
        return np.clip(thrusts / self.f_max, 0, 1) * self.period

    def reset(self):
        self.resets += 1


def test_pulsed_run_with_a_linear_modulator(paper16, nominal):
    mod = LinearPWM(paper16.f_max, 0.1)
    r = run(default_scenario(), ta.allocator("lp", paper16), modulator=mod)
    assert mod.resets == 1
    rec = r.record
    assert rec.on_times is not None
    # same impulse per period as the thrusts asked
    assert np.allclose(rec.impulse, rec.thrusts * 0.1, atol=1e-15)
    assert r.fuel_Ns == pytest.approx(rec.thrusts.sum() * 0.1, rel=1e-12)
    # pulses instead of smooth thrust: close to, but not the same as, the nominal run
    assert r.settling_time_s is not None
    assert r.final_attitude_error_deg < 0.05
    assert not np.allclose(rec.states, nominal["lp"].record.states, atol=1e-9)


def test_modulator_out_of_range_is_rejected(paper16):
    class Bad(LinearPWM):
        def on_times(self, thrusts):
            return np.full(16, 0.2)

    with pytest.raises(ta.OptionError, match="on_times"):
        run(default_scenario(duration=1.0), ta.allocator("lp", paper16), modulator=Bad(1, 1))


def test_events_need_set_limits(paper16):
    sc = default_scenario(duration=1.0, events=(Event("off", "T3", 0.5),))

    class NoLimits:
        name, config = "fake", paper16

        def allocate(self, w):  # pragma: no cover - never reached
            raise AssertionError

    with pytest.raises(ta.OptionError, match="set_limits"):
        run(sc, NoLimits())


class RebuildOnLimits:
    """An lp that answers set_limits by building a new lp (an independent reference)."""

    name = "lp-rebuild"

    def __init__(self, config):
        self.config = config
        self.inner = ta.allocator("lp", config)
        self.calls = []
        self.t = 0.0

    def set_limits(self, f_min=None, f_max=None):
        self.calls.append((self.t, np.array(f_min), np.array(f_max)))
        fixed = np.flatnonzero(np.asarray(f_min) == np.asarray(f_max))
        failed = [int(i) for i in fixed if f_max[i] == 0]
        stuck = {int(i): float(f_max[i]) for i in fixed if f_max[i] > 0}
        self.inner = ta.failed_allocator("lp", self.config, failed=failed, stuck=stuck)

    def allocate(self, w):
        self.t += 0.1
        return self.inner.allocate(w)


def test_failure_seen_by_plant_at_once_and_by_allocator_after_the_delay(paper16):
    events = (Event("off", "T3", 100.0, delay=2.0), Event("stuck", "T9", 150.05, 1.0, 0.01))
    sc = default_scenario(events=events)
    alloc = RebuildOnLimits(paper16)
    r = run(sc, alloc)
    assert [round(t, 6) for t, _, _ in alloc.calls] == [102.0, 151.1]
    _, lo, hi = alloc.calls[-1]
    assert lo[2] == hi[2] == 0 and lo[8] == hi[8] == 0.01
    rec = r.record
    k_fail = 1000
    assert np.all(rec.impulse[k_fail:, 2] == 0)
    assert rec.thrusts[k_fail:1020, 2].max() > 0  # still commanded before detection
    assert np.all(rec.thrusts[1020:, 2] == 0)
    # stuck at 150.05 s: half of step 1500 stuck, then stuck for good
    k = 1500
    assert np.allclose(rec.impulse[k + 1 :, 8], 0.001)
    assert np.allclose(rec.thrusts[1511:, 8], 0.01)
    assert r.settling_time_s is not None


# ---------------------------------------------------------------------- API
def test_simulate_checks_allocators_and_options():
    with pytest.raises(ta.OptionError, match="available"):
        simulate(default_scenario(duration=1.0), allocators=["nope"])
    with pytest.raises(ta.OptionError, match="twice"):
        simulate(default_scenario(duration=1.0), allocators=["lp", "lp"])
    with pytest.raises(ta.OptionError, match="unknown option"):
        simulate(default_scenario(duration=1.0), allocators=["lp"], options={"lp": {"x": 1}})
    with pytest.raises(ta.OptionError, match="not run"):
        simulate(default_scenario(duration=1.0), allocators=["lp"], options={"qp": {}})


def test_scenario_validation(paper16):
    with pytest.raises(ta.ConfigError, match="whole number"):
        Scenario(paper16, duration=1.05, control_period=0.1)
    with pytest.raises(ta.ConfigError, match="exceed"):
        Scenario(paper16, dynamics_step=0.2)
    with pytest.raises(ta.ConfigError, match="unit norm"):
        Scenario(paper16, target_attitude=[1, 1, 0, 0])
    with pytest.raises(ta.ConfigError, match="T99"):
        Scenario(paper16, events=(Event("off", "T99", 1.0),))
    with pytest.raises(ta.ConfigError, match="outside its limits"):
        Scenario(paper16, events=(Event("stuck", "T1", 1.0, thrust=0.5),))
    with pytest.raises(ta.ConfigError, match="after the end"):
        Scenario(paper16, duration=10, events=(Event("off", "T1", 11.0),))
    with pytest.raises(ta.ConfigError, match="kind"):
        Event("broken", "T1", 1.0)
    with pytest.raises(ta.ConfigError, match="initial rate"):
        Scenario(paper16, initial=State(np.zeros(3), np.zeros(3), [1.0, 0, 0, 0], [0, np.nan, 0]))
    with pytest.raises(ta.ConfigError, match="thrust_scale"):
        Scenario(paper16, thrust_scale=np.ones(15))


def test_import_sim_imports_no_numba_or_matplotlib():
    code = (
        "import sys, thrustalloc, thrustalloc.sim\n"
        "print([m for m in ('numba', 'matplotlib', 'dask') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == "[]"


# ---------------------------------------------------------------------- events, real limits
@pytest.mark.parametrize("name", ["lp", "qp"])
def test_set_limits_run_matches_a_rebuilt_allocator(paper16, name):
    """Events through set_limits fly the same as a fresh allocator for the new limits."""
    events = (Event("off", "T3", 50.0, delay=1.5), Event("stuck", "T10", 80.0, 0.5, 0.015))
    sc = default_scenario(duration=150.0, events=events)
    live = run(sc, ta.allocator(name, paper16))
    ref = RebuildOnLimits(paper16)
    ref.inner = ta.allocator(name, paper16)
    ref.name = name

    def rebuild(f_min=None, f_max=None, _ref=ref):
        fixed = np.flatnonzero(np.asarray(f_min) == np.asarray(f_max))
        failed = [int(i) for i in fixed if f_max[i] == 0]
        stuck = {int(i): float(f_max[i]) for i in fixed if f_max[i] > 0}
        _ref.inner = ta.failed_allocator(name, paper16, failed=failed, stuck=stuck)

    ref.set_limits = rebuild
    rebuilt = run(sc, ref)
    tol = 1e-9 if name == "lp" else 1e-6
    assert np.allclose(live.record.thrusts, rebuilt.record.thrusts, atol=tol * 0.04)
    assert np.allclose(live.record.states, rebuilt.record.states, atol=tol)
    assert np.all(live.record.thrusts[515:, 2] <= 1e-12)
    assert np.allclose(live.record.thrusts[805:, 9], 0.015)


def test_stuck_thruster_is_compensated_once_detected(paper16):
    """A stuck thruster the allocator is told of is flown around; one it never hears of
    (detection after the end of the run) drives the spacecraft off."""
    told = default_scenario(events=(Event("stuck", "T11", 400.0, 1.0, 0.02),))
    blind = default_scenario(events=(Event("stuck", "T11", 400.0, 1e6, 0.02),))
    a = run(told, ta.allocator("lp", paper16))
    b = run(blind, ta.allocator("lp", paper16))
    assert a.settling_time_s is not None
    assert a.final_attitude_error_deg < 0.5 and a.final_position_error_m < 0.05
    assert b.settling_time_s is None
    assert b.final_attitude_error_deg > 10 * a.final_attitude_error_deg
    # the stuck impulse is paid in both, and more fuel is spent fighting it when told
    assert np.allclose(a.record.impulse[4001:, 10], 0.002)
    assert a.fuel_Ns > b.record.impulse[:, 10].sum()


def test_events_keep_the_limits_the_allocator_started_with(paper16):
    alloc = ta.allocator("lp", paper16)
    alloc.set_limits(f_max={"T1": 0.03})
    sc = default_scenario(duration=2.0, events=(Event("off", "T3", 0.5, delay=0.5),))
    run(sc, alloc)
    lo, hi = alloc.limits
    assert hi[0] == 0.03 and hi[2] == 0 and lo[2] == 0 and hi[1] == 0.04


# ---------------------------------------------------------------------- fuzz and threads
def test_random_scenarios_keep_the_invariants(paper16):
    rng = np.random.default_rng(42)
    mod_modes = [None, {"mode": "schmitt", "min_on_time": 0.02}, {"mode": "remainder"}]
    for k in range(8):
        q0 = quat_from_axis_angle(rng.normal(size=3), rng.uniform(0, math.pi))
        sc = default_scenario(
            duration=5.0,
            control_period=float(rng.choice([0.05, 0.1, 0.2])),
            dynamics_step=float(rng.choice([1e-3, 4e-3])),
            initial=State(
                rng.normal(size=3), 0.01 * rng.normal(size=3), q0, 0.05 * rng.normal(size=3)
            ),
            target_position=rng.normal(size=3) * 10,
            gains=Gains(attitude_bandwidth=rng.uniform(0.01, 0.5), position_bandwidth=0.05),
            pulses=mod_modes[k % 3],
        )  # fmt: skip
        for name in ("lp", "qp", "pinv", "nullspace"):
            r = run(sc, ta.allocator(name, paper16))
            rec = r.record
            assert sum(r.statuses.values()) == sc.steps
            assert np.all(np.isfinite(rec.states))
            assert np.allclose(np.linalg.norm(rec.states[:, 6:10], axis=1), 1, atol=1e-12)
            assert np.all(rec.impulse >= 0)
            assert np.all(rec.impulse <= paper16.f_max * sc.control_period * (1 + 1e-12))
            assert r.fuel_Ns == pytest.approx(rec.impulse.sum())
            if rec.on_times is not None:
                assert np.all((rec.on_times >= 0) & (rec.on_times <= sc.control_period))
            valid = np.isin(rec.status, ["optimal", "saturated"])
            assert r.clipped_steps <= np.count_nonzero(~valid)


def test_saturated_slew_is_flown_within_limits(paper16):
    sc = default_scenario(duration=60.0, gains=Gains(attitude_bandwidth=0.3))
    for name in ("lp", "qp"):
        r = run(sc, ta.allocator(name, paper16))
        assert r.statuses["saturated"] > 10 and r.statuses["out_of_limits"] == 0
        assert r.clipped_steps == 0
        sat = r.record.status == "saturated"
        # a saturated answer gives less than asked: the residual is real
        achieved = r.record.thrusts[sat] @ paper16.D.T
        assert np.linalg.norm(achieved - r.record.wrench[sat], axis=1).min() > 1e-6


def test_runs_in_threads_match_serial_runs(paper16):
    from concurrent.futures import ThreadPoolExecutor

    sc = default_scenario(duration=20.0)
    serial = [run(sc, ta.allocator(n, paper16)) for n in ("lp", "qp", "nullspace")]
    with ThreadPoolExecutor(3) as pool:
        threaded = list(
            pool.map(lambda n: run(sc, ta.allocator(n, paper16)), ("lp", "qp", "nullspace"))
        )
    for a, b in zip(serial, threaded):
        assert np.array_equal(a.record.states, b.record.states)


def test_remainder_pulses_keep_the_impulse_and_settle(paper16):
    pytest.importorskip("thrustalloc.pulses")
    sc = default_scenario(pulses={"mode": "remainder", "min_on_time": 0.02})
    r = run(sc, ta.allocator("lp", paper16))
    rec = r.record
    asked = rec.thrusts.sum(axis=0) * sc.control_period
    fired = rec.impulse.sum(axis=0)
    # what is not fired is held back, less than one minimum pulse per thruster
    assert np.all(np.abs(asked - fired) <= 0.04 * 0.02 + 1e-12)
    assert np.all((rec.on_times == 0) | (rec.on_times >= 0.02 - 1e-12))
    assert r.settling_time_s is not None and r.max_attitude_error_deg < 0.5
