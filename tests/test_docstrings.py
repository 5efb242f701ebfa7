"""Every public name of the API reference has a numpydoc Examples section, and it runs.

The public names are those the reference documents (docs/conf.py's ``API_MODULES``,
each module's ``__all__``, a name a later module re-exports documented once). Each
class and function must have an ``Examples`` section; the examples run as doctests
in their own module's namespace. Constants are documented by their ``#:`` comments and
carry no examples. Names of an optional extra that is not installed are skipped.
"""

from __future__ import annotations

import ast
import doctest
import importlib
import importlib.util
import inspect
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = re.compile(r"^Examples\n-{3,}\n", re.M)
#: Modules whose examples need an optional extra, and the module the extra installs.
OPTIONAL = {"thrustalloc.basilisk": "Basilisk", "thrustalloc.plots": "matplotlib"}


def api_modules() -> list[str]:
    """The modules of the API reference, read from docs/conf.py without running it."""
    tree = ast.parse((ROOT / "docs" / "conf.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "API_MODULES" for t in node.targets
        ):
            return list(ast.literal_eval(node.value))
    raise AssertionError("docs/conf.py has no API_MODULES")


def public_names() -> list[tuple[str, str]]:
    """``(module, name)`` of every documented class and function, as the reference lists."""
    out, seen = [], set()
    for module_name in api_modules():
        try:
            module = importlib.import_module(module_name)
        except ImportError:  # an optional extra (matplotlib, Basilisk) not installed
            continue
        for name in sorted(n for n in module.__all__ if not n.startswith("_")):
            obj = getattr(module, name)
            if not isinstance(obj, type) and not inspect.isfunction(obj):
                continue  # constants: their #: comment is their documentation
            if id(obj) in seen:
                continue
            seen.add(id(obj))
            out.append((module_name, name))
    return out


PUBLIC = public_names()


def test_the_walk_finds_the_reference_s_names():
    names = {f"{m}.{n}" for m, n in PUBLIC}
    assert {"thrustalloc.ThrusterConfig", "thrustalloc.allocator"} <= names
    assert "thrustalloc.solvers.LP" in names and "thrustalloc.pulses.PulseModulator" not in names
    assert len(PUBLIC) > 80


@pytest.mark.parametrize(("module_name", "name"), PUBLIC, ids=[f"{m}.{n}" for m, n in PUBLIC])
def test_public_name_has_examples_that_run(module_name, name):
    obj = getattr(importlib.import_module(module_name), name)
    for prefix, extra in OPTIONAL.items():
        if obj.__module__.startswith(prefix) and importlib.util.find_spec(extra) is None:
            pytest.skip(f"{extra} is not installed")
    doc = inspect.getdoc(obj) or ""
    assert EXAMPLES.search(doc), f"{module_name}.{name}: no numpydoc Examples section"
    home = importlib.import_module(obj.__module__)
    finder = doctest.DocTestFinder(recurse=False)
    tests = [t for t in finder.find(obj, name, globs=dict(vars(home))) if t.examples]
    assert tests, f"{module_name}.{name}: the Examples section has no >>> lines"
    runner = doctest.DocTestRunner(
        optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False
    )
    report: list[str] = []
    for test in tests:
        runner.run(test, out=report.append)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{module_name}.{name}:\n" + "".join(report)
