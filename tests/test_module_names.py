"""No package exports a name that hides one of its own submodules.

``thrustalloc.cdop_summary`` (say) must be one thing: were it both the function the
package exports and a module of the package, ``import thrustalloc.cdop_summary`` would
bind the module and the package's ``from ... import cdop_summary`` the function, and
which one a user gets would depend on import order.
"""

from __future__ import annotations

import importlib
import pkgutil
import types

import pytest

import thrustalloc.solvers  # installed from solvers/, not a folder of thrustalloc/

OPTIONAL = ("thrustalloc.basilisk",)  # needs Basilisk to import


def _submodules() -> list[str]:
    found = []
    for package in (thrustalloc, thrustalloc.solvers):
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            if not info.name.startswith(OPTIONAL) and not info.name.endswith(".__main__"):
                found.append(info.name)
    return found


SUBMODULES = _submodules()


def test_submodules_are_found() -> None:
    assert {"thrustalloc.cdop_sizes", "thrustalloc.sim.closed_loop"} <= set(SUBMODULES)
    assert "thrustalloc.solvers.base" in SUBMODULES


@pytest.mark.parametrize("name", SUBMODULES)
def test_no_exported_name_hides_the_module(name: str) -> None:
    importlib.import_module(name)
    parent, _, leaf = name.rpartition(".")
    package = importlib.import_module(parent)
    bound = getattr(package, leaf)
    assert isinstance(bound, types.ModuleType), f"{name} is hidden by a {type(bound).__name__}"


@pytest.mark.parametrize(
    ("function", "module"),
    [
        ("cdop_summary", "cdop_sizes"),
        ("compare", "compare_allocators"),
        ("sim.campaign", "sim.campaigns"),
        ("sim.run", "sim.closed_loop"),
    ],
)
def test_renamed_modules_hold_the_functions(function: str, module: str) -> None:
    owner, _, leaf = f"thrustalloc.{function}".rpartition(".")
    func = getattr(importlib.import_module(owner), leaf)
    assert callable(func) and not isinstance(func, types.ModuleType)
    assert func.__module__ == f"thrustalloc.{module}"
