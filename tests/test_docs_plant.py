"""docs/guide/plant.md: every python block runs and gives the values its comments claim.

The blocks run in order in one namespace, with the claim rules of the README's test
(``tests/test_doc_blocks.py``). Blocks fenced ```python basilisk need Basilisk and are
skipped, saying so, when it is not installed (an error with
THRUSTALLOC_REQUIRE_BASILISK=1). Then the docstring examples of the plant's modules run
as doctests.
"""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import os
from pathlib import Path

import pytest
from test_doc_blocks import python_blocks, run_block

PAGE = Path(__file__).resolve().parents[1] / "docs" / "guide" / "plant.md"
BLOCKS = python_blocks(PAGE.read_text(encoding="utf-8"))
HAVE_BASILISK = importlib.util.find_spec("Basilisk") is not None
MODULES = [
    "thrustalloc.sim.plant.hill",
    "thrustalloc.sim.plant.disturbances",
    "thrustalloc.sim.plant.environment",
    "thrustalloc.sim.plant.thruster_errors",
    "thrustalloc.sim.plant.sensors",
    "thrustalloc.sim.controller",
    "thrustalloc.pulses",
    "thrustalloc.basilisk.wiring",
]


def needs_basilisk(block) -> bool:
    return "basilisk" in block.info.split()


def test_page_runs_as_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "__plant_page__"}
    checked = 0
    ran = 0
    for block in BLOCKS:
        if needs_basilisk(block) and not HAVE_BASILISK:
            if os.environ.get("THRUSTALLOC_REQUIRE_BASILISK") == "1":
                raise ImportError("THRUSTALLOC_REQUIRE_BASILISK=1 but Basilisk is not installed")
            continue
        checked += run_block(block, ns)
        ran += 1
    assert ran >= 8 if HAVE_BASILISK else ran >= 6
    assert checked >= 10


@pytest.mark.skipif(not HAVE_BASILISK, reason="Basilisk is not installed: its blocks are skipped")
def test_page_has_its_basilisk_blocks():
    assert sum(needs_basilisk(b) for b in BLOCKS) == 2


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    if name.startswith("thrustalloc.basilisk") and not HAVE_BASILISK:
        if os.environ.get("THRUSTALLOC_REQUIRE_BASILISK") == "1":
            raise ImportError("THRUSTALLOC_REQUIRE_BASILISK=1 but Basilisk is not installed")
        pytest.skip("Basilisk is not installed: pip install 'thrustalloc[basilisk]'")
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE, verbose=False)
    assert result.attempted > 0
    assert result.failed == 0
