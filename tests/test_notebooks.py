"""The notebooks: stored clean, and (with THRUSTALLOC_LONG=1) run top to bottom here.

The documentation build (tests/test_docs_build.py) executes every notebook in a fresh
kernel and fails on the first failing cell, so the default suite does not run them a
second time; ``THRUSTALLOC_LONG=1`` runs them here too, without Sphinx.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
PATHS = sorted(NOTEBOOKS.glob("*.ipynb"))


@pytest.mark.slow
@pytest.mark.skipif(
    os.environ.get("THRUSTALLOC_LONG") != "1",
    reason="the docs build executes the notebooks (tests/test_docs_build.py); "
    "THRUSTALLOC_LONG=1 runs them here too",
)
@pytest.mark.parametrize("path", PATHS, ids=[p.name for p in PATHS])
def test_notebook_runs(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb,
        timeout=300,
        kernel_name="python3",
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute()  # raises CellExecutionError at the first failing cell
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, f"{path.name} has no code cells"
    assert all(c.execution_count is not None for c in code)
    errors = [o for c in code for o in c.outputs if o.output_type == "error"]
    assert not errors, errors


def test_compare_notebook_is_stored_without_outputs() -> None:
    """The notebook must not depend on, or ship, results from an earlier run."""
    nb = nbformat.read(NOTEBOOKS / "compare_allocators.ipynb", as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None


@pytest.mark.parametrize("path", PATHS, ids=[p.name for p in PATHS])
def test_no_stored_output_carries_a_warning(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    for k, cell in enumerate(nb.cells):
        for output in cell.get("outputs", []):
            text = json.dumps(output)
            assert "Warning" not in text, f"{path.name} cell {k}: {text[:200]}"
