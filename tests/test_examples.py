"""The Examples sections of the checks and of the simulation harness run as doctests."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "thrustalloc.allocators.options",
    "thrustalloc.allocators.selection",
    "thrustalloc.allocators.rows",
    "thrustalloc.solvers.dualsimplex_",
    "thrustalloc.solvers.elastic",
    "thrustalloc.validate",
    "thrustalloc.numeric",
    "thrustalloc.wrench",
    "thrustalloc._input",
    "thrustalloc.compare_allocators",
    "thrustalloc.interrupts",
    "thrustalloc.cli._args",
    "thrustalloc.sim.results",
    "thrustalloc.sim.closed_loop",
    "thrustalloc.sim.scenario",
    "thrustalloc.sim.scenario_limits",
    "thrustalloc.sim.attitude",
    "thrustalloc.sim.scenario_file",
    "thrustalloc.sim.dispersions",
    "thrustalloc.sim.modulator",
    "thrustalloc.sim.simulation",
    "thrustalloc.sim.cdop_study",
    "thrustalloc.sim.study_stats",
]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS, verbose=False)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed"
