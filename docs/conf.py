"""Sphinx configuration of the thrustalloc documentation.

Build with ``sphinx-build -W -b html docs docs/_build/html`` after
``pip install -e ".[docs]"``. Every command output shown is produced by running the
command during the build (``command-output``), the notebooks are executed during the
build, the API reference comes from the docstrings and the CLI reference from the
argparse parsers.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
# `command-output` runs the installed commands of the Python that builds the docs
os.environ["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]])
os.environ.setdefault("MPLBACKEND", "Agg")

import thrustalloc  # noqa: E402

project = "thrustalloc"
author = "thrustalloc developers"
copyright = "thrustalloc developers"
release = thrustalloc.__version__
version = release

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "matplotlib.sphinxext.plot_directive",
    "numpydoc",
    "sphinxcontrib.programoutput",
    "clidoc",
    "allocdoc",
    "optional_pages",
]

exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "**/.ipynb_checkpoints", "jupyter_execute"]
templates_path = ["_templates"]
nitpicky = True
suppress_warnings: list[str] = []

# MyST and notebooks -----------------------------------------------------------
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath"]
myst_heading_anchors = 3
nb_execution_mode = "force"  # every build runs the notebooks
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

# API reference ----------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_typehints = "none"  # the numpydoc sections carry the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
numpydoc_xref_param_type = False

# Names outside this package that docstrings mention (no network: no intersphinx).
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|scipy|matplotlib|dask|distributed|numba|Basilisk|bsk)\..*"),
    (r"py:.*", r"(array_like|ndarray|optional|default|callable|iterable|mapping)"),
    (r"py:.*", r"(pathlib|os|typing|collections|enum|dataclasses|argparse|functools)\..*"),
    (r"py:.*", r"(importlib|threading|concurrent|pickle|json|csv|tomllib)\..*"),
]

# Command output ---------------------------------------------------------------
programoutput_use_ansi = False

# HTML -------------------------------------------------------------------------
html_theme = "furo"
html_title = f"thrustalloc {release}"

# The API pages list ``__all__`` of each public module, read when the docs build, so
# the reference follows the code (one generated page per public name).
API_MODULES = {
    "thrustalloc": "The package: layouts, allocators, studies, errors",
    "thrustalloc.solvers": "Neutral LP/QP problems and the backends that solve them",
    "thrustalloc.sim": "The closed-loop harness",
    "thrustalloc.pulses": "Thrusts to valve on-times",
    "thrustalloc.basilisk": "The Basilisk adapter",
    "thrustalloc.parallel": "In-process or Dask execution of chunks of work",
    "thrustalloc.allocators": "The allocator classes and their registry",
    "thrustalloc.plots": "Figures (matplotlib)",
}


def _write_api_pages() -> None:
    import importlib
    import shutil
    import types

    api = HERE / "api"
    api.mkdir(exist_ok=True)
    shutil.rmtree(api / "generated", ignore_errors=True)  # autosummary writes it anew
    seen: dict[int, str] = {}  # a name re-exported by a later module is documented once
    for name, title in API_MODULES.items():
        module = importlib.import_module(name)
        public = []
        for n in sorted(n for n in module.__all__ if not n.startswith("_")):
            obj = getattr(module, n)
            if isinstance(obj, (type, types.FunctionType)) and id(obj) in seen:
                continue
            seen.setdefault(id(obj), f"{name}.{n}")
            public.append(n)
        heading = f"``{name}``: {title}"
        lines = [
            heading,
            "=" * len(heading),
            "",
            f".. automodule:: {name}",
            "   :no-members:",
            "",
            f".. currentmodule:: {name}",
            "",
            ".. autosummary::",
            "   :toctree: generated",
            "   :nosignatures:",
            "",
            *(f"   {n}" for n in public),
            "",
        ]
        text = "\n".join(lines)
        page = api / f"{name}.rst"
        if not page.exists() or page.read_text() != text:  # unchanged pages keep their mtime
            page.write_text(text)


_write_api_pages()


def _data_docstring(app, what, name, obj, options, lines) -> None:
    """A re-exported constant: its ``#:`` comment where it is defined, not its type's doc."""
    if what not in ("data", "attribute") or "." not in name:
        return
    from sphinx.pycode import ModuleAnalyzer

    short = name.rsplit(".", 1)[1]
    if type(obj).__module__.startswith("thrustalloc"):
        return  # an instance of our own class: its docstring is ours
    for modname, module in sorted(sys.modules.items()):
        if not modname.startswith("thrustalloc") or getattr(module, short, None) is not obj:
            continue
        try:
            docs = ModuleAnalyzer.for_module(modname).find_attr_docs()
        except Exception:
            continue
        if ("", short) in docs:
            lines[:] = list(docs[("", short)])
            return
    lines[:] = []


def _same_object(target: str) -> object:
    """The Python object ``target`` (a dotted path) names, or None."""
    import importlib

    parts = target.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def _by_suffix(app, env, node, contnode):
    """Resolve a name as its own module sees it to where the reference documents it.

    ``OptionError`` or ``Backend.approximate``: the one documented object whose name
    ends so; ``thrustalloc.failures.apply_failures``: the documented public name of
    that very object. Anything else stays unresolved (and nitpicky reports it).
    """
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"].lstrip("~.")
    domain = env.get_domain("py")
    documented = {k: v for k, v in domain.objects.items() if not v.aliased}
    hits = [k for k in documented if k == target or k.endswith("." + target)]
    if not hits and target.startswith("thrustalloc."):
        obj = _same_object(target)
        if obj is not None and not isinstance(obj, (int, float, str, tuple)):
            hits = [k for k in documented if _same_object(k) is obj]
    if len(hits) != 1:
        return None
    from sphinx.util.nodes import make_refnode

    docname = documented[hits[0]].docname
    return make_refnode(app.builder, node["refdoc"], docname, hits[0], contnode, hits[0])


def setup(app) -> None:
    app.connect("autodoc-process-docstring", _data_docstring, priority=400)
    app.connect("missing-reference", _by_suffix)


plot_html_show_source_link = False
plot_html_show_formats = False
plot_formats = [("png", 100)]
