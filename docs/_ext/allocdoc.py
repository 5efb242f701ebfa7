"""``allocator-options``: every registered allocator with its options, from the code.

For each name of :func:`thrustalloc.available_allocators` the table gives the class,
its keyword options with their defaults (``inspect.signature``) and the backend an
allocator built on the paper16 layout answers with: read when the docs build, so the
table cannot drift from the constructors.
"""

from __future__ import annotations

import inspect
from typing import Any

from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles


def _options(cls: type) -> str:
    params = inspect.signature(cls.__init__).parameters.values()
    keyword = [p for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY]
    return ", ".join(f"`{p.name}={p.default!r}`" for p in keyword) or "none"


class AllocatorOptions(SphinxDirective):
    """The table of registered allocators (MyST Markdown: use it in a .md page)."""

    def run(self) -> list[Any]:
        import thrustalloc as ta

        config = ta.load_config("paper16")
        lines = [
            "| name | class | keyword options (defaults) | backend on paper16 |",
            "|---|---|---|---|",
        ]
        for name in ta.available_allocators():
            alloc = ta.allocator(name, config)
            cls = type(alloc)
            backend = alloc.options.get("backend") or "-"
            public = cls.__module__.rsplit(".", 1)[0]
            lines.append(
                f"| `{name}` | {{class}}`~{public}.{cls.__name__}` | {_options(cls)} "
                f"| `{backend}` |"
            )
        container = __import__("docutils").nodes.container()
        nested_parse_with_titles(
            self.state, StringList(lines, source="allocator-options"), container
        )
        return container.children


def setup(app: Any) -> dict[str, Any]:
    app.add_directive("allocator-options", AllocatorOptions)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
