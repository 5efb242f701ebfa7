"""What the benchmarks write into the docs: Markdown tables, put between a page's marks."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


def markdown_table(
    columns: Sequence[tuple[str, str]],
    rows: Sequence[dict[str, Any]],
    cell: Callable[[str, Any], str],
) -> str:
    """The Markdown table of ``rows``: one column per ``(key, title)``, each value by ``cell``."""
    head = "| " + " | ".join(title for _, title in columns) + " |"
    rule = "| " + " | ".join("---" for _ in columns) + " |"
    body = ["| " + " | ".join(cell(k, r[k]) for k, _ in columns) + " |" for r in rows]
    return "\n".join([head, rule, *body])


def write_between(page: Path, begin: str, end: str, text: str) -> None:
    """Replace what stands between the marks ``begin`` and ``end`` of ``page`` by ``text``."""
    old = page.read_text(encoding="utf-8")
    start, stop = old.index(begin) + len(begin), old.index(end)
    page.write_text(old[:start] + "\n" + text + "\n" + old[stop:], encoding="utf-8")
