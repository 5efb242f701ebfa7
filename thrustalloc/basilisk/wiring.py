"""Where the allocator and the thrusters sit in a Basilisk simulation, checked.

Basilisk's ``thrusterDynamicEffector`` reads its on-time command in its own
``UpdateState`` and starts the firing at the time the command was *written*; the
spacecraft integrates the step from ``t`` to ``t + h`` in its ``UpdateState`` at
``t + h``. A command written at ``t`` therefore acts from ``t`` only if the effector
reads it after the allocator module writes it and before the spacecraft integrates past
``t``. The right wiring, as :func:`~thrustalloc.basilisk.run_scenario` builds it::

    proc.addTask(sim.CreateNewTask("dynamics", h), 300)     # spacecraft: state at t
    proc.addTask(sim.CreateNewTask("control", period), 200) # controller, allocator at t
    proc.addTask(sim.CreateNewTask("thrusters", h), 100)    # effector reads the command
    sim.AddModelToTask("dynamics", spacecraft)
    sim.AddModelToTask("control", allocator_module)
    sim.AddModelToTask("thrusters", effector)
    check_wiring(sim, allocator=allocator_module, thrusters=effector, spacecraft=spacecraft)

Adding the effector to the dynamics task after the spacecraft (the obvious place, and
what ``AddModelToTask`` does with equal priorities) has it read each command one
dynamics step late, with no word from Basilisk: the first step of every command fires
the previous one. :func:`check_wiring` works out the order in which Basilisk will call
the three modules (processes by priority, then their due tasks by priority, then the
models of each task in order, as ``SimModel``, ``SysProcess`` and ``SysModelTask`` do)
and refuses such a wiring with one line naming the fix.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from thrustalloc.basilisk._bsk import NS
from thrustalloc.errors import OptionError

__all__ = ["check_wiring", "schedule"]

_FIX = (
    "add the effector to a task of its own at the dynamics rate that runs after the control "
    "task (e.g. priorities dynamics 300, control 200, thrusters 100 in one process)"
)


@dataclass(frozen=True)
class Call:
    """One ``UpdateState`` call in the order Basilisk makes them."""

    time_ns: int
    order: tuple[int, int, int, int]  # process, -task priority, task position, model position
    module_id: int
    task: str


def _placements(sim: Any) -> list[tuple[tuple[int, int, int, int], int, int, int, str]]:
    """Every model in the simulation: (order key, module id, period, first time, task)."""
    out = []
    processes = sorted(
        enumerate(sim.procList), key=lambda p: -p[1].processData.processPriority
    )  # SimModel.addNewProcess: by priority, stable
    for rank, (_, proc) in enumerate(processes):
        for position, entry in enumerate(proc.processData.processTasks):
            task = entry.TaskPtr
            for m, pair in enumerate(task.TaskModels):
                key = (rank, -int(entry.taskPriority), position, m)
                out.append(
                    (
                        key,
                        int(pair.ModelPtr.moduleID),
                        int(task.TaskPeriod),
                        int(task.FirstTaskTime),
                        str(task.TaskName),
                    )
                )
    return out


def schedule(sim: Any, until_ns: int) -> list[Call]:
    """The ``UpdateState`` calls of every model up to ``until_ns``, in Basilisk's order.

    Parameters
    ----------
    sim : Basilisk.utilities.SimulationBaseClass.SimBaseClass
        A single-threaded simulation, before or after ``InitializeSimulation``.
    until_ns : int
        Last time, ns.

    Returns
    -------
    list of Call
        Sorted by time, then process (higher priority first), then task within its
        process (higher priority first, then the order added), then model within its task
        (higher priority first, then the order added).

    Examples
    --------
    >>> from Basilisk.utilities import SimulationBaseClass
    >>> from thrustalloc.basilisk import controller_module, schedule
    >>> sim = SimulationBaseClass.SimBaseClass()
    >>> sim.CreateNewProcess("fly").addTask(sim.CreateNewTask("control", 100_000_000), 200)
    >>> sim.AddModelToTask("control", controller_module(lambda state, t: [0.0] * 6))
    >>> [(c.time_ns, c.task) for c in schedule(sim, 200_000_000)]
    [(0, 'control'), (100000000, 'control'), (200000000, 'control')]
    """
    calls = []
    for key, module_id, period, first, name in _placements(sim):
        t = first
        while t <= until_ns:
            calls.append(Call(t, key, module_id, name))
            if period <= 0:
                break
            t += period
    calls.sort(key=lambda c: (c.time_ns, c.order))
    return calls


def _tag(module: Any) -> str:
    return repr(getattr(module, "ModelTag", "") or type(module).__name__)


def check_wiring(sim: Any, *, allocator: Any, thrusters: Any, spacecraft: Any) -> None:
    """Refuse a wiring in which a command does not reach the thrusters in its own step.

    Parameters
    ----------
    sim : Basilisk.utilities.SimulationBaseClass.SimBaseClass
        The simulation with every model added to its tasks (single-threaded).
    allocator : SysModel
        The module that writes the on-time commands (:func:`allocator_module`, or
        Basilisk's own firing module).
    thrusters : Basilisk.simulation.thrusterDynamicEffector.ThrusterDynamicEffector
        The effector that reads them.
    spacecraft : Basilisk.simulation.spacecraft.Spacecraft
        The hub the effector is attached to.

    Raises
    ------
    OptionError
        One line naming the fix, unless the effector reads every command in the step it
        is written, after the allocator and after the spacecraft has integrated up to
        that time: a module in no task; an effector that reads each command after the
        spacecraft has integrated past its time (late: the command acts one or more
        dynamics steps after it was computed), or a step later even before that (then
        Basilisk drops the first command: it is stamped with the time of the reset
        message already read), or before the spacecraft has integrated up to it
        (early: it acts in the step before, on a state the controller never saw); or an
        effector that runs less often than the allocator (commands lost).

    Examples
    --------
    >>> from Basilisk.simulation import spacecraft
    >>> from Basilisk.utilities import SimulationBaseClass
    >>> import thrustalloc as ta
    >>> from thrustalloc.basilisk import allocator_module, thruster_effector
    >>> layout = ta.load_config("paper16")
    >>> sim = SimulationBaseClass.SimBaseClass()
    >>> proc = sim.CreateNewProcess("fly")
    >>> proc.addTask(sim.CreateNewTask("dynamics", 1_000_000), 300)
    >>> proc.addTask(sim.CreateNewTask("control", 100_000_000), 200)
    >>> hub, thrusters = spacecraft.Spacecraft(), thruster_effector(layout)
    >>> hub.addDynamicEffector(thrusters)
    >>> amod = allocator_module(ta.allocator("lp", layout), ta.PulseModulator(layout.f_max, 0.1))
    >>> sim.AddModelToTask("dynamics", hub)
    >>> sim.AddModelToTask("dynamics", thrusters)  # after the hub: one step late
    >>> sim.AddModelToTask("control", amod)
    >>> check_wiring(sim, allocator=amod, thrusters=thrusters, spacecraft=hub)
    ... # doctest: +ELLIPSIS
    Traceback (most recent call last):
    thrustalloc.errors.OptionError: thruster effector ... every command acts 0.001 s late; ...
    """
    ids = {
        "allocator": int(allocator.moduleID),
        "thrusters": int(thrusters.moduleID),
        "spacecraft": int(spacecraft.moduleID),
    }
    placed = {mid for _, mid, *_ in _placements(sim)}
    for role, mid in ids.items():
        if mid not in placed:
            module = {"allocator": allocator, "thrusters": thrusters, "spacecraft": spacecraft}
            raise OptionError(
                f"{role} {_tag(module[role])} is in no task of the simulation, so it never "
                f"runs; add it with sim.AddModelToTask"
            )
    mine = [(p, f) for _, mid, p, f, _ in _placements(sim) if mid in ids.values()]
    calls = schedule(sim, 4 * max(p for p, _ in mine) + max(f for _, f in mine))
    writes = [i for i, c in enumerate(calls) if c.module_id == ids["allocator"]]
    for i_w in writes[:2]:  # the first command (at reset time) and a regular one
        _check_command(calls, i_w, ids, (allocator, thrusters, spacecraft))


def _check_command(
    calls: list[Call], i_w: int, ids: dict[str, int], modules: tuple[Any, Any, Any]
) -> None:
    """Raise unless the command written by call ``i_w`` is read in its step, on time."""
    allocator, thrusters, spacecraft = (_tag(m) for m in modules)
    t_w = calls[i_w].time_ns
    reads = [i for i in range(i_w + 1, len(calls)) if calls[i].module_id == ids["thrusters"]]
    if not reads:
        raise OptionError(
            f"thruster effector {thrusters} never runs after the allocator {allocator}; {_FIX}"
        )
    i_r = reads[0]
    if any(calls[i].module_id == ids["allocator"] for i in range(i_w + 1, i_r)):
        raise OptionError(
            f"thruster effector {thrusters} runs less often than the allocator {allocator}: "
            f"commands are lost; {_FIX}"
        )
    steps = [c.time_ns for c in calls if c.module_id == ids["spacecraft"]]
    # the spacecraft's state is known up to its last call before the read (its first call
    # integrates nothing: the initial state is known before it)
    before = [c.time_ns for c in calls[:i_r] if c.module_id == ids["spacecraft"]]
    delay = ((before[-1] if before else steps[0]) - t_w) / NS
    if delay > 0:
        raise OptionError(
            f"thruster effector {thrusters} reads each command of {allocator} after the "
            f"spacecraft {spacecraft} has integrated past it: every command acts "
            f"{delay:g} s late; {_FIX}"
        )
    if calls[i_r].time_ns > t_w:
        raise OptionError(
            f"thruster effector {thrusters} reads each command of {allocator} a step after "
            f"it is written: the first command, stamped like the reset message the effector "
            f"read before it, is dropped; {_FIX}"
        )
    if delay < 0:
        raise OptionError(
            f"thruster effector {thrusters} reads each command of {allocator} before the "
            f"spacecraft {spacecraft} has integrated up to it: every command acts "
            f"{-delay:g} s early, on a state the controller never saw; run the spacecraft's "
            f"task first (the highest priority)"
        )
