"""The ``onoff`` allocator's on-times straight to Basilisk's thrusters (no modulator).

Skipped when Basilisk (``bsk``) is not installed, unless THRUSTALLOC_REQUIRE_BASILISK=1
(as ``.ci/run`` sets), when a missing Basilisk is an error.
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

from thrustalloc import allocator, load_config
from thrustalloc.errors import OptionError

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
from thrustalloc.basilisk.ontimes import on_time_module

NS = 1_000_000_000
PERIOD, STEP, MASS = 0.1, 0.0005, 50.0
J = np.diag([1.3, 3.3, 3.1])


def fly_one_period(alloc, wrench):
    """Spacecraft, effector and the on-time module, wired as check_wiring asks; one period."""
    config = alloc.config
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    proc.addTask(sim.CreateNewTask("dynamics", round(STEP * NS)), 300)
    proc.addTask(sim.CreateNewTask("control", round(PERIOD * NS)), 200)
    proc.addTask(sim.CreateNewTask("thrusters", round(STEP * NS)), 100)
    sc = spacecraft.Spacecraft()
    sc.hub.mHub = MASS
    sc.hub.IHubPntBc_B = J.tolist()
    sim.AddModelToTask("dynamics", sc)
    eff = tb.thruster_effector(config)
    sc.addDynamicEffector(eff)
    sim.AddModelToTask("thrusters", eff)
    module = on_time_module(alloc, record=True)
    sim.AddModelToTask("control", module)
    tb.check_wiring(sim, allocator=module, thrusters=eff, spacecraft=sc)
    torque, force = messaging.CmdTorqueBodyMsg(), messaging.CmdForceBodyMsg()
    tp, fp = messaging.CmdTorqueBodyMsgPayload(), messaging.CmdForceBodyMsgPayload()
    tp.torqueRequestBody, fp.forceRequestBody = list(wrench[:3]), list(wrench[3:])
    torque.write(tp)
    force.write(fp)
    module.cmdTorqueInMsg.subscribeTo(torque)
    module.cmdForceInMsg.subscribeTo(force)
    eff.cmdsInMsg.subscribeTo(module.onTimeOutMsg)
    commands = module.onTimeOutMsg.recorder()
    sim.AddModelToTask("control", commands)
    firing = [m.recorder() for m in eff.thrusterOutMsgs]
    for rec in firing:
        sim.AddModelToTask("thrusters", rec)
    state = sc.scStateOutMsg.recorder()
    sim.AddModelToTask("dynamics", state)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(round((PERIOD - STEP) * NS))  # one period: control runs at 0 only
    sim.ExecuteSimulation()
    factors = np.array([np.array(r.thrustFactor) for r in firing])  # (n, steps)
    v, w = np.array(state.v_CN_N)[-1], np.array(state.omega_BN_B)[-1]
    return module, np.array(commands.OnTimeRequest)[-1, : config.n], factors, v, w


def test_on_times_reach_the_thrusters_in_one_period():
    config = load_config("paper16")
    wrench = np.array([0.0015, -0.0006, 0.001, 0.004, -0.002, 0.003])
    alloc = allocator("onoff", config, period=PERIOD, min_on_time=0.02)
    module, sent, factors, v, w = fly_one_period(alloc, wrench)
    # the answer of a fresh allocator to the same demand: what the module had to send
    a = allocator("onoff", config, period=PERIOD, min_on_time=0.02).allocate(wrench)
    assert a.status.value == "optimal" and module.statuses == {"optimal": 1}
    on = a.on_times
    assert np.count_nonzero(on) > 0 and np.all((on == 0) | ((on >= 0.02) & (on < PERIOD)))
    np.testing.assert_array_equal(sent, on)  # straight through: no modulator
    np.testing.assert_array_equal(module.records[0].on_times, on)
    # each thruster of the effector is open for its on-time, to one dynamics step
    open_time = (factors > 0.5).sum(axis=1) * STEP
    np.testing.assert_allclose(open_time, on, rtol=0, atol=STEP + 1e-12)
    assert np.all(open_time[on == 0] == 0)
    # the body gets the impulse of those on-times: f_max for t_i, pulse edges to h/3
    impulse = config.f_max * on
    tol = config.f_max.max() * STEP / 3 * np.count_nonzero(on)
    np.testing.assert_allclose(v * MASS, config.B @ impulse, rtol=0, atol=tol)
    np.testing.assert_allclose(J @ w, config.A @ impulse, rtol=0, atol=tol * 0.4)


def test_an_allocator_of_thrusts_is_refused():
    with pytest.raises(OptionError, match="gives thrusts, not on-times"):
        on_time_module(allocator("lp", load_config("paper16")))


def test_examples_run():
    import doctest

    import thrustalloc.basilisk.ontimes as ontimes

    result = doctest.testmod(ontimes, verbose=False)
    assert result.attempted > 0 and result.failed == 0, result
