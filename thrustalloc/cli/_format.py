"""Output formats shared by the subcommands: aligned text table, JSON, CSV."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from thrustalloc.errors import OptionError

__all__ = ["FORMATS", "emit", "plain", "to_csv", "to_json", "to_table"]

FORMATS = ("table", "json", "csv")


def _cell(v: Any, fmt: str | None) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        if math.isnan(v):
            return "-"
        return format(v, fmt) if fmt else f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return " ".join(str(x) for x in v)
    return str(v)


def to_table(
    rows: Sequence[Mapping[str, Any]],
    columns: Sequence[tuple[str, str, str | None]],
) -> str:
    """Aligned text table.

    Parameters
    ----------
    rows : sequence of mapping
        One mapping per row.
    columns : sequence of (key, header, format spec or None)
        Numbers are right-aligned, text left-aligned.
    """
    header = [h for _, h, _ in columns]
    cells = [[_cell(r.get(k), f) for k, _, f in columns] for r in rows]
    widths = [max([len(h)] + [len(c[j]) for c in cells]) for j, h in enumerate(header)]
    numeric = [all(isinstance(r.get(k), (int, float)) for r in rows) for k, _, _ in columns]

    def line(values: Sequence[str]) -> str:
        return "  ".join(
            v.rjust(w) if num else v.ljust(w) for v, w, num in zip(values, widths, numeric)
        ).rstrip()

    out = [line(header), "  ".join("-" * w for w in widths)]
    out += [line(c) for c in cells]
    return "\n".join(out)


def plain(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if hasattr(v, "tolist"):
        return v.tolist()
    if isinstance(v, tuple):
        return list(v)
    return v


def to_json(rows: Sequence[Mapping[str, Any]]) -> str:
    """JSON list of records (NaN written as null)."""
    return json.dumps([{k: plain(v) for k, v in r.items()} for r in rows], indent=2)


def to_csv(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None) -> str:
    """CSV with a header row; list values are joined with spaces."""
    columns = list(columns) if columns is not None else list(rows[0]) if rows else []
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for r in rows:
        writer.writerow(
            [_cell(plain(r.get(c)), ".17g") if r.get(c) is not None else "" for c in columns]
        )
    return buf.getvalue()


def emit(text: str, output: str | Path | None = None) -> None:
    """Print ``text`` (``output`` None or ``"-"``) or write it to the file ``output``.

    The file is written beside ``output`` and renamed onto it when complete, so it is
    never left cut short (by a full disk, or Ctrl-C).
    """
    if output is None or str(output) == "-":  # "-": standard output, as usual
        print(text.rstrip("\n"))
        return
    target = Path(output)
    if target.exists() and not target.is_file():  # a device or FIFO: written as it is
        try:
            with open(target, "w", encoding="utf-8") as fh:
                fh.write(text.rstrip("\n") + "\n")
        except OSError as exc:
            raise OptionError(f"--output {output}: cannot write: {exc.strerror or exc}") from None
        return
    target = target.resolve() if target.is_symlink() else target
    partial = target.with_name(target.name + ".partial")
    try:
        partial.write_text(text.rstrip("\n") + "\n", encoding="utf-8")
        os.replace(partial, target)
    except OSError as exc:  # e.g. the disk is full; the path itself was checked up front
        raise OptionError(f"--output {output}: cannot write: {exc.strerror or exc}") from None
    finally:
        partial.unlink(missing_ok=True)
