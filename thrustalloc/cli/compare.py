"""``thrustalloc compare``: allocators side by side on the same demands.

The table for people is :mod:`thrustalloc.cli.compare_table`; the arguments are read
by :mod:`thrustalloc.cli._args`.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from thrustalloc.cli._args import (
    check_table_and_figure,
    parse_allocators,
    parse_failed,
    parse_stuck,
)
from thrustalloc.cli._format import FORMATS, emit, to_csv, to_json
from thrustalloc.cli.compare_table import TABLE_WIDTH, answered, format_table
from thrustalloc.compare_allocators import Comparison, compare
from thrustalloc.files import load_config, load_demands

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


# ---------------------------------------------------------------------- run
def run(args: argparse.Namespace) -> int:
    """Run ``thrustalloc compare``."""
    check_table_and_figure(args.output, args.plot, inputs=[args.config, args.demands])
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
