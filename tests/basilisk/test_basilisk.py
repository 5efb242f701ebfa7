"""thrustalloc.basilisk and the pulse modulator against Basilisk itself.

Skipped when Basilisk (``bsk``) is not installed, unless THRUSTALLOC_REQUIRE_BASILISK=1
(as ``.ci/run`` sets), when a missing Basilisk is an error.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest

from thrustalloc import allocator, load_config
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import ConfigError, OptionError
from thrustalloc.pulses import PulseModulator

if importlib.util.find_spec("Basilisk") is None:
    if os.environ.get("THRUSTALLOC_REQUIRE_BASILISK") == "1":
        raise ImportError("THRUSTALLOC_REQUIRE_BASILISK=1 but Basilisk (bsk) is not installed")
    pytest.skip(
        "Basilisk is not installed: pip install 'thrustalloc[basilisk]'", allow_module_level=True
    )

from Basilisk.architecture import messaging
from Basilisk.simulation import spacecraft
from Basilisk.utilities import SimulationBaseClass

from thrustalloc import basilisk as tb

NS = 1_000_000_000


# ------------------------------------------------------------------ firing modules
def command_sequence(rng, f_max, period, t_min, level_on, level_off, k):
    """Thrust commands that hit every branch and every threshold exactly."""
    n = f_max.size
    # on-time fractions of the period: thresholds, their neighbours, saturation, pulls
    edges = np.array(
        [
            0.0,
            -0.05,
            t_min / period,
            level_on * t_min / period,
            level_off * t_min / period,
            0.5 * (level_on + level_off) * t_min / period,
            0.999 * t_min / period,
            1.0,
            1.0 - 1e-12,
            1.3,
        ]
    )
    frac = rng.choice(edges, size=(k, n))
    frac = np.where(rng.random((k, n)) < 0.5, rng.uniform(-0.1, 1.2, (k, n)), frac)
    # runs of the same small command, which make remainders add up and triggers hold
    small = rng.uniform(0.0, 1.5 * t_min / period, n)
    frac[k // 2 : k // 2 + 20] = small
    return frac * f_max


@pytest.mark.parametrize("mode", ["schmitt", "remainder"])
@pytest.mark.parametrize(
    ("period", "t_min", "level_on", "level_off", "seed"),
    [
        (0.1, 0.02, 0.75, 0.25, 0),
        (0.5, 0.2, 0.75, 0.25, 1),
        (0.05, 0.05, 0.6, 0.6, 2),  # minimum on-time = period, no hysteresis band
        (1.0, 0.01, 1.0, 0.0, 3),
        (0.25, 0.0, 0.75, 0.25, 4),  # no minimum on-time
    ],
)
def test_pulse_modulator_matches_basilisk_modules(mode, period, t_min, level_on, level_off, seed):
    rng = np.random.default_rng(seed)
    f_max = rng.uniform(0.01, 2.0, 9)
    thrusts = command_sequence(rng, f_max, period, t_min, level_on, level_off, 150)
    ref = tb.basilisk_on_times(
        f_max,
        period,
        thrusts,
        min_on_time=t_min,
        mode=mode,
        level_on=level_on,
        level_off=level_off,
    )
    pm = PulseModulator(
        f_max, period, min_on_time=t_min, mode=mode, level_on=level_on, level_off=level_off
    )
    ours = np.array([pm.on_times(f) for f in thrusts])
    saturated = ref > period
    # Basilisk writes 1.1 x the period for a saturated thruster: ours stop at the period
    np.testing.assert_allclose(ref[saturated], 1.1 * period, rtol=1e-15)
    np.testing.assert_array_equal(ours[saturated], period)
    np.testing.assert_allclose(ours[~saturated], ref[~saturated], rtol=0, atol=1e-12)
    assert saturated.any() and (ref == 0).any()
    if 0 < t_min < period:
        assert ((ref > 0) & (ref < period)).any()


def test_basilisk_truth_table_through_the_feeder():
    # Basilisk's own unit-test table (test_thrFiringRemainder.py) through our harness:
    # checks the warm-up handling of basilisk_on_times itself
    cmd = [0.5, 0.05, 0.1, 0.15, 0.19, 0.0, 0.2, 0.49]
    ref = tb.basilisk_on_times(np.full(8, 0.5), 0.5, [cmd] * 4, min_on_time=0.2, mode="remainder")
    truth = [
        [0.55, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.49],
        [0.55, 0.0, 0.2, 0.3, 0.38, 0.0, 0.2, 0.49],
        [0.55, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.49],
        [0.55, 0.2, 0.2, 0.3, 0.38, 0.0, 0.2, 0.49],
    ]
    np.testing.assert_allclose(ref, truth, atol=1e-12)


def test_basilisk_on_times_bad_input():
    with pytest.raises(OptionError, match="'schmitt' and 'remainder'"):
        tb.basilisk_on_times([1.0], 0.1, [[0.5]], min_on_time=0.0, mode="plain")
    with pytest.raises(OptionError, match=r"shape \(k, 2\)"):
        tb.basilisk_on_times([1.0, 1.0], 0.1, [[0.5]], min_on_time=0.0, mode="remainder")


# ------------------------------------------------------------------ thrusters
def _open_loop(config: ThrusterConfig, on_times, duration, step=0.001):
    """Fire one on-time command at t = 0 on a free 50 kg body; final v and omega."""
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    proc.addTask(sim.CreateNewTask("dyn", round(step * NS)), 300)
    proc.addTask(sim.CreateNewTask("thr", round(step * NS)), 100)
    sc = spacecraft.Spacecraft()
    sc.hub.mHub = 50.0
    J = np.diag([1.3, 3.3, 3.1])
    sc.hub.IHubPntBc_B = J.tolist()
    sc.hub.r_BcB_B = [[float(v)] for v in config.com]
    sim.AddModelToTask("dyn", sc)
    eff = tb.thruster_effector(config)
    sc.addDynamicEffector(eff)
    sim.AddModelToTask("thr", eff)
    msg = messaging.THRArrayOnTimeCmdMsg()
    payload = messaging.THRArrayOnTimeCmdMsgPayload()
    payload.OnTimeRequest = list(on_times)
    msg.write(payload, 0)
    eff.cmdsInMsg.subscribeTo(msg)
    log = sc.scStateOutMsg.recorder()
    sim.AddModelToTask("dyn", log)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(round(duration * NS))
    sim.ExecuteSimulation()
    return np.array(log.v_CN_N)[-1], np.array(log.omega_BN_B)[-1], J


@pytest.mark.parametrize("com", [[0.0, 0.0, 0.0], [0.05, -0.03, 0.02]])
def test_thruster_effector_gives_the_layout_wrench(com):
    # thrusters held open for the whole (short) run: velocity and rate change by
    # D @ f_max * T over mass and inertia, about the layout's centre of mass
    config = load_config("paper16").with_com(com)
    firing = np.zeros(config.n)
    firing[[0, 3, 6, 9, 12]] = 1.0
    duration = 0.05
    v, w, J = _open_loop(config, firing * 10.0, duration)
    impulse = firing * config.f_max * duration
    # the body turns by ~1e-6 rad meanwhile: inertial components move by that fraction
    dv = config.B @ impulse / 50.0
    dw = np.linalg.solve(J, config.A @ impulse)
    np.testing.assert_allclose(v, dv, rtol=1e-4, atol=1e-4 * np.abs(dv).max())
    np.testing.assert_allclose(w, dw, rtol=1e-4, atol=1e-4 * np.abs(dw).max())


def test_thruster_effector_pulse_edges_within_a_third_of_a_step():
    # Basilisk switches a thruster where its RK4 stages fall: an edge inside a step of
    # h moves the impulse by at most h/3 (an edge on a step boundary by h/6)
    config = ThrusterConfig(["x"], [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]], f_max=[0.04], f_min=[0.0])
    h = 0.001
    for on in (0.02, 0.0203, 0.0207, 0.05, 0.0155):
        v, _, _ = _open_loop(config, [on], 0.1, step=h)
        delivered = v[0] * 50.0 / 0.04  # seconds open
        assert abs(delivered - on) <= h / 3 + 1e-12, (on, delivered)


def test_thruster_effector_rejects_too_many_thrusters():
    n = messaging.MAX_EFF_CNT + 1
    dirs = np.tile([1.0, 0.0, 0.0], (n, 1))
    config = ThrusterConfig([f"t{i}" for i in range(n)], np.zeros((n, 3)), dirs, f_max=1.0)
    with pytest.raises(ConfigError, match=f"at most {messaging.MAX_EFF_CNT} thrusters"):
        tb.thruster_effector(config)
    with pytest.raises(OptionError, match="min_on_time"):
        tb.thruster_effector(load_config("paper16"), min_on_time=[0.1, 0.2])


def test_thruster_config_message_matches_layout():
    config = load_config("paper16").with_com([0.01, 0.0, -0.02])
    msg = tb.thruster_config_message(config)
    payload = msg.read()
    assert payload.numThrusters == config.n
    for i in (0, 7, 15):
        thr = messaging.ThrustConfigArray_getitem(payload.thrusters, i)
        np.testing.assert_allclose(thr.rThrust_B, config.positions[i] - config.com)
        np.testing.assert_allclose(thr.tHatThrust_B, config.directions[i])
        assert thr.maxThrust == pytest.approx(config.f_max[i])


# ------------------------------------------------------------------ allocator module
def _drive_allocator_module(alloc, modulator, wrenches, period):
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    proc.addTask(sim.CreateNewTask("fsw", round(period * NS)))
    torque_msg = messaging.CmdTorqueBodyMsg()
    force_msg = messaging.CmdForceBodyMsg()
    module = tb.allocator_module(alloc, modulator, record=True)
    module.cmdTorqueInMsg.subscribeTo(torque_msg)
    module.cmdForceInMsg.subscribeTo(force_msg)
    on_log = module.onTimeOutMsg.recorder()
    force_log = module.thrForceOutMsg.recorder()
    sim.AddModelToTask("fsw", module, None, 10)
    sim.AddModelToTask("fsw", on_log, None, 5)
    sim.AddModelToTask("fsw", force_log, None, 5)
    sim.InitializeSimulation()
    for k, w in enumerate(wrenches):
        tp = messaging.CmdTorqueBodyMsgPayload()
        tp.torqueRequestBody = list(w[:3])
        fp = messaging.CmdForceBodyMsgPayload()
        fp.forceRequestBody = list(w[3:])
        torque_msg.write(tp)
        force_msg.write(fp)
        sim.ConfigureStopTime(round(k * period * NS))
        sim.ExecuteSimulation()
    n = alloc.config.n
    return module, np.array(on_log.OnTimeRequest)[:, :n], np.array(force_log.thrForce)[:, :n]


@pytest.mark.parametrize("name", ["lp", "qp"])
def test_allocator_module_allocates_and_modulates(name):
    config = load_config("paper16")
    period = 0.1
    rng = np.random.default_rng(7)
    wrenches = rng.normal(size=(12, 6)) * [0.01, 0.01, 0.01, 0.03, 0.03, 0.03]
    wrenches[5] *= 20  # out of reach: saturated thrusters
    alloc = allocator(name, config)
    module, on, force = _drive_allocator_module(
        alloc,
        PulseModulator(config.f_max, period, min_on_time=0.02, mode="remainder"),
        wrenches,
        period,
    )
    # the same allocator and modulator, by hand
    ref_alloc = allocator(name, config)
    pm = PulseModulator(config.f_max, period, min_on_time=0.02, mode="remainder")
    statuses = []
    for k, w in enumerate(wrenches):
        a = ref_alloc.allocate(w)
        statuses.append(str(a.status))
        expected = pm.on_times(a.thrusts)
        expected = np.where(expected >= period, 1.1 * period, expected)
        np.testing.assert_allclose(on[k], expected, atol=1e-12)
        np.testing.assert_allclose(force[k], a.thrusts, atol=1e-12)
        np.testing.assert_allclose(module.records[k].wrench, w, atol=1e-15)
    assert "saturated" in statuses
    assert module.statuses == {s: statuses.count(s) for s in set(statuses)}
    assert (on > period).any() and ((on > 0) & (on < period)).any()


def test_allocator_module_checks_modulator_and_period(capfd):
    config = load_config("paper16")
    alloc = allocator("lp", config)
    with pytest.raises(OptionError, match="built for 3 thrusters"):
        tb.allocator_module(alloc, PulseModulator([1.0, 1.0, 1.0], 0.1))
    wrenches = np.zeros((3, 6))
    # Basilisk wraps what a Python module raises; the module's own message goes to stderr
    with pytest.raises(RuntimeError, match=r"director method error.*UpdateState"):
        _drive_allocator_module(alloc, PulseModulator(config.f_max, 0.2), wrenches, 0.1)
    assert "modulator's period is 0.2 s" in capfd.readouterr().err


# ------------------------------------------------------------------ closed loop
def test_short_manoeuvre_agrees_with_harness():
    # 20 s of the default slew with plain pulses: Basilisk's hub and thrusters against
    # the harness. Pulse edges in Basilisk move by at most h/3 (0.33 ms of 0.04 N), so
    # fuel agrees to 0.1% and the error histories to a few thousandths of a degree.
    from thrustalloc.sim import default_scenario, run

    sc = default_scenario(duration=20.0, pulses={"mode": "plain"})
    h = run(sc, allocator("lp", sc.layout))
    b = tb.run_scenario(sc, "lp")
    assert b.times.shape == h.record.time.shape
    np.testing.assert_allclose(b.times, h.record.time, atol=1e-12)
    att = np.abs(b.attitude_error_deg - h.record.attitude_error_deg)
    pos = np.abs(b.position_error_m - h.record.position_error_m)
    assert att.max() < 5e-3
    assert pos.max() < 5e-5
    assert abs(b.fuel_Ns - h.fuel_Ns) < 1e-3 * h.fuel_Ns
    assert b.statuses == {k: v for k, v in h.statuses.items() if v}
    # the manoeuvre moved: agreement is not two bodies at rest
    assert h.record.attitude_error_deg[0] - h.final_attitude_error_deg > 1.0


@pytest.mark.skipif(
    os.environ.get("THRUSTALLOC_LONG") != "1",
    reason="600 s manoeuvre in Basilisk takes 15-60 s per run: set THRUSTALLOC_LONG=1",
)
@pytest.mark.parametrize("name", ["lp", "qp"])
@pytest.mark.parametrize("pulses", [{"mode": "plain"}, {"mode": "remainder", "min_on_time": 0.02}])
def test_default_manoeuvre_agrees_with_harness_within_the_readme_tolerance(name, pulses):
    # the tolerance the README states for the 600 s default manoeuvre at a 1 ms step
    from thrustalloc.sim import default_scenario, run

    sc = default_scenario(pulses=pulses)
    h = run(sc, allocator(name, sc.layout))
    b = tb.run_scenario(sc, name)
    assert h.settling_time_s is not None and b.settling_time_s is not None
    assert abs(b.settling_time_s - h.settling_time_s) <= 3.0
    assert abs(b.fuel_Ns - h.fuel_Ns) <= 0.02 * h.fuel_Ns
    assert abs(b.final_position_error_m - h.final_position_error_m) <= 0.02
    assert abs(b.final_attitude_error_deg - h.final_attitude_error_deg) <= 0.1


def test_guidance_chain_asks_for_the_same_wrench():
    # Basilisk's simpleNav + inertial3D + attTrackingError feeding guidance_module, against
    # the true state feeding PDController: the same loop to round-off
    from thrustalloc.sim import default_scenario

    sc = default_scenario(duration=10.0, pulses={"mode": "remainder", "min_on_time": 0.02})
    a = tb.run_scenario(sc, "lp")
    b = tb.run_scenario(sc, "lp", guidance=True)
    np.testing.assert_allclose(b.attitude_error_deg, a.attitude_error_deg, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.position_error_m, a.position_error_m, rtol=0, atol=1e-12)
    assert b.fuel_Ns == pytest.approx(a.fuel_Ns, rel=1e-9)
    assert a.attitude_error_deg[0] - a.attitude_error_deg[-1] > 0.01


def test_guidance_module_checks_its_inputs():
    from thrustalloc.sim import RigidBody

    with pytest.raises(OptionError, match="target_position"):
        tb.guidance_module(RigidBody(), [1.0, 2.0])


def test_run_scenario_refuses_what_it_does_not_model():
    from thrustalloc.sim import Event, default_scenario

    sc = default_scenario(duration=1.0, events=(Event("off", "T1", 0.5),))
    with pytest.raises(OptionError, match="events are not supported"):
        tb.run_scenario(sc, "lp")


def test_import_does_not_load_basilisk():
    code = (
        "import sys, thrustalloc, thrustalloc.basilisk, thrustalloc.pulses; "
        "print(any(m == 'Basilisk' or m.startswith('Basilisk.') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
