"""``thrustalloc compare``: allocators side by side on the same demands."""

from __future__ import annotations

import argparse
import math
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from thrustalloc._input import short
from thrustalloc.allocation import Status
from thrustalloc.cli._args import check_output_paths, parse_allocators
from thrustalloc.cli._format import FORMATS, emit, to_csv, to_json
from thrustalloc.compare import CompareRecord, Comparison, compare
from thrustalloc.errors import OptionError
from thrustalloc.files import load_config, load_demands
from thrustalloc.plots.allocations import FIGURE_FORMATS

__all__ = [
    "RECORD_KEYS",
    "TABLE_WIDTH",
    "add_parser",
    "answered",
    "format_table",
    "parse_failed",
    "parse_stuck",
    "records_for_export",
    "run",
]

#: Keys of each JSON record and the CSV columns, in order.
RECORD_KEYS = (
    "demand",
    "allocator",
    "backend",
    "status",
    "thrusts",
    "fuel",
    "residual_torque",
    "residual_force",
    "active",
    "cdop",
    "solve_time_us",
)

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


# ---------------------------------------------------------------------- arguments
def parse_failed(items: Sequence[str] | None) -> list[str]:
    """Thruster names from ``--failed A,B --failed C``.

    Raises
    ------
    OptionError
        For an empty name (e.g. ``A,,B``).
    """
    names: list[str] = []
    for item in items or ():
        for part in item.split(","):
            name = part.strip()
            if not name:
                raise OptionError(
                    f"--failed {short(item)}: empty thruster name; give names like T1,T5"
                )
            names.append(name)
    return names


def parse_stuck(items: Sequence[str] | None) -> dict[str, float]:
    """Stuck thrusters from ``--stuck T3=0.02 T7=0.01`` (also comma-separated).

    Raises
    ------
    OptionError
        For an item that is not ``NAME=THRUST`` with a number, or a name given twice.
    """
    out: dict[str, float] = {}
    for item in items or ():
        for part in item.split(","):
            name, eq, value = part.rpartition("=")
            name = name.strip()
            try:
                thrust = float(value)
            except ValueError:
                thrust = math.nan
            if not eq or not name or not math.isfinite(thrust):
                raise OptionError(
                    f"--stuck {short(part)}: expected NAME=THRUST with the thrust in N, "
                    "e.g. T3=0.02"
                )
            if name in out:
                raise OptionError(f"--stuck: thruster {short(name)} given twice")
            out[name] = thrust
    return out


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register the ``compare`` subcommand."""
    p = sub.add_parser(
        "compare",
        help="allocators side by side on the same demands: fuel, limits, error, CDOP, time",
        description=(
            "Run each allocator on each demand and show status, fuel, lowest and highest "
            "thrust against the limits, the active thrusters and their CDOP, torque and "
            "force residuals and the solve time."
        ),
    )
    p.add_argument(
        "config",
        nargs="?",
        default="paper16",
        help="built-in layout name or layout file (default: paper16)",
    )
    p.add_argument(
        "--demands",
        default="paper-table1",
        help="built-in demand set or demand file, CSV or JSON (default: paper-table1)",
    )
    p.add_argument(
        "--allocators",
        help="comma-separated allocator names (default: every registered allocator)",
    )
    p.add_argument(
        "--backend",
        help="solver backend for every allocator that takes one (e.g. highs, daqp)",
    )
    p.add_argument("--format", choices=FORMATS, default="table", help="output format")
    p.add_argument("--output", help="write to this file instead of standard output")
    p.add_argument(
        "--plot",
        metavar="FILE",
        help="write the thrusts-per-demand figure to FILE (.png, .svg or .pdf)",
    )
    p.add_argument(
        "--failed",
        action="append",
        metavar="NAME,...",
        help="thrusters failed off (0 N), comma-separated",
    )
    p.add_argument(
        "--stuck",
        action="extend",
        nargs="+",
        metavar="NAME=THRUST",
        help="thrusters failed on, stuck at THRUST N, e.g. --stuck T3=0.02 T7=0.01",
    )
    p.set_defaults(run=run)


# ---------------------------------------------------------------------- export
def _num(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def answered(r: CompareRecord) -> bool:
    """True if the record carries an answer: a status other than ``failed``.

    A ``failed`` answer is no answer, even when the allocator left thrusts in it:
    faces show no numbers and no bars for it.
    """
    return r.answered


def records_for_export(result: Comparison) -> list[dict[str, Any]]:
    """The records as plain values with exactly the keys :data:`RECORD_KEYS`.

    ``thrusts`` lists every thruster of the layout (config order), ``active`` the
    0-based indices of the active ones. A ``failed`` record has no answer: its
    ``thrusts``, ``fuel``, residuals, ``active`` and ``cdop`` are None.
    """
    rows = []
    for r in result.records:
        ok = answered(r)
        rows.append(
            {
                "demand": r.demand,
                "allocator": r.allocator,
                "backend": r.backend,
                "status": r.status.value,
                "thrusts": [float(f) for f in r.thrusts] if ok else None,
                "fuel": _num(r.fuel) if ok else None,
                "residual_torque": _num(r.residual_torque) if ok else None,
                "residual_force": _num(r.residual_force) if ok else None,
                "active": list(r.active) if ok else None,
                "cdop": _num(r.cdop) if ok else None,
                "solve_time_us": _num(r.solve_time_us),
            }
        )
    return rows


# ---------------------------------------------------------------------- table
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


# ---------------------------------------------------------------------- run
def run(args: argparse.Namespace) -> int:
    """Run ``thrustalloc compare``."""
    check_output_paths(
        [("--output", args.output, None), ("--plot", args.plot, FIGURE_FORMATS)],
        inputs=[args.config, args.demands],
    )
    if args.plot:
        from thrustalloc.plots import require_matplotlib

        require_matplotlib()  # a missing matplotlib stops before any work
    allocators = parse_allocators(args.allocators)
    failed, stuck = parse_failed(args.failed), parse_stuck(args.stuck)
    config = load_config(args.config)
    demands = load_demands(args.demands)
    result = compare(
        config,
        demands,
        allocators=allocators,
        backend=args.backend,
        failed=failed,
        stuck=stuck,
    )
    if args.format == "json":
        text = to_json(records_for_export(result))
    elif args.format == "csv":
        text = to_csv(records_for_export(result), list(RECORD_KEYS))
    else:
        text = format_table(result, args.config, args.demands)
    emit(text, args.output)
    if args.plot:
        from thrustalloc.plots.allocations import plot_thrusts, save_figure

        save_figure(plot_thrusts(result), args.plot)
    return 0
