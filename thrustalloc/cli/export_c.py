"""``thrustalloc export-c``: write a layout's lp allocator as a C pair (``NAME.h``, ``NAME.c``)."""

from __future__ import annotations

import argparse

from thrustalloc.cli.check import parse_number
from thrustalloc.files import load_config
from thrustalloc.flight import export_c
from thrustalloc.flight.generate import ITERATION_BOUND

__all__ = ["add_parser", "run"]


def _numbers(text: str | None, flag: str) -> float | list[float] | None:
    """``None``, one number, or a comma list of numbers (one per thruster)."""
    if text is None:
        return None
    parts = [parse_number(p.strip(), flag) for p in text.split(",")]
    return parts[0] if len(parts) == 1 else parts


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register the ``export-c`` subcommand."""
    p = sub.add_parser(
        "export-c",
        help="write the lp allocator of a layout as dependency-free C99 (NAME.h, NAME.c)",
        description=(
            "Generate NAME.h and NAME.c: the lp allocator as the library runs it by default "
            "(warm-started bounded dual simplex; least fuel, nearest attainable wrench, huge "
            "demands; the library's verdict before every status; per-cycle limits and the "
            "rate limit), with the layout as static const data. C99, only <math.h> and "
            "<string.h>, no dynamic memory, a caller-owned state, a fixed iteration bound."
        ),
    )
    p.add_argument("config", metavar="LAYOUT", help="built-in layout name or layout file")
    p.add_argument("--out", required=True, metavar="DIR", help="folder to write the files to")
    p.add_argument(
        "--prefix",
        default="thrustalloc_lp",
        metavar="NAME",
        help="lower-case C identifier naming the files and functions (default thrustalloc_lp)",
    )
    p.add_argument("--weights", help="fuel weight of each thruster, comma-separated (default 1)")
    p.add_argument(
        "--length", help="length L (m) dividing torque errors (default: the RMS torque arm)"
    )
    p.add_argument(
        "--max-rate", help="rate limit, N/s: one number or one per thruster (needs --dt)"
    )
    p.add_argument("--dt", help="control period of the rate limit, s")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run ``thrustalloc export-c``."""
    config = load_config(args.config)
    length = None if args.length is None else parse_number(args.length, "--length", positive=True)
    dt = None if args.dt is None else parse_number(args.dt, "--dt", positive=True)
    written = export_c(
        config,
        args.out,
        args.prefix,
        weights=_numbers(args.weights, "--weights"),
        length=length,
        max_rate=_numbers(args.max_rate, "--max-rate"),
        dt=dt,
    )
    a, b = ITERATION_BOUND
    print(f"wrote {written.header} and {written.source}")
    print(
        f"lp allocator of {args.config} ({written.n} thrusters); at most "
        f"{a * (written.n + 13) + b} simplex pivots a call ({written.prefix.upper()}"
        "_MAX_ITERATIONS)"
    )
    return 0
