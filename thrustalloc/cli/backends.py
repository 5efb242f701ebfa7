"""``thrustalloc backends``: the solver backends, what they solve and how exactly."""

from __future__ import annotations

import argparse

from thrustalloc.cli._format import emit, to_json, to_table
from thrustalloc.solvers import all_backends

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register the ``backends`` subcommand."""
    p = sub.add_parser(
        "backends",
        help="list the solver backends: problem kinds, exact or approximate, installed",
        description=(
            "Every known solver backend, the problem kinds it solves, for which kinds its "
            "answers are approximate (they miss the LP objective to 1e-8 relative or the "
            "QP minimiser to 1e-6), and whether it is installed."
        ),
    )
    p.add_argument("--format", choices=("table", "json"), default="table")
    p.add_argument("--all", action="store_true", help="also list backends not installed")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run ``thrustalloc backends``."""
    rows = []
    for b in all_backends():
        installed = b.available()
        if not (installed or args.all):
            continue
        rows.append(
            {
                "backend": b.name,
                "kinds": sorted(b.kinds),
                "exact": sorted(b.kinds - b.approximate),
                "approximate": sorted(b.approximate & b.kinds),
                "installed": installed,
                "install": b.install,
            }
        )
    if args.format == "json":
        emit(to_json(rows))
        return 0
    table = [
        {
            **r,
            "kinds": ",".join(r["kinds"]),
            "exact": ",".join(r["exact"]) or "-",
            "approximate": ",".join(r["approximate"]) or "-",
            "installed": "yes" if r["installed"] else f"no: {r['install']}",
        }
        for r in rows
    ]
    emit(
        to_table(
            table,
            [
                ("backend", "backend", None),
                ("kinds", "solves", None),
                ("exact", "exact", None),
                ("approximate", "approximate", None),
                ("installed", "installed", None),
            ],
        )
    )
    return 0
