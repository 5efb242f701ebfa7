"""Closed-loop simulation: a rigid body, a controller, an allocator and thrusters.

:func:`simulate` flies one manoeuvre (:func:`default_scenario` or a TOML file read by
:func:`load_scenario`) with each allocator and returns a :class:`Simulation`: one
:class:`SimResult` per allocator (fuel, settling time, final errors, counts of
statuses, allocate() time and the :class:`SimRecord` of every step), indexed by
position or allocator name. :func:`run` flies one allocator you built.
:func:`campaign` flies many dispersed copies of a manoeuvre, in-process or on Dask,
and summarises them with percentiles in a :class:`Campaign`.
Importing this package imports neither numba, nor dask, nor matplotlib; the
integration kernel is compiled on the first run.
"""

from __future__ import annotations

from thrustalloc.sim.body import DEFAULT_INERTIA, DEFAULT_MASS, RigidBody, State
from thrustalloc.sim.campaigns import Campaign, CampaignRun, campaign
from thrustalloc.sim.closed_loop import run
from thrustalloc.sim.controller import Gains, Integral, PDController, PIDController
from thrustalloc.sim.dispersions import Dispersions
from thrustalloc.sim.events import Event
from thrustalloc.sim.results import SimRecord, SimResult, Simulation, settling_time
from thrustalloc.sim.scenario import Scenario, Settling, default_scenario
from thrustalloc.sim.scenario_file import load_scenario
from thrustalloc.sim.simulation import simulate

__all__ = [
    "DEFAULT_INERTIA",
    "DEFAULT_MASS",
    "Campaign",
    "CampaignRun",
    "Dispersions",
    "Event",
    "Gains",
    "Integral",
    "PDController",
    "PIDController",
    "RigidBody",
    "Scenario",
    "Settling",
    "SimRecord",
    "SimResult",
    "Simulation",
    "State",
    "campaign",
    "default_scenario",
    "load_scenario",
    "run",
    "settling_time",
    "simulate",
]
