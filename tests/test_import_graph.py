"""The import graph of the package: no circles, no upward imports, no borrowed privates.

The graph is read with :mod:`ast` from every ``import`` statement in ``thrustalloc/``
and ``solvers/`` (installed as ``thrustalloc.solvers``), those inside functions
included. Each module belongs to one layer of the design; an import may only point to
the same layer or a lower one, and no module imports another module's private
(underscore) names.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"thrustalloc": ROOT / "thrustalloc", "thrustalloc.solvers": ROOT / "solvers"}

# Layers, lowest first: a module may import only from its own layer or lower ones.
# The first matching prefix wins (longest prefixes are listed first inside a layer).
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("errors", ("thrustalloc.errors", "thrustalloc.interrupts")),
    ("solvers", ("thrustalloc.solvers",)),
    ("input checks", ("thrustalloc.validate", "thrustalloc.numeric", "thrustalloc._input")),
    (
        "config and files",
        (
            "thrustalloc.config",
            "thrustalloc.wrench",
            "thrustalloc.files",
            "thrustalloc.demands",
            "thrustalloc.data",
        ),
    ),
    (
        "diagnostics",
        (
            "thrustalloc.diagnostics",
            "thrustalloc.subsets",
            "thrustalloc.spanning",
            "thrustalloc.subset_search",
            "thrustalloc.controllability",
            "thrustalloc.full_rank",
            "thrustalloc.grouping",
            "thrustalloc.facets",
            "thrustalloc.sweeps",
            "thrustalloc.study_groups",
            "thrustalloc.cdop_sizes",
            "thrustalloc.cdop_stats",
            "thrustalloc.sweep_tables",
            "thrustalloc._span_kernel",
            "thrustalloc.local_cluster",
            "thrustalloc.forks",
            "thrustalloc.schedulers",
            "thrustalloc.progress",
            "thrustalloc.parallel",
            "thrustalloc.dask_window",
        ),
    ),
    ("allocation", ("thrustalloc.allocation",)),
    ("allocators", ("thrustalloc.allocators", "thrustalloc.failures")),
    (
        "studies",
        (
            "thrustalloc.compare_allocators",
            "thrustalloc.comparison",
            "thrustalloc.analysis",
            "thrustalloc.execution_errors",
            "thrustalloc.pulses",
            "thrustalloc.flight",
        ),
    ),
    ("plots", ("thrustalloc.plots",)),
    ("sim", ("thrustalloc.sim",)),
    (
        "faces",
        (
            "thrustalloc.cli",
            "thrustalloc.basilisk",
            "thrustalloc.__main__",
            "thrustalloc.warm",
            "thrustalloc",
        ),
    ),
]


def _modules() -> dict[str, Path]:
    mods: dict[str, Path] = {}
    for pkg, base in PACKAGES.items():
        for path in base.rglob("*.py"):
            parts = [pkg, *path.relative_to(base).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = path
    return mods


MODULES = _modules()


def _resolve(name: str) -> str | None:
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str) -> list[tuple[str, str, int]]:
    """Return ``(imported module, imported name, line)`` for every import in ``module``."""
    path = MODULES[module]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: list[tuple[str, str, int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = _resolve(alias.name)
                if target:
                    found.append((target, "", node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - (node.level - 1)]
                source = ".".join([*parts, *([node.module] if node.module else [])])
            else:
                source = node.module or ""
            for alias in node.names:
                full = f"{source}.{alias.name}"
                if full in MODULES:
                    found.append((full, "", node.lineno))
                else:
                    target = _resolve(source)
                    if target:
                        found.append((target, alias.name, node.lineno))
    return [item for item in found if item[0] != module]


GRAPH = {module: _imports(module) for module in MODULES}


def _layer(module: str) -> int | None:
    for rank, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if module == prefix or (prefix != "thrustalloc" and module.startswith(prefix + ".")):
                return rank
    return None


def _cycles() -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    edges = {m: sorted({t for t, _, _ in deps}) for m, deps in GRAPH.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    counter = 0
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, 0)]
        while work:
            node, i = work.pop()
            if i == 0:
                index[node] = low[node] = counter
                counter += 1
                stack.append(node)
                on_stack.add(node)
            recurse = False
            for j in range(i, len(edges[node])):
                nxt = edges[node][j]
                if nxt not in index:
                    work.append((node, j + 1))
                    work.append((nxt, 0))
                    recurse = True
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            if recurse:
                continue
            if low[node] == index[node]:
                component = []
                while True:
                    top = stack.pop()
                    on_stack.discard(top)
                    component.append(top)
                    if top == node:
                        break
                if len(component) > 1:
                    components.append(sorted(component))
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
    return components


def test_graph_is_read() -> None:
    assert "thrustalloc.allocators.base" in GRAPH
    assert any(t == "thrustalloc.config" for t, _, _ in GRAPH["thrustalloc.allocators.base"])


def test_no_import_circles() -> None:
    assert _cycles() == []


def test_every_module_has_a_layer() -> None:
    assert [m for m in MODULES if _layer(m) is None] == []


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_upward_import(module: str) -> None:
    own = _layer(module)
    upward = [
        f"{module}:{line} imports {target} ({LAYERS[_layer(target)][0]})"
        for target, _, line in GRAPH[module]
        if _layer(target) is not None
        and own is not None
        and _layer(target) > own
        and not _is_package_face(module, target)
    ]
    assert upward == []


def _is_package_face(module: str, target: str) -> bool:
    """A package ``__init__`` re-exporting its own submodules is not an upward import."""
    return MODULES[module].name == "__init__.py" and target.startswith(module + ".")


def test_solvers_import_only_errors() -> None:
    bad = [
        f"{m}:{line} imports {t}"
        for m, deps in GRAPH.items()
        if m.startswith("thrustalloc.solvers")
        for t, _, line in deps
        if not t.startswith("thrustalloc.solvers") and t != "thrustalloc.errors"
    ]
    assert bad == []


def test_no_private_names_borrowed() -> None:
    borrowed = [
        f"{m}:{line} takes {name} from {t}"
        for m, deps in GRAPH.items()
        for t, name, line in deps
        if name.startswith("_") and not name.startswith("__")
    ]
    assert borrowed == []
