"""``thrustalloc cdop``: distinct CDOP values of the full-rank subsets (the paper's Table 2)."""

from __future__ import annotations

import argparse
from dataclasses import asdict

from thrustalloc.cli._args import check_output_path
from thrustalloc.cli._format import FORMATS, emit, to_csv, to_json, to_table
from thrustalloc.diagnostics import cdop_groups, controllable_cdop_groups
from thrustalloc.errors import OptionError
from thrustalloc.files import load_config

__all__ = ["add_parser", "parse_sizes", "run"]


def parse_sizes(text: str, n: int) -> list[int]:
    """Parse ``"7-9"``, ``"7,8"`` or ``"7"`` into subset sizes within ``1..n``.

    Raises
    ------
    OptionError
        For text that is not a size list or a size outside ``1..n``.
    """
    sizes: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.strip().partition("-")
            a = int(lo)
            b = int(hi) if hi else a
            sizes.extend(range(a, b + 1))
    except ValueError:
        raise OptionError(f"--sizes {text!r}: expected sizes like 7-9 or 7,8,9") from None
    if not sizes or min(sizes) < 1 or max(sizes) > n:
        raise OptionError(
            f"--sizes {text!r}: sizes must lie in 1..{n} (the layout has {n} thrusters)"
        )
    return sorted(set(sizes))


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register the ``cdop`` subcommand."""
    p = sub.add_parser(
        "cdop",
        help="CDOP of every full-rank thruster subset, grouped by value (Table 2)",
        description=(
            "For each subset size, every distinct CDOP value among the subsets whose D has "
            "rank 6, and how many subsets have it."
        ),
    )
    p.add_argument(
        "config",
        nargs="?",
        default="paper16",
        help="built-in layout name or layout file (default: paper16)",
    )
    p.add_argument("--sizes", default="7-9", help="subset sizes, e.g. 7-9 or 7,8 (default: 7-9)")
    p.add_argument(
        "--controllable",
        action="store_true",
        help="count only subsets that positively span R^6 (6-DOF control with push-only "
        "thrusters), not merely rank 6",
    )
    p.add_argument("--format", choices=FORMATS, default="table", help="output format")
    p.add_argument("--output", help="write to this file instead of standard output")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run ``thrustalloc cdop``."""
    check_output_path(args.output, inputs=[args.config])
    config = load_config(args.config)
    sizes = parse_sizes(args.sizes, config.n)
    groups = controllable_cdop_groups if args.controllable else cdop_groups
    rows = [asdict(g) for g in groups(config, sizes)]
    if args.format == "json":
        text = to_json(rows)
    elif args.format == "csv":
        text = to_csv(rows, ["size", "cdop", "subsets"])
    else:
        text = to_table(
            rows,
            [("size", "thrusters", None), ("cdop", "CDOP", ".4f"), ("subsets", "subsets", None)],
        )
    emit(text, args.output)
    return 0
