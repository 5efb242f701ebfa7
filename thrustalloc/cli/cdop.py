"""``thrustalloc cdop``: the CDOP of every subset of each size, summarised (and Table 2)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from thrustalloc.cdop_sizes import (
    BEST,
    BINS,
    MAX_GROUPS,
    SizeSummary,
    iter_cdop_summaries,
)
from thrustalloc.cli._args import check_output_paths
from thrustalloc.cli._format import FORMATS, emit
from thrustalloc.cli.cdop_listing import ListingWriter, listing_format
from thrustalloc.cli.cdop_output import (
    CSV_TABLES,
    EPILOG,
    summary_csv,
    summary_json,
    summary_table,
)
from thrustalloc.config import ThrusterConfig
from thrustalloc.diagnostics import layout_rank
from thrustalloc.errors import OptionError, ThrustAllocError
from thrustalloc.files import load_config
from thrustalloc.parallel import Scheduler, parse_positive_int, resolve_scheduler
from thrustalloc.plots.allocations import FIGURE_FORMATS
from thrustalloc.spanning import positive_span
from thrustalloc.subsets import DEFAULT_CHUNK
from thrustalloc.validate import parse_int

__all__ = [
    "add_parser",
    "add_run_options",
    "explain_empty",
    "parse_sizes",
    "run",
    "scheduler_option",
]


def parse_sizes(text: str, n: int) -> list[int]:
    """Parse ``"7-9"``, ``"7,8"`` or ``"7"`` into subset sizes within ``1..n``.

    Raises
    ------
    OptionError
        For text that is not a size list, a reversed range, or a size outside ``1..n``.
    """
    sizes: list[int] = []
    for part in text.split(","):
        lo, dash, hi = part.strip().partition("-")
        try:
            a = int(lo)
            b = int(hi) if dash else a
        except ValueError:
            raise OptionError(
                f"--sizes {text!r}: expected sizes like 7-9 or 7,8,9 (whole numbers)"
            ) from None
        if b < a:
            raise OptionError(f"--sizes {text!r}: the range {a}-{b} is reversed; write {b}-{a}")
        sizes.extend(range(a, b + 1))
    if not sizes or min(sizes) < 1 or max(sizes) > n:
        raise OptionError(
            f"--sizes {text!r}: sizes must lie in 1..{n} (the layout has {n} thrusters)"
        )
    return sorted(set(sizes))


def scheduler_option(text: str | None) -> Scheduler:
    """``--scheduler`` checked (an address must answer) before any work."""
    try:
        return resolve_scheduler(text)
    except ThrustAllocError as exc:
        raise type(exc)(f"--{exc}") from None


def add_run_options(p: argparse.ArgumentParser, *, chunk: bool = True) -> None:
    """``--scheduler``, ``--quiet`` (and ``--chunk-size``): where and how a long run goes."""
    p.add_argument(
        "--scheduler",
        help="run the chunks on Dask: 'local' (a cluster of one worker per core, started "
        "and closed here), 'local:N', or the address of a running scheduler "
        "(tcp://host:port); default: in this process",
    )
    if chunk:
        p.add_argument(
            "--chunk-size",
            default=str(DEFAULT_CHUNK),
            help=f"subsets per chunk of work (default {DEFAULT_CHUNK}; memory ~200 bytes "
            "per subset in flight)",
        )
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar (it is shown only on a terminal, for runs of a few seconds)",
    )


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register the ``cdop`` subcommand."""
    p = sub.add_parser(
        "cdop",
        help="CDOP of every thruster subset of each size: counts, percentiles, histogram, "
        "best subsets, Table 2's groups",
        description=(
            "Sweep every subset of each size, in chunks and bounded memory, and summarise "
            "its CDOP for a person to read (details below)."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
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
        help="statistics over the subsets that positively span R^6 (6-DOF control with "
        "push-only thrusters), not over every rank-6 subset",
    )
    p.add_argument("--best", default=str(BEST), help=f"best subsets per size (default {BEST})")
    p.add_argument("--bins", default=str(BINS), help=f"most histogram bins (default {BINS})")
    p.add_argument(
        "--max-groups",
        default=str(MAX_GROUPS),
        help=f"show the grouped table of sizes with at most this many distinct CDOP values "
        f"(default {MAX_GROUPS}; 0: never)",
    )
    p.add_argument("--format", choices=FORMATS, default="table", help="output format")
    p.add_argument(
        "--csv-table",
        choices=tuple(CSV_TABLES),
        default="summary",
        help="the table --format csv writes (default: summary)",
    )
    p.add_argument("--output", help="write to this file instead of standard output")
    p.add_argument(
        "--all",
        action="store_true",
        help="write every counted subset, one row each, to the --output file (streamed); "
        "the summary goes to standard output",
    )
    p.add_argument("--plot", metavar="FILE", help="also save the histograms (.png, .svg, .pdf)")
    add_run_options(p)
    p.set_defaults(run=run)


def explain_empty(config: ThrusterConfig, sizes: list[int], controllable: bool) -> str:
    """Why no subset of these sizes counts: one line for the reader."""
    listed = _size_text(sizes)
    rank = layout_rank(config)
    if rank < 6:
        return f"no subset has rank 6: the layout's D has rank {rank}"
    if controllable:
        if max(sizes) < 7:
            return (
                f"no subset of {listed} thrusters can positively span R^6: "
                "that takes at least 7 thrusters"
            )
        if not positive_span(config):
            return (
                "no subset positively spans R^6: the whole layout does not (see thrustalloc check)"
            )
        return f"no subset of {listed} thrusters positively spans R^6; try larger sizes"
    if max(sizes) < 6:
        return (
            f"no subset of {listed} thrusters can have rank 6: D has 6 rows, so it takes "
            "at least 6 thrusters"
        )
    return f"no subset of {listed} thrusters has rank 6"


def _size_text(sizes: list[int]) -> str:
    if len(sizes) > 2 and sizes == list(range(sizes[0], sizes[-1] + 1)):
        return f"{sizes[0]}-{sizes[-1]}"
    return (
        ", ".join(str(s) for s in sizes[:-1]) + (" or " if len(sizes) > 1 else "") + str(sizes[-1])
    )


def _listing(args: argparse.Namespace, target: Path, config: ThrusterConfig, sizes: list[int],
             summarise: Any) -> list[SizeSummary]:  # fmt: skip
    """Stream every counted subset to ``target`` (a ``.partial`` file renamed when whole)."""
    form = listing_format(args.format, config, sizes)
    partial = target.with_name(target.name + ".partial")
    try:
        with open(partial, "w", encoding="utf-8") as out:
            writer = ListingWriter(out, form)
            found = list(summarise(list_rows=form, on_rows=writer))
            writer.close()
        os.replace(partial, target)
    except OSError as exc:  # e.g. the disk is full; the path itself was checked up front
        raise OptionError(f"--output {target}: cannot write: {exc.strerror or exc}") from None
    finally:
        partial.unlink(missing_ok=True)
    return found


def run(args: argparse.Namespace) -> int:
    """Run ``thrustalloc cdop``."""
    target, plot = check_output_paths(
        [("--output", args.output, None), ("--plot", args.plot, FIGURE_FORMATS)],
        inputs=[args.config],
    )
    if args.all and target is None:
        raise OptionError("--all: give the file for every subset's row with --output FILE")
    config = load_config(args.config)
    sizes = parse_sizes(args.sizes, config.n)
    options = {
        "controllable": args.controllable,
        "best": parse_int(args.best, "--best", minimum=0),
        "bins": parse_positive_int(args.bins, "--bins"),
        "max_groups": parse_int(args.max_groups, "--max-groups", minimum=0),
        "chunk": parse_positive_int(args.chunk_size, "--chunk-size"),
        "scheduler": scheduler_option(args.scheduler),
        "progress": False if args.quiet else None,
    }
    if plot is not None:
        from thrustalloc.plots import require_matplotlib

        require_matplotlib()  # a missing matplotlib stops before any work

    def summarise(**listing: Any) -> Any:
        return iter_cdop_summaries(config, sizes, **options, **listing)

    if args.all and target is not None:
        summaries = _listing(args, target, config, sizes, summarise)
    else:
        summaries = list(summarise())
    missing = [s.size for s in summaries if s.count == 0]
    note = explain_empty(config, missing, args.controllable) if missing else None
    counted = "spanning" if args.controllable else "rank6"
    if args.format == "json":
        text = summary_json(summaries, str(args.config), config.n, counted)
    elif args.format == "csv":
        text = summary_csv(summaries, args.csv_table)
    elif len(missing) == len(summaries):
        text, note = note or "", None  # nothing to tabulate: the reason alone
    else:
        text = summary_table(summaries, f"{args.config} ({config.n} thrusters)")
    emit(text, None if args.all else target)
    if note:
        print(f"thrustalloc cdop: note: {note}", file=sys.stderr)
    if plot is not None:
        from thrustalloc.plots.allocations import save_figure
        from thrustalloc.plots.cdop import plot_cdop_histograms

        if len(missing) < len(summaries):
            save_figure(plot_cdop_histograms(summaries, title=str(args.config)), plot)
    return 0
