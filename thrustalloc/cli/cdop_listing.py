"""``thrustalloc cdop --all``: every counted subset, one row each, streamed to a file.

The rows of a chunk are formatted where the chunk runs (:class:`ListingFormat` is
picklable, so on Dask the workers format in parallel) and written here in chunk order:
by size, then thruster indices. Nothing but a few chunks' text is held at once.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from math import sqrt
from typing import TextIO

import numpy as np

from thrustalloc.cdop_stats import ListingBlock
from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import column_norms_sq

__all__ = ["ListingFormat", "ListingWriter", "listing_format"]

_SPANS = {True: "yes", False: "no", None: "-"}


@dataclass(frozen=True)
class ListingFormat:
    """How the rows of ``--all`` are written: ``table``, ``csv`` or ``json``.

    Attributes
    ----------
    fmt : str
        The format.
    names : tuple of str
        Thruster names by index.
    widths : tuple of int
        Column widths of the table (size, CDOP); unused by the other formats.
    """

    fmt: str
    names: tuple[str, ...]
    widths: tuple[int, int] = (4, 6)

    def header(self) -> str:
        """Text before the first row."""
        if self.fmt == "csv":
            return "size,cdop,spanning,thrusters\n"
        if self.fmt == "json":
            return "["
        w1, w2 = self.widths
        head = f"{'size':>{w1}}  {'CDOP':>{w2}}  spans  thrusters\n"
        return head + f"{'-' * w1}  {'-' * w2}  -----  ---------\n"

    def footer(self, rows: int) -> str:
        """Text after the last row (``rows`` written in all)."""
        if self.fmt == "json":
            return "\n]\n" if rows else "]\n"
        return ""

    def __call__(self, block: ListingBlock) -> tuple[int, str]:
        """Rows of one chunk: ``(count, text)``; JSON rows start with a separator."""
        names = np.asarray(self.names, dtype=object)
        who = [" ".join(r) for r in names[block.members].tolist()]
        spans = [None] * len(who) if block.spanning is None else [bool(x) for x in block.spanning]
        values = block.cdop.tolist()
        k = block.size
        if self.fmt == "csv":
            flag = {True: "true", False: "false", None: ""}
            text = "".join(
                f"{k},{v!r},{flag[s]},{w}\n" for v, s, w in zip(values, spans, who, strict=True)
            )
        elif self.fmt == "json":
            text = "".join(
                ",\n"
                + json.dumps(
                    {"size": k, "cdop": v, "spanning": s, "thrusters": w.split(" ")},
                    ensure_ascii=False,
                )
                for v, s, w in zip(values, spans, who, strict=True)
            )
        else:
            w1, w2 = self.widths
            text = "".join(
                f"{k:>{w1}}  {v:>{w2}.6f}  {_SPANS[s]:<5}  {w}\n"
                for v, s, w in zip(values, spans, who, strict=True)
            )
        return len(values), text


def listing_format(fmt: str, config: ThrusterConfig, sizes: list[int]) -> ListingFormat:
    """The :class:`ListingFormat` of ``fmt`` for this layout (table widths fixed in advance)."""
    top = sorted(column_norms_sq(config).tolist(), reverse=True)[: max(sizes)]
    widths = (max(4, len(str(max(sizes)))), max(4, len(f"{sqrt(sum(top)):.6f}")))
    return ListingFormat(fmt, tuple(config.names), widths)


class ListingWriter:
    """Writes the rows of each chunk as they come (``on_rows`` of the sweep)."""

    def __init__(self, out: TextIO, form: ListingFormat) -> None:
        self.out = out
        self.form = form
        self.rows = 0
        out.write(form.header())

    def __call__(self, part: tuple[int, str]) -> None:
        """Write one chunk's rows."""
        count, text = part
        if count:
            if self.form.fmt == "json" and self.rows == 0:
                text = "\n" + text[2:]  # no separator before the first row
            self.out.write(text)
            self.rows += count

    def close(self) -> None:
        """Write the footer."""
        self.out.write(self.form.footer(self.rows))
