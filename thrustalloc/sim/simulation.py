"""One manoeuvre flown with each allocator: :func:`simulate`.

:func:`simulate` builds each allocator for the scenario's layout (options checked
once, by :mod:`thrustalloc.allocators.selection`), flies the manoeuvre with it
(:func:`~thrustalloc.sim.run`) and returns a :class:`~thrustalloc.sim.Simulation`.
Many dispersed copies of a manoeuvre are a campaign: :func:`~thrustalloc.sim.campaign`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from thrustalloc.allocators import allocator as build
from thrustalloc.allocators.selection import allocator_names, options_for
from thrustalloc.sim.closed_loop import Controller, run
from thrustalloc.sim.results import Simulation
from thrustalloc.sim.scenario import Scenario, default_scenario
from thrustalloc.sim.scenario_file import load_scenario
from thrustalloc.sim.valves import with_control_period

__all__ = ["simulate"]


def simulate(
    scenario: Scenario | str | Path | None = None,
    allocators: Iterable[str] | str | None = None,
    *,
    backend: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    controller: Controller | None = None,
    modulator: Any = None,
    compiled: bool = True,
) -> Simulation:
    """Fly one manoeuvre with each allocator.

    Parameters
    ----------
    scenario : Scenario or str or path, optional
        A scenario, or a TOML scenario file; default :func:`default_scenario`.
    allocators : str or iterable of str, optional
        Allocator names; default the scenario's ``allocators``, else every registered
        allocator.
    backend : str, optional
        Solver backend for every allocator that takes one.
    options : mapping of str to mapping, optional
        Allocator options by name (over the scenario's).
    controller, modulator, compiled
        As in :func:`~thrustalloc.sim.run`; a modulator object is reset before each
        run.

    Returns
    -------
    Simulation
        One :class:`~thrustalloc.sim.SimResult` per allocator, in order, indexed by
        position or by allocator name (``sim["lp"]``).

    Raises
    ------
    OptionError
        No allocator, an unknown or repeated one, options for an allocator not run,
        or an option an allocator does not have.
    BackendNotFound
        An unknown or missing backend.
    ConfigError
        A bad scenario file.

    Examples
    --------
    >>> from thrustalloc.sim import default_scenario
    >>> sim = simulate(default_scenario(duration=1.0), ["lp", "pinv"])
    >>> [r.allocator for r in sim], sim["lp"].statuses["optimal"]
    (['lp', 'pinv'], 10)
    """
    if scenario is None:
        scenario = default_scenario()
    elif not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    names = allocator_names(allocators, scenario.allocators)
    opts = options_for(names, options, backend=backend, base=scenario.options)
    opts = with_control_period(names, opts, scenario.control_period)
    # every allocator is built (its option values checked) before the first run
    allocs = [build(name, scenario.layout, **opts[name]) for name in names]
    results = [
        run(scenario, alloc, controller=controller, modulator=modulator, compiled=compiled)
        for alloc in allocs
    ]
    return Simulation(scenario, tuple(results))
