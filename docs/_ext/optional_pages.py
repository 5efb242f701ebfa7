"""List in a toctree only the pages that exist: ``% optional: guide/flight guide/onoff``.

A line of that form in a page's source becomes those of the named documents that
exist, one per line, so a toctree can name pages that other work adds later without a
"nonexisting document" warning today.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

_LINE = re.compile(r"^% optional: (.+)$", re.M)


def _expand(app: Any, docname: str, source: list[str]) -> None:
    src = Path(app.srcdir)
    base = Path(docname).parent

    def existing(match: re.Match[str]) -> str:
        names = match.group(1).split()
        return "\n".join(n for n in names if (src / base / f"{n}.md").exists())

    source[0] = _LINE.sub(existing, source[0])


def setup(app: Any) -> dict[str, Any]:
    app.connect("source-read", _expand)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
