"""The table of ``thrustalloc compare``, for people: :func:`format_table`.

One block per demand (one row per allocator), a legend, one summary row per allocator
and the notes; lines fit :data:`TABLE_WIDTH` and names are never cut.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from thrustalloc.allocation import Status
from thrustalloc.comparison import CompareRecord, Comparison

__all__ = ["INVALID_MARK", "TABLE_WIDTH", "TIME_WIDTH", "answered", "format_table"]

#: The table fits a terminal this wide.
TABLE_WIDTH = 80

#: Marker of an answer real thrusters cannot execute.
INVALID_MARK = "!"

_STATUS_WORD = {
    Status.OPTIMAL: "optimal",
    Status.SATURATED: "saturated",
    Status.OUT_OF_LIMITS: "off-limit",
    Status.FAILED: "failed",
}


def answered(r: CompareRecord) -> bool:
    """True if the record carries an answer: a status other than ``failed``.

    A ``failed`` answer is no answer, even when the allocator left thrusts in it:
    faces show no numbers and no bars for it.
    """
    return r.answered


def _g(v: float, digits: int = 3, width: int = 7) -> str:
    """Compact number, e.g. ``0.0375`` or ``1e-18``.

    Up to ``digits`` significant digits, fewer if needed to stay within ``width``
    characters; exponents without padding.
    """
    if v is None or math.isnan(v):
        return "-"
    if v == 0:
        return "0"
    for d in range(digits, 0, -1):
        text = f"{v:.{d}g}"
        if "e" in text:
            mant, exp = text.split("e")
            text = f"{mant}e{int(exp)}"
        if len(text) <= width:
            break
    return text


#: Characters of the time column: times never change the table's layout.
TIME_WIDTH = 4


def _time(v: float) -> str:
    """A time in µs in at most :data:`TIME_WIDTH` characters (``9.5``, ``152``, ``2e5``)."""
    if math.isnan(v):
        return "-"
    if v < 9.95:
        return f"{v:.1f}"
    if v < 9999.5:
        return f"{v:.0f}"
    mant, exp = f"{v:.0e}".split("e")
    return f"{mant}e{int(exp)}"


@dataclass(frozen=True)
class _Col:
    header: str
    unit: str
    cell: Callable[[Any], str]
    right: bool = True
    width: int = 0  # fixed width: the column's layout does not depend on its values


def _render(cols: Sequence[_Col], items: Sequence[Any], sep: str = " ") -> list[str]:
    """Header, unit and body lines of a table; names are never cut."""
    cells = [[c.cell(it) for it in items] for c in cols]
    widths = [
        max([len(c.header), len(c.unit), c.width] + [len(v) for v in vals])
        for c, vals in zip(cols, cells)
    ]
    headers = [c.header for c in cols]

    def line(vals: Sequence[str]) -> str:
        return sep.join(
            v.rjust(w) if c.right else v.ljust(w) for v, w, c in zip(vals, widths, cols)
        ).rstrip()

    out = [line(headers)]
    if any(c.unit for c in cols):
        out.append(line([c.unit for c in cols]))
    out += [line([cells[j][i] for j in range(len(cols))]) for i in range(len(items))]
    return out


def _mark(r: CompareRecord) -> str:
    return (" " if r.valid else INVALID_MARK) + r.allocator


def _if_answered(cell: Callable[[CompareRecord], str]) -> Callable[[CompareRecord], str]:
    """A cell that is ``-`` for a record without an answer (status ``failed``)."""
    return lambda r: cell(r) if answered(r) else "-"


_RECORD_COLS = (
    _Col(" allocator", "", _mark, right=False),
    _Col("backend", "", lambda r: r.backend or "-", right=False),
    _Col("status", "", lambda r: _STATUS_WORD[r.status], right=False),
    _Col("fuel", "N", _if_answered(lambda r: _g(r.fuel, width=6))),
    _Col("min F", "N", _if_answered(lambda r: _g(r.thrust_min))),
    _Col("max F", "N", _if_answered(lambda r: _g(r.thrust_max))),
    _Col("act", "", _if_answered(lambda r: str(r.n_active))),
    _Col("CDOP", "", _if_answered(lambda r: "-" if math.isnan(r.cdop) else f"{r.cdop:.4f}")),
    _Col("|dT|", "N·m", _if_answered(lambda r: _g(r.residual_torque, 1))),
    _Col("|dF|", "N", _if_answered(lambda r: _g(r.residual_force, 1))),
    _Col("t", "µs", lambda r: _time(r.solve_time_us), width=TIME_WIDTH),
)

_SUMMARY_COLS = (
    _Col("allocator", "", lambda s: s.allocator, right=False),
    _Col("backend", "", lambda s: s.backend or "-", right=False),
    _Col("valid", "", lambda s: f"{s.valid}/{s.demands}"),
    _Col("fuel", "N", lambda s: _g(s.fuel, 4)),
    _Col("worst |dT|", "N·m", lambda s: _g(s.worst_residual_torque, 2)),
    _Col("worst |dF|", "N", lambda s: _g(s.worst_residual_force, 2)),
    _Col("median t", "µs", lambda s: _time(s.median_time_us), width=TIME_WIDTH),
)


def _limits_text(result: Comparison) -> str:
    cfg = result.config
    lo, hi = cfg.f_min, cfg.f_max
    if lo.min() == lo.max() and hi.min() == hi.max():
        return f"thrust limits {lo[0]:g} to {hi[0]:g} N"
    return (
        f"thrust limits per thruster, f_min {lo.min():g}..{lo.max():g} N, "
        f"f_max {hi.min():g}..{hi.max():g} N"
    )


def _wrap(text: str, indent: str = "") -> list[str]:
    return textwrap.wrap(
        text, TABLE_WIDTH, initial_indent=indent, subsequent_indent=indent + "  "
    ) or [""]


def _notes(result: Comparison) -> list[str]:
    """Build errors and warnings, then messages of failed answers, deduplicated."""
    out: list[str] = []
    for s in result.summaries:
        for note in s.notes:
            out += _wrap(f"{s.allocator}: {note}", "  ")
    seen: dict[tuple[str, str], list[str]] = {}
    built_failed = {
        s.allocator for s in result.summaries if any("could not" in n for n in s.notes)
    }
    for r in result.records:
        if r.status is Status.FAILED and r.allocator not in built_failed:
            seen.setdefault((r.allocator, r.message), []).append(r.demand)
    for (alloc, msg), demands in seen.items():
        out += _wrap(f"{alloc} failed on {', '.join(demands)}: {msg or 'no message'}", "  ")
    return out


def format_table(result: Comparison, config_name: str = "", demands_name: str = "") -> str:
    """The comparison as text for people.

    Lines fit :data:`TABLE_WIDTH` for allocator and backend names up to 10 characters
    (longer names widen the table; they are never cut, and times never change the
    layout).

    One block per demand (its wrench in the heading, one row per allocator; answers
    real thrusters cannot execute are marked ``!``), a legend, then one summary row
    per allocator and any notes (build errors and warnings, messages of failures).
    """
    cfg = result.config
    lines: list[str] = []
    head = f"{config_name or 'layout'}: {cfg.n} thrusters, {_limits_text(result)}"
    lines += _wrap(head)
    if demands_name:
        lines += _wrap(f"demands: {demands_name} ({len(result.demands)})")
    if result.failures.any:
        lines += _wrap(
            f"failures: {result.failures.describe()}; thrusts and residuals are of all "
            f"{cfg.n} thrusters"
        )
    # one set of column widths for every demand block; a backend name too long for the
    # width moves the backend column to the summary instead of being cut
    table = _render(_RECORD_COLS, result.records)
    backend_moved = max(map(len, table)) > TABLE_WIDTH
    if backend_moved:
        table = _render([c for c in _RECORD_COLS if c.header != "backend"], result.records)
    n_head, k = len(table) - len(result.records), len(result.allocators)
    for j, (name, wrench) in enumerate(result.demands):
        lines.append("")
        comps = ", ".join(_g(float(v)) for v in wrench)
        lines += _wrap(f"{name}: C = [{comps}]  (Tx Ty Tz N·m, Fx Fy Fz N)")
        lines += table[:n_head] + table[n_head + j * k : n_head + (j + 1) * k]
    lines.append("")
    lines += _wrap(
        f"{INVALID_MARK} not executable: off-limit = a thrust outside [f_min, f_max] "
        "(status out_of_limits); failed = no answer (no numbers shown)."
    )
    lines += _wrap(
        "act = active thrusters, CDOP of the active set; |dT|, |dF| = torque and force "
        "residual norms; t = allocate() wall time."
    )
    if backend_moved:
        lines += _wrap("backends: in the summary below (a name too long for the width).")
    lines.append("")
    lines += _wrap(
        f"summary over {len(result.demands)} demands (valid = optimal or saturated; fuel "
        "and worst residuals over the valid answers)"
    )
    lines += _render(_SUMMARY_COLS, result.summaries, sep="  ")
    notes = _notes(result)
    if notes:
        lines += ["", "notes:", *notes]
    return "\n".join(lines)
