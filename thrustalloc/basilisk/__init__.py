"""Basilisk adapter: thrustalloc layouts and allocators inside a Basilisk simulation.

Needs the ``basilisk`` extra (``pip install "thrustalloc[basilisk]"``, which installs
``bsk`` from PyPI). Basilisk is imported when a function of this package is first called,
never by ``import thrustalloc`` or ``import thrustalloc.basilisk``.

- :func:`thruster_effector` turns a :class:`~thrustalloc.config.ThrusterConfig` into
  Basilisk's ``thrusterDynamicEffector`` (positions, directions, maximum thrust,
  minimum on-time), and :func:`thruster_config_message` into the flight-software
  ``THRArrayConfigMsg`` Basilisk's own firing modules read (:mod:`.thrusters`).
- :func:`allocator_module` builds a Basilisk Python module that, every control period,
  reads a wrench command (``CmdTorqueBodyMsg`` and ``CmdForceBodyMsg``), allocates it
  with any thrustalloc allocator, turns the thrusts into on-times with a
  :class:`~thrustalloc.pulses.PulseModulator` and writes ``THRArrayOnTimeCmdMsg``
  (``thrustalloc.basilisk.modules``).
- :func:`on_time_module` is the same for an allocator that answers with on-times (the
  ``onoff`` allocator): its on-times go straight to ``THRArrayOnTimeCmdMsg``, no
  modulator (``thrustalloc.basilisk.ontimes``).
- :func:`controller_module` wraps a controller callable ``(state, t) -> wrench`` (such
  as :class:`thrustalloc.sim.PDController`) as a module that reads the spacecraft state
  and writes the two wrench messages: attitude and translation guidance in one piece.
- :func:`guidance_module` is the same PD law fed by Basilisk's guidance chain: it reads
  ``AttGuidMsg`` (e.g. from ``attTrackingError``) and the navigation messages.
- :func:`basilisk_on_times` runs Basilisk's own ``thrFiringSchmitt`` or
  ``thrFiringRemainder`` on a sequence of thrust commands, to check a modulator against
  (``thrustalloc.basilisk.firing``).
- :func:`check_wiring` refuses a simulation in which the thruster effector would take
  each command late (or early): where the effector sits decides when a command acts
  (``thrustalloc.basilisk.wiring``, with the right wiring).
- :func:`run_scenario` flies a :class:`thrustalloc.sim.Scenario` in Basilisk (spacecraft
  hub, thrusters, the modules above) and returns what the harness reports
  (``thrustalloc.basilisk.scenario``).
"""

from __future__ import annotations

from thrustalloc.basilisk._bsk import require_basilisk
from thrustalloc.basilisk.firing import basilisk_on_times
from thrustalloc.basilisk.modules import (
    BASILISK_SATURATION,
    allocator_module,
    controller_module,
    guidance_module,
)
from thrustalloc.basilisk.modules import StepRecord as StepRecord
from thrustalloc.basilisk.ontimes import on_time_module
from thrustalloc.basilisk.scenario import BasiliskRun, run_scenario
from thrustalloc.basilisk.thrusters import thruster_config_message, thruster_effector
from thrustalloc.basilisk.wiring import check_wiring, schedule

__all__ = [
    "BASILISK_SATURATION",
    "BasiliskRun",
    "allocator_module",
    "basilisk_on_times",
    "check_wiring",
    "controller_module",
    "guidance_module",
    "on_time_module",
    "require_basilisk",
    "run_scenario",
    "schedule",
    "thruster_config_message",
    "thruster_effector",
]
