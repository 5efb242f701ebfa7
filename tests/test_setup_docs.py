"""The README's set-up claims hold: what `pip install .` alone gives, and `backends --all`.

The core install is simulated from the installed metadata: a module counts as installed
after `pip install .` iff its distribution is among the core dependencies of
thrustalloc or their dependencies (no extras).
"""

from __future__ import annotations

import re
from importlib import metadata
from pathlib import Path

import pytest

packaging = pytest.importorskip("packaging.requirements")
from packaging.requirements import Requirement  # noqa: E402
from packaging.utils import canonicalize_name  # noqa: E402

from thrustalloc.cli import main  # noqa: E402

README = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")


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


def _readme_table() -> dict[str, str]:
    m = re.search(r"```\n\$ thrustalloc backends\n(.*?)```", README, re.S)
    assert m, "README shows the output of `thrustalloc backends`"
    return _rows(m.group(1))


def test_readme_backends_table_is_what_the_test_extra_installs(capsys):
    assert main(["backends"]) == 0
    assert _rows(capsys.readouterr().out) == _readme_table()


def test_core_install_lacks_exactly_what_the_readme_says(monkeypatch, capsys):
    closure = _core_closure()
    assert {"numpy", "scipy", "cvxpy", "daqp", "highspy"} <= closure
    dists = metadata.packages_distributions()

    def core_has(module: str) -> bool:
        return any(canonicalize_name(d) in closure for d in dists.get(module, ()))

    monkeypatch.setattr("thrustalloc.solvers.base.module_available", core_has)
    assert main(["backends"]) == 0
    core = _rows(capsys.readouterr().out)
    documented = _readme_table()
    missing = set(documented) - set(core)
    assert missing == {"qpsolvers:quadprog"}
    assert "except `qpsolvers:quadprog`" in README
    assert main(["backends", "--all"]) == 0
    every = _rows(capsys.readouterr().out)
    assert every["qpsolvers:quadprog"] == "no: pip install qpsolvers quadprog"
    assert "`no: pip install qpsolvers quadprog`" in README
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


def test_readme_documents_backends_all():
    assert "thrustalloc backends --all" in README


def test_readme_benchmark_run_count_matches_the_script():
    script = (
        Path(__file__).resolve().parents[1] / "benchmarks" / "bench_allocators.py"
    ).read_text()
    repeat = int(re.search(r'"--repeat", type=int, default=(\d+)', script).group(1))
    calls = int(re.search(r'"--calls", type=int, default=(\d+)', script).group(1))
    m = re.search(r"best median of (\d+) runs of ([\d,]+) calls", README)
    assert m and int(m.group(1)) == repeat and int(m.group(2).replace(",", "")) == calls
