"""``thrustalloc-cli``: the command-line reference, generated from the argparse parsers.

Each subcommand gets a section (label ``cli-<name>``, so pages link to it with
``{ref}`cli-compare```) holding the exact text ``thrustalloc <name> --help`` prints,
at a fixed width of 88 columns. Nothing is written by hand, so the reference cannot
drift from ``--help``.
"""

from __future__ import annotations

import argparse
import importlib
import os
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

WIDTH = "88"
UNDERLINE = "-"


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """Name -> parser of each subcommand, in the order ``--help`` lists them."""
    for action in parser._actions:  # argparse keeps its subparsers in one action
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def help_text(parser: argparse.ArgumentParser) -> str:
    """``parser.format_help()`` at the reference's fixed width."""
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = WIDTH
    try:
        return parser.format_help()
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


class CliDirective(SphinxDirective):
    """``.. thrustalloc-cli:: module:factory``: one section per subcommand."""

    required_arguments = 1

    def run(self) -> list[Any]:
        module, _, func = self.arguments[0].partition(":")
        parser = getattr(importlib.import_module(module), func)()
        lines: list[str] = []
        names: dict[int, list[str]] = {}  # parser -> its names (an alias shares the parser)
        parsers = {parser.prog: parser, **subcommands(parser)}
        for name, sub in parsers.items():
            names.setdefault(id(sub), []).append(name.split()[-1])
        done: set[int] = set()
        for sub in parsers.values():
            if id(sub) in done:
                continue
            done.add(id(sub))
            title = sub.prog
            lines += [f".. _cli-{name}:" for name in names[id(sub)]]
            lines += ["", title, UNDERLINE * len(title), ""]
            if len(names[id(sub)]) > 1:
                also = ", ".join(f"``thrustalloc {n}``" for n in names[id(sub)][1:])
                lines += [f"Also: {also}.", ""]
            lines += [".. code-block:: text", ""]
            lines += [f"   {line}".rstrip() for line in help_text(sub).splitlines()]
            lines.append("")
        container = nodes.container()
        nested_parse_with_titles(
            self.state, StringList(lines, source=self.arguments[0]), container
        )
        return container.children


def setup(app: Any) -> dict[str, Any]:
    app.add_directive("thrustalloc-cli", CliDirective)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
