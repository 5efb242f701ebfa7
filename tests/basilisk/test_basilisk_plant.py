"""Plant physics and wiring against Basilisk: gravity gradient, off-pulsing, task order.

Skipped when Basilisk (``bsk``) is not installed, unless THRUSTALLOC_REQUIRE_BASILISK=1
(as ``.ci/run`` sets), when a missing Basilisk is an error.
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

from thrustalloc import allocator
from thrustalloc.errors import OptionError
from thrustalloc.pulses import PulseModulator

if importlib.util.find_spec("Basilisk") is None:
    if os.environ.get("THRUSTALLOC_REQUIRE_BASILISK") == "1":
        raise ImportError("THRUSTALLOC_REQUIRE_BASILISK=1 but Basilisk (bsk) is not installed")
    pytest.skip(
        "Basilisk is not installed: pip install 'thrustalloc[basilisk]'", allow_module_level=True
    )

from Basilisk.architecture import messaging, sysModel
from Basilisk.simulation import GravityGradientEffector, spacecraft
from Basilisk.utilities import RigidBodyKinematics, SimulationBaseClass, simIncludeGravBody

from thrustalloc import basilisk as tb
from thrustalloc.sim import PDController, default_scenario, run
from thrustalloc.sim.body import State
from thrustalloc.sim.plant import GravityGradient, HillFrame

NS = 1_000_000_000


# ------------------------------------------------------------------ gravity gradient
def basilisk_gravity_gradient(q, inertia, radius, velocity=(0.0, 0.0, 0.0)):
    """Basilisk's GravityGradientEffector torque on a hub at (R, 0, 0), attitude q; and mu."""
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    proc.addTask(sim.CreateNewTask("dyn", 1))  # a 1 ns step: the state does not move
    sc = spacecraft.Spacecraft()
    sc.ModelTag = "sc"
    sc.hub.mHub = 50.0
    sc.hub.IHubPntBc_B = np.asarray(inertia).tolist()
    sc.hub.r_CN_NInit = [[radius], [0.0], [0.0]]
    sc.hub.v_CN_NInit = [[v] for v in velocity]
    sc.hub.sigma_BNInit = [[float(s)] for s in RigidBodyKinematics.EP2MRP(q)]
    gravity = simIncludeGravBody.gravBodyFactory()
    earth = gravity.createEarth()
    earth.isCentralBody = True
    gravity.addBodiesTo(sc)
    gg = GravityGradientEffector.GravityGradientEffector()
    gg.ModelTag = "gg"
    gg.addPlanetName(earth.planetName)
    sc.addDynamicEffector(gg)
    sim.AddModelToTask("dyn", sc)
    sim.AddModelToTask("dyn", gg)
    log = gg.gravityGradientOutMsg.recorder()
    sim.AddModelToTask("dyn", log)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(2)
    sim.ExecuteSimulation()
    return np.array(log.gravityGradientTorque_B)[-1], earth.mu


def test_gravity_gradient_matches_basilisk():
    # same body, attitude and orbit radius (Basilisk's Earth mu): Basilisk's effector
    # evaluates the same expression, 3 mu / r^3 (r_hat x J r_hat), from an MRP attitude
    # and its own DCM; over the 2 ns of the run the state moves by < 1e-17 (at rest, in
    # free fall), so the two agree to the round-off of the two rotation matrices, ~1e-16
    # of |tau|; 1e-12 leaves room for that and none for a wrong factor, sign or transpose
    rng = np.random.default_rng(8)
    inertia = np.array([[2.1, 0.12, -0.05], [0.12, 3.4, 0.2], [-0.05, 0.2, 2.7]])
    radius = 7.0e6
    for _ in range(4):
        q = rng.normal(size=4)
        q = q / np.linalg.norm(q) * np.sign(q[0])
        ref, mu = basilisk_gravity_gradient(q, inertia, radius)
        ours = GravityGradient(HillFrame(radius=radius, mu=mu)).wrench(
            0.0, State(np.zeros(3), np.zeros(3), q, np.zeros(3)), inertia
        )[:3]
        np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12 * np.linalg.norm(ref))
        assert np.linalg.norm(ref) > 1e-7


# ------------------------------------------------------------------ off-pulsing
def off_pulse_commands(rng, f_max, period, t_min, k):
    """Changes from full thrust, F - f_max, hitting the thresholds of the on-time."""
    n = f_max.size
    edges = np.array([0.0, 1.0, t_min / period, 0.6 * t_min / period, 0.999 * t_min / period])
    frac = rng.choice(edges, size=(k, n))
    frac = np.where(rng.random((k, n)) < 0.5, rng.uniform(-0.2, 1.2, (k, n)), frac)
    frac[k // 2 : k // 2 + 20] = rng.uniform(0.0, 1.5 * t_min / period, n)  # remainders add
    return frac * f_max - f_max


@pytest.mark.parametrize("mode", ["remainder", "schmitt"])
@pytest.mark.parametrize(
    ("period", "t_min", "seed"), [(0.1, 0.02, 0), (0.5, 0.2, 1), (0.2, 0.0, 2)]
)
def test_off_pulsing_matches_basilisk_modules(mode, period, t_min, seed):
    rng = np.random.default_rng(seed)
    f_max = rng.uniform(0.01, 2.0, 9)
    commands = off_pulse_commands(rng, f_max, period, t_min, 150)
    ref = tb.basilisk_on_times(
        f_max, period, commands, min_on_time=t_min, mode=mode, off_pulsing=True
    )
    pm = PulseModulator(f_max, period, min_on_time=t_min, mode=mode, off_pulsing=True)
    ours = np.array([pm.on_times(f) for f in commands])
    saturated = ref > period
    np.testing.assert_allclose(ref[saturated], 1.1 * period, rtol=1e-15)
    np.testing.assert_array_equal(ours[saturated], period)
    np.testing.assert_array_equal(ours[~saturated], ref[~saturated])  # to the bit
    assert saturated.any() and (ref == 0).any()
    if t_min > 0:
        assert ((ref > 0) & (ref < period)).any()
    # the same thrusts on-pulsed give the same on-times
    on = PulseModulator(f_max, period, min_on_time=t_min, mode=mode)
    np.testing.assert_allclose([on.on_times(f + f_max) for f in commands], ours, atol=1e-15)


def test_off_pulsing_modulator_is_refused_by_the_allocator_module():
    from thrustalloc import load_config

    cfg = load_config("paper16")
    with pytest.raises(OptionError, match="off-pulsing takes F - f_max"):
        tb.allocator_module(allocator("lp", cfg), PulseModulator(cfg.f_max, 0.1, off_pulsing=True))
    with pytest.raises(OptionError, match="off_pulsing: expected true or false"):
        PulseModulator(cfg.f_max, 0.1, off_pulsing="yes")  # type: ignore[arg-type]


# ------------------------------------------------------------------ task order
def test_schedule_is_the_order_basilisk_calls_the_models():
    # probes that log their calls, in two processes and tasks of several rates and
    # priorities, some equal: the emulated order is the one Basilisk runs
    log: list[tuple[int, str]] = []

    class Probe(sysModel.SysModel):
        def __init__(self, name):
            super().__init__()
            self.ModelTag = name

        def UpdateState(self, t):
            log.append((int(t), self.ModelTag))

    sim = SimulationBaseClass.SimBaseClass()
    p1 = sim.CreateNewProcess("low", 1)
    p2 = sim.CreateNewProcess("high", 5)
    p1.addTask(sim.CreateNewTask("a", 10), 50)
    p1.addTask(sim.CreateNewTask("b", 20), 50)
    p1.addTask(sim.CreateNewTask("c", 5), 90)
    p2.addTask(sim.CreateNewTask("d", 10), -1)
    probes = {}
    for task, name, prio in [
        ("a", "a1", -1), ("a", "a2", 3), ("a", "a3", -1), ("b", "b1", 0),
        ("c", "c1", 0), ("c", "c2", 0), ("d", "d1", 7),
    ]:  # fmt: skip
        probes[name] = Probe(name)
        sim.AddModelToTask(task, probes[name], None, prio)
    names = {int(p.moduleID): n for n, p in probes.items()}
    sim.InitializeSimulation()
    sim.ConfigureStopTime(60)
    sim.ExecuteSimulation()
    emulated = [(c.time_ns, names[c.module_id]) for c in tb.schedule(sim, 60)]
    assert emulated == log
    assert len(log) > 30


def closed_loop(placement, duration=10.0):
    """The default slew in Basilisk with the effector at ``placement``; (sim, parts)."""
    sc_ = default_scenario(duration=duration, pulses={"mode": "plain"})
    h, period = sc_.dynamics_step, sc_.control_period
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    order = {"right": (300, 200, 100), "early": (200, 300, 100)}.get(placement, (300, 200, 100))
    proc.addTask(sim.CreateNewTask("dynamics", round(h * NS)), order[0])
    proc.addTask(sim.CreateNewTask("control", round(period * NS)), order[1])
    proc.addTask(sim.CreateNewTask("thrusters", round(h * NS)), order[2])
    hub = spacecraft.Spacecraft()
    hub.ModelTag = "hub"
    hub.hub.mHub = sc_.body.mass
    hub.hub.IHubPntBc_B = sc_.body.inertia.tolist()
    thrusters = tb.thruster_effector(sc_.layout)
    hub.addDynamicEffector(thrusters)
    ctrl = tb.controller_module(
        PDController(sc_.body, sc_.target_attitude, sc_.target_position, sc_.gains)
    )
    ctrl.scStateInMsg.subscribeTo(hub.scStateOutMsg)
    amod = tb.allocator_module(
        allocator("lp", sc_.layout),
        PulseModulator(sc_.layout.f_max, period, mode="plain"),
        record=True,
    )
    amod.cmdTorqueInMsg.subscribeTo(ctrl.cmdTorqueOutMsg)
    amod.cmdForceInMsg.subscribeTo(ctrl.cmdForceOutMsg)
    thrusters.cmdsInMsg.subscribeTo(amod.onTimeOutMsg)
    if placement == "early":  # control first, then the thrusters, then the spacecraft
        sim.AddModelToTask("dynamics", hub)
        sim.AddModelToTask("control", thrusters, None, 0)
    elif placement == "late":
        sim.AddModelToTask("dynamics", hub)
        sim.AddModelToTask("dynamics", thrusters)  # after the hub: one step late
    elif placement == "ahead":
        sim.AddModelToTask("dynamics", thrusters, None, 10)
        sim.AddModelToTask("dynamics", hub, None, 5)
    elif placement == "nowhere":
        sim.AddModelToTask("dynamics", hub)
    else:
        sim.AddModelToTask("dynamics", hub)
        sim.AddModelToTask("thrusters", thrusters)
    sim.AddModelToTask("control", ctrl, None, 20)
    sim.AddModelToTask("control", amod, None, 10)
    return sim, sc_, amod, thrusters, hub


def fuel(sim, scenario, amod):
    sim.InitializeSimulation()
    sim.ConfigureStopTime(round(scenario.control_period * NS) * scenario.steps)
    sim.ExecuteSimulation()
    return float(
        sum(np.sum(r.on_times * scenario.layout.f_max) for r in amod.records[: scenario.steps])
    )


@pytest.mark.parametrize(
    ("placement", "match"),
    [
        ("late", r"after the spacecraft 'hub' has integrated past it: every command acts 0.001 s"),
        ("ahead", "a step after it is written: the first command.* is dropped"),
        ("early", "acts 0.001 s early"),
        ("nowhere", "thrusters 'thrustalloc_thrusters' is in no task"),
    ],
)  # fmt: skip
def test_wirings_that_would_not_deliver_each_command_in_its_step_are_refused(placement, match):
    sim, _, amod, thrusters, hub = closed_loop(placement)
    with pytest.raises(OptionError, match=match):
        tb.check_wiring(sim, allocator=amod, thrusters=thrusters, spacecraft=hub)


def test_lagging_wiring_costs_fuel_the_right_one_does_not():
    # the right wiring flies the harness's manoeuvre (fuel to 1e-3, as run_scenario);
    # the refused one, flown anyway, drifts off it by several times as much
    sim, scenario, amod, thrusters, hub = closed_loop("right")
    tb.check_wiring(sim, allocator=amod, thrusters=thrusters, spacecraft=hub)
    right = fuel(sim, scenario, amod)
    sim, scenario, amod, *_ = closed_loop("late")
    late = fuel(sim, scenario, amod)
    harness = run(scenario, allocator("lp", scenario.layout)).fuel_Ns
    assert abs(right - harness) < 1e-3 * harness
    assert abs(late - harness) > 3 * abs(right - harness)
    assert abs(late - harness) > 2e-3 * harness


# ------------------------------------------------------------------ minimum impulse bit
def basilisk_impulses(on_times, period, min_on_time, step=1e-4):
    """Impulse per period of one 1 N thruster fed ``on_times`` (s), with ``MinOnTime``."""
    from thrustalloc.config import ThrusterConfig

    class Commander(sysModel.SysModel):
        def __init__(self):
            super().__init__()
            self.msg = messaging.THRArrayOnTimeCmdMsg()
            self.payload = messaging.THRArrayOnTimeCmdMsgPayload()
            self.k = 0

        def UpdateState(self, t):
            if self.k < len(on_times):
                self.payload.OnTimeRequest = [float(on_times[self.k])]
                self.msg.write(self.payload, t, self.moduleID)
            self.k += 1

    one = ThrusterConfig(["x"], [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]], f_max=[1.0], f_min=[0.0])
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    proc.addTask(sim.CreateNewTask("dynamics", round(step * NS)), 300)
    proc.addTask(sim.CreateNewTask("control", round(period * NS)), 200)
    proc.addTask(sim.CreateNewTask("thrusters", round(step * NS)), 100)
    hub = spacecraft.Spacecraft()
    hub.hub.mHub = 1.0
    hub.hub.IHubPntBc_B = np.eye(3).tolist()
    thrusters = tb.thruster_effector(one, min_on_time=min_on_time)
    hub.addDynamicEffector(thrusters)
    commander = Commander()
    thrusters.cmdsInMsg.subscribeTo(commander.msg)
    log = hub.scStateOutMsg.recorder(round(period * NS))
    sim.AddModelToTask("dynamics", hub)
    sim.AddModelToTask("control", commander)
    sim.AddModelToTask("thrusters", thrusters)
    sim.AddModelToTask("dynamics", log, None, -5)  # after the hub: the state at k * period
    tb.check_wiring(sim, allocator=commander, thrusters=thrusters, spacecraft=hub)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(round(period * NS) * len(on_times))
    sim.ExecuteSimulation()
    return np.diff(np.array(log.v_CN_N)[:, 0])  # 1 kg: velocity change = impulse


def test_minimum_impulse_bit_fires_what_basilisk_fires():
    # Basilisk's MinOnTime: a shut thruster ignores a shorter command, a firing one
    # shuts after it; ThrusterResponse's minimum impulse bit of f_max * MinOnTime the same
    from thrustalloc.sim.plant import ThrusterResponse

    period, t_min = 0.1, 0.02
    on_times = [0.019, 0.021, 0.11, 0.005, 0.005, 0.05, 0.1, 0.012, 0.0, 0.03]
    ref = basilisk_impulses(on_times, period, t_min)
    state = ThrusterResponse(min_impulse_bit=1.0 * t_min).state(1)
    ours = [state.gate(np.array([1.0]), np.array([min(t, period)]), period)[0] for t in on_times]
    # Basilisk's pulse edges move by up to a third of its 0.1 ms step
    np.testing.assert_allclose(ref, ours, rtol=0, atol=2 * 1e-4 / 3 + 1e-12)
    assert ours[0] == 0.0 and ours[3] == 0.005 and ours[4] == 0.0 and ours[7] == 0.012
