"""Fuel of the default manoeuvre in Basilisk with the thruster effector in three places.

    python benchmarks/basilisk_wiring.py [--duration 300] [--step 0.001]

- ``own task``: the effector in a task of its own after the control task (the wiring of
  ``run_scenario``, accepted by ``check_wiring``);
- ``dynamics, first``: in the dynamics task ahead of the spacecraft (refused: it reads
  each command one step later, still before the spacecraft integrates past it, but
  Basilisk drops the first command, stamped like the reset message read before it);
- ``dynamics, after``: in the dynamics task after the spacecraft, the order
  ``AddModelToTask`` gives with equal priorities (refused by ``check_wiring``: each
  command acts one dynamics step late).

Each is flown with the check bypassed, beside the harness (``thrustalloc.sim.run``) on
the same scenario, and the commanded fuel is printed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from Basilisk.simulation import spacecraft
from Basilisk.utilities import RigidBodyKinematics, SimulationBaseClass

import thrustalloc.basilisk as tb
from thrustalloc import OptionError, allocator
from thrustalloc.pulses import PulseModulator
from thrustalloc.sim import PDController, default_scenario, run

NS = 1_000_000_000


def column(v):
    return [[float(x)] for x in v]


def fly(scenario, placement: str) -> tuple[float, str]:
    """Fly ``scenario`` with lp, the effector at ``placement``; (fuel N·s, check verdict)."""
    h, period = scenario.dynamics_step, scenario.control_period
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    proc.addTask(sim.CreateNewTask("dynamics", round(h * NS)), 300)
    proc.addTask(sim.CreateNewTask("control", round(period * NS)), 200)
    proc.addTask(sim.CreateNewTask("thrusters", round(h * NS)), 100)
    sc = spacecraft.Spacecraft()
    sc.ModelTag = "spacecraft"
    body = scenario.body
    sc.hub.mHub = body.mass
    sc.hub.IHubPntBc_B = body.inertia.tolist()
    sc.hub.r_BcB_B = column(scenario.layout.com)
    sc.hub.sigma_BNInit = column(RigidBodyKinematics.EP2MRP(scenario.initial.attitude))
    thrusters = tb.thruster_effector(scenario.layout)
    sc.addDynamicEffector(thrusters)
    if placement == "dynamics, first":
        sim.AddModelToTask("dynamics", thrusters, None, 10)
        sim.AddModelToTask("dynamics", sc, None, 5)
    else:
        sim.AddModelToTask("dynamics", sc)
        sim.AddModelToTask(
            "dynamics" if placement == "dynamics, after" else "thrusters", thrusters
        )
    ctrl = tb.controller_module(
        PDController(body, scenario.target_attitude, scenario.target_position, scenario.gains)
    )
    ctrl.scStateInMsg.subscribeTo(sc.scStateOutMsg)
    amod = tb.allocator_module(
        allocator("lp", scenario.layout),
        PulseModulator(scenario.layout.f_max, period, mode="plain"),
        record=True,
    )
    amod.cmdTorqueInMsg.subscribeTo(ctrl.cmdTorqueOutMsg)
    amod.cmdForceInMsg.subscribeTo(ctrl.cmdForceOutMsg)
    thrusters.cmdsInMsg.subscribeTo(amod.onTimeOutMsg)
    sim.AddModelToTask("control", ctrl, None, 20)
    sim.AddModelToTask("control", amod, None, 10)
    try:
        tb.check_wiring(sim, allocator=amod, thrusters=thrusters, spacecraft=sc)
        verdict = "accepted"
    except OptionError as exc:
        verdict = f"refused: {exc}"
    sim.InitializeSimulation()
    sim.ConfigureStopTime(round(period * NS) * scenario.steps)
    sim.ExecuteSimulation()
    records = amod.records[: scenario.steps]
    fuel = float(sum(np.sum(r.on_times * scenario.layout.f_max) for r in records))
    return fuel, verdict


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=300.0, help="s (default 300)")
    parser.add_argument("--step", type=float, default=0.001, help="dynamics step, s")
    args = parser.parse_args()
    scenario = default_scenario(
        duration=args.duration, dynamics_step=args.step, pulses={"mode": "plain"}
    )
    harness = run(scenario, allocator("lp", scenario.layout)).fuel_Ns
    print(f"{args.duration:g} s, dynamics step {args.step:g} s, lp, plain pulses")
    print(f"  harness                 {harness:8.4f} N·s")
    for placement in ("own task", "dynamics, first", "dynamics, after"):
        t0 = time.perf_counter()
        fuel, verdict = fly(scenario, placement)
        wall = time.perf_counter() - t0
        print(f"  Basilisk, {placement:<15} {fuel:8.4f} N·s  ({wall:.0f} s)  {verdict}")


if __name__ == "__main__":
    main()
