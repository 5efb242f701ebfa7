"""The set-up claims of the backends page hold: what `pip install .` alone gives, and
`backends --all` (the page shows `thrustalloc backends` as it runs when the docs build).

The core install is simulated from the installed metadata: a module counts as installed
after `pip install .` iff its distribution is among the core dependencies of
thrustalloc or their dependencies (no extras).
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

import pytest

packaging = pytest.importorskip("packaging.requirements")
from packaging.requirements import Requirement  # noqa: E402
from packaging.utils import canonicalize_name  # noqa: E402

from thrustalloc.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAGE = (ROOT / "docs" / "guide" / "backends.md").read_text(encoding="utf-8")


def _core_closure() -> set[str]:
    """Canonical names of the distributions `pip install .` brings (no extras)."""
    seen: set[str] = set()
    todo = ["thrustalloc"]
    while todo:
        name = todo.pop()
        try:
            reqs = metadata.requires(name) or []
        except metadata.PackageNotFoundError:
            continue
        for text in reqs:
            req = Requirement(text)
            if req.marker is not None and not req.marker.evaluate({"extra": ""}):
                continue
            dist = canonicalize_name(req.name)
            if dist not in seen:
                seen.add(dist)
                todo.append(dist)
    return seen


def _rows(text: str) -> dict[str, str]:
    """backend -> installed column of a `thrustalloc backends` table."""
    out = {}
    for line in text.strip().splitlines()[2:]:
        cells = line.split(None, 4)
        out[cells[0]] = cells[4]
    return out


def test_backends_page_shows_the_live_table():
    assert "```{command-output} thrustalloc backends\n```" in PAGE


def test_core_install_lacks_exactly_what_the_readme_says(monkeypatch, capsys):
    closure = _core_closure()
    assert {"numpy", "scipy", "cvxpy", "daqp", "highspy"} <= closure
    dists = metadata.packages_distributions()

    def core_has(module: str) -> bool:
        return any(canonicalize_name(d) in closure for d in dists.get(module, ()))

    assert main(["backends"]) == 0
    documented = _rows(capsys.readouterr().out)  # with the test extra installed
    monkeypatch.setattr("thrustalloc.solvers.base.module_available", core_has)
    assert main(["backends"]) == 0
    core = _rows(capsys.readouterr().out)
    missing = set(documented) - set(core)
    assert missing == {"qpsolvers:quadprog"}
    assert "except\n`qpsolvers:quadprog`" in PAGE or "except `qpsolvers:quadprog`" in PAGE
    assert main(["backends", "--all"]) == 0
    every = _rows(capsys.readouterr().out)
    assert every["qpsolvers:quadprog"] == "no: pip install qpsolvers quadprog"
    assert "`no: pip install qpsolvers quadprog`" in PAGE
    assert set(core) <= set(every)


def test_quadprog_is_in_the_test_extra_not_the_core():
    core = {
        canonicalize_name(Requirement(r).name)
        for r in metadata.requires("thrustalloc")
        if Requirement(r).marker is None
    }
    assert "quadprog" not in core
    test_extra = [
        Requirement(r)
        for r in metadata.requires("thrustalloc")
        if Requirement(r).marker is not None and Requirement(r).marker.evaluate({"extra": "test"})
    ]
    assert "quadprog" in {canonicalize_name(r.name) for r in test_extra}


def test_backends_page_documents_backends_all():
    assert "thrustalloc backends --all" in PAGE
