"""A harness scenario flown in Basilisk: :func:`run_scenario` and its :class:`BasiliskRun`.

The spacecraft is Basilisk's rigid ``spacecraft`` hub with :func:`thruster_effector`
thrusters, closed by :func:`controller_module` (or Basilisk's guidance chain and
:func:`guidance_module`) and :func:`allocator_module`; the result is measured as the
harness (:func:`thrustalloc.sim.simulate`) measures its runs.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from thrustalloc.basilisk._bsk import NS, FloatArray, column, nanos, require_basilisk
from thrustalloc.basilisk.modules import allocator_module, controller_module, guidance_module
from thrustalloc.basilisk.thrusters import thruster_effector
from thrustalloc.basilisk.wiring import check_wiring
from thrustalloc.config import ThrusterConfig
from thrustalloc.errors import OptionError
from thrustalloc.pulses import PulseModulator

__all__ = ["BasiliskRun", "run_scenario"]


@dataclass
class BasiliskRun:
    """A manoeuvre flown in Basilisk, measured as the harness measures its runs.

    Attributes
    ----------
    allocator : str
        Registered allocator name.
    times : ndarray, shape (k,)
        Control times, s (state sampled at the start of each period, then the end).
    attitude_error_deg, position_error_m : ndarray, shape (k,)
        Error to the target at those times.
    fuel_Ns : float
        Total impulse commanded to the thrusters, ``sum(f_max * on_time)``, N·s.
    final_attitude_error_deg, final_position_error_m : float
        At the end of the run.
    settling_time_s : float or None
        First control time from which both errors stay within the scenario's
        thresholds to the end; None if it never settles.
    statuses : dict
        Allocation counts by status.
    allocate_time_us_median : float
        Median wall-clock time of ``allocate()``, µs.
    wall_time_s : float
        Wall-clock time of the whole Basilisk run, s.

    Examples
    --------
    >>> from thrustalloc.basilisk import run_scenario
    >>> from thrustalloc.sim import default_scenario
    >>> run = run_scenario(default_scenario(duration=1.0), "lp")
    >>> run.allocator, run.statuses, run.times.shape
    ('lp', {'optimal': 10}, (11,))
    """

    allocator: str
    times: FloatArray
    attitude_error_deg: FloatArray
    position_error_m: FloatArray
    fuel_Ns: float
    final_attitude_error_deg: float
    final_position_error_m: float
    settling_time_s: float | None
    statuses: dict[str, int] = field(default_factory=dict)
    allocate_time_us_median: float = float("nan")
    wall_time_s: float = float("nan")


def run_scenario(
    scenario: Any,
    allocator_name: str,
    *,
    options: Mapping[str, Any] | None = None,
    dynamics_step: float | None = None,
    guidance: bool = False,
) -> BasiliskRun:
    """Fly a harness scenario in Basilisk with one allocator.

    The spacecraft is Basilisk's rigid ``spacecraft`` hub (no gravity, no disturbance)
    with ``scenario.body``'s mass and inertia, its centre of mass at ``body.com`` (or the
    layout's) in the layout's frame; the thrusters are :func:`thruster_effector` of the
    true thrusters (``scenario.thrusters`` or the layout) with the scenario's minimum
    on-time; every control period a :func:`controller_module` with the scenario's
    :class:`~thrustalloc.sim.PDController` feeds an :func:`allocator_module` whose
    :class:`~thrustalloc.pulses.PulseModulator` has the scenario's ``pulses`` options
    (``mode="plain"`` when the scenario asks for continuous thrust: Basilisk's thrusters
    only fire in pulses).

    Parameters
    ----------
    scenario : thrustalloc.sim.Scenario
        The manoeuvre. Thruster events and thrust scale factors are not supported here.
    allocator_name : str
        A registered allocator.
    options : mapping, optional
        Allocator options; default ``scenario.options.get(allocator_name, {})``.
    dynamics_step : float, optional
        Basilisk's integration step, s; default the scenario's.
    guidance : bool
        Close the loop through Basilisk's own guidance chain instead: ``simpleNav`` (no
        noise), ``inertial3D`` (the target attitude), ``attTrackingError`` and
        :func:`guidance_module`, rather than :func:`controller_module` on the true state.

    Returns
    -------
    BasiliskRun

    Notes
    -----
    Order within a time step: the spacecraft integrates up to ``t`` and writes its state,
    the controller and the allocator run on that state (at control times), and the
    thrusters take the new command with start time ``t``: the same zero-order hold as the
    harness (:func:`~thrustalloc.basilisk.check_wiring` checks it before the run).
    Basilisk switches a thruster on or off where its RK4 stages fall, so a pulse edge
    inside a dynamics step ``h`` moves by up to ``h/3``; the harness cuts its steps at the
    edges.

    Examples
    --------
    >>> from thrustalloc.basilisk import run_scenario
    >>> from thrustalloc.sim import default_scenario
    >>> run = run_scenario(default_scenario(duration=1.0), "qp")
    >>> run.statuses["optimal"], run.fuel_Ns > 0
    (10, True)
    """
    require_basilisk()
    from Basilisk.utilities import SimulationBaseClass

    from thrustalloc.allocators import allocator as build_allocator
    from thrustalloc.sim.controller import PDController

    if getattr(scenario, "events", ()):
        raise OptionError("run_scenario: thruster events are not supported in Basilisk runs")
    if getattr(scenario, "thrust_scale", None) is not None:
        raise OptionError("run_scenario: thrust_scale is not supported in Basilisk runs")
    layout: ThrusterConfig = scenario.layout
    true_thrusters: ThrusterConfig = scenario.thrusters or layout
    body = scenario.body
    period = float(scenario.control_period)
    h = float(dynamics_step if dynamics_step is not None else scenario.dynamics_step)
    steps = int(scenario.steps)
    opts = dict(options if options is not None else scenario.options.get(allocator_name, {}))
    pulses = dict(scenario.pulses) if scenario.pulses is not None else {"mode": "plain"}
    alloc = build_allocator(allocator_name, layout, **opts)
    modulator = PulseModulator(layout.f_max, period, **pulses)
    controller = PDController(
        body, scenario.target_attitude, scenario.target_position, scenario.gains
    )

    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("thrustalloc")
    proc.addTask(sim.CreateNewTask("dynamics", nanos(h)), 300)
    proc.addTask(sim.CreateNewTask("control", nanos(period)), 200)
    proc.addTask(sim.CreateNewTask("thrusters", nanos(h)), 100)

    sc = _spacecraft(scenario, true_thrusters.com if body.com is None else body.com)
    sim.AddModelToTask("dynamics", sc)

    t_min = pulses.get("min_on_time", 0.0)
    thrusters = thruster_effector(true_thrusters, min_on_time=t_min)
    sc.addDynamicEffector(thrusters)
    sim.AddModelToTask("thrusters", thrusters)

    if guidance:
        ctrl, chain = _guidance_chain(scenario, sc)
        for module, priority in zip(chain, (50, 40, 30)):
            sim.AddModelToTask("control", module, None, priority)
    else:
        ctrl = controller_module(controller)
        ctrl.scStateInMsg.subscribeTo(sc.scStateOutMsg)
    amod = allocator_module(alloc, modulator, record=True)
    amod.cmdTorqueInMsg.subscribeTo(ctrl.cmdTorqueOutMsg)
    amod.cmdForceInMsg.subscribeTo(ctrl.cmdForceOutMsg)
    thrusters.cmdsInMsg.subscribeTo(amod.onTimeOutMsg)
    sim.AddModelToTask("control", ctrl, None, 20)
    sim.AddModelToTask("control", amod, None, 10)
    state_log = sc.scStateOutMsg.recorder(nanos(period))
    sim.AddModelToTask("control", state_log, None, 5)
    check_wiring(sim, allocator=amod, thrusters=thrusters, spacecraft=sc)

    t0 = time.perf_counter()
    sim.InitializeSimulation()
    sim.ConfigureStopTime(nanos(period) * steps)
    sim.ExecuteSimulation()
    wall = time.perf_counter() - t0
    return _measure(
        scenario, allocator_name, state_log, amod.records[:steps], true_thrusters, wall
    )


def _spacecraft(scenario: Any, com: FloatArray) -> Any:
    """Basilisk's rigid hub with the scenario's body, centre of mass and initial state."""
    from Basilisk.simulation import spacecraft
    from Basilisk.utilities import RigidBodyKinematics

    body = scenario.body
    sc = spacecraft.Spacecraft()
    sc.ModelTag = "spacecraft"
    sc.hub.mHub = float(body.mass)
    sc.hub.r_BcB_B = column(com)
    sc.hub.IHubPntBc_B = [[float(v) for v in row] for row in body.inertia]
    init = scenario.initial
    sc.hub.r_CN_NInit = column(init.position)
    sc.hub.v_CN_NInit = column(init.velocity)
    sc.hub.sigma_BNInit = column(RigidBodyKinematics.EP2MRP(init.attitude))
    sc.hub.omega_BN_BInit = column(init.rate)
    return sc


def _guidance_chain(scenario: Any, sc: Any) -> tuple[Any, tuple[Any, Any, Any]]:
    """``simpleNav`` -> ``inertial3D`` -> ``attTrackingError`` -> :func:`guidance_module`.

    Returns the guidance module (linked to the other three) and the three Basilisk
    modules in the order they run.
    """
    from Basilisk.fswAlgorithms import attTrackingError, inertial3D
    from Basilisk.simulation import simpleNav
    from Basilisk.utilities import RigidBodyKinematics

    nav = simpleNav.SimpleNav()
    nav.ModelTag = "navigation"
    nav.scStateInMsg.subscribeTo(sc.scStateOutMsg)
    reference = inertial3D.inertial3D()
    reference.ModelTag = "reference"
    reference.sigma_R0N = [float(v) for v in RigidBodyKinematics.EP2MRP(scenario.target_attitude)]
    tracking = attTrackingError.attTrackingError()
    tracking.ModelTag = "tracking"
    tracking.attNavInMsg.subscribeTo(nav.attOutMsg)
    tracking.attRefInMsg.subscribeTo(reference.attRefOutMsg)
    ctrl = guidance_module(scenario.body, scenario.target_position, scenario.gains)
    ctrl.attGuidInMsg.subscribeTo(tracking.attGuidOutMsg)
    ctrl.transNavInMsg.subscribeTo(nav.transOutMsg)
    ctrl.attNavInMsg.subscribeTo(nav.attOutMsg)
    return ctrl, (nav, reference, tracking)


def _measure(
    scenario: Any,
    allocator_name: str,
    state_log: Any,
    records: list[Any],
    true_thrusters: ThrusterConfig,
    wall: float,
) -> BasiliskRun:
    """The :class:`BasiliskRun` of a finished run: errors, fuel, settling, statuses."""
    from Basilisk.utilities import RigidBodyKinematics

    from thrustalloc.sim.attitude import attitude_error_deg
    from thrustalloc.sim.closed_loop import settling_time

    times = np.asarray(state_log.times(), dtype=float) / NS
    sigma = np.asarray(state_log.sigma_BN, dtype=float)
    quats = np.array([RigidBodyKinematics.MRP2EP(s) for s in sigma])
    att = attitude_error_deg(quats, scenario.target_attitude)
    pos = np.linalg.norm(np.asarray(state_log.r_CN_N) - scenario.target_position, axis=1)
    fuel = float(sum(np.sum(r.on_times * true_thrusters.f_max) for r in records))
    return BasiliskRun(
        allocator=allocator_name,
        times=times,
        attitude_error_deg=att,
        position_error_m=pos,
        fuel_Ns=fuel,
        final_attitude_error_deg=float(att[-1]),
        final_position_error_m=float(pos[-1]),
        settling_time_s=settling_time(times, att, pos, scenario.settling),
        statuses=dict(Counter(r.status for r in records)),
        allocate_time_us_median=float(np.median([r.allocate_time for r in records]) * 1e6),
        wall_time_s=wall,
    )
